"""rosbag2-compatible MCAP recording, repair, replay and offline comparison."""

__version__ = '0.1.0'
