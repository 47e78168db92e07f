"""rosbag2-compatible MCAP recording, repair, replay and offline comparison."""
