# Defaults of the bag tools; each can be overridden on the command line.
record:
  # Close (write and fsync) the open chunk at least this often: a recorder killed at any
  # moment loses at most this much of what it had received.
  chunk_interval_s: 0.5
  # A chunk closes earlier when its records reach this size (the mcap library's and so
  # rosbag2's default, 768 KiB).
  chunk_size_bytes: 786432
  # Chunk compression inside the MCAP file: none, zstd or lz4. (metadata.yaml's
  # compression_format/mode stay empty: they describe rosbag2's file/message compression.)
  compression: none
  # Start <name>_1.mcap, _2, ... once a file reaches this size / spans this long (0: never).
  max_bag_size_bytes: 0
  max_bag_duration_s: 0.0
  # How often the graph is polled for new topics (rosbag2 polls every 100 ms).
  discovery_period_s: 0.1
  # Subscription history (keep last): room for 1 s of a 1 kHz topic if the executor stalls.
  queue_depth: 1000
  # Where a bag goes when only --name (or nothing) is given, relative to the working directory.
  bags_root: bags
play:
  rate: 1.0
  # The player's own rosgraph_msgs/Clock ticks on /clock, this often (wall time); 0 disables
  # them. Used when the bag has no recorded /clock (or --clock own): play never publishes both.
  clock_rate_hz: 100.0
  # Wait this long after creating the publishers before the first message, so that
  # subscribers have discovered them.
  delay_s: 0.0
  # Publisher history when the bag does not say (DDS does not report a publisher's history).
  queue_depth: 1000
