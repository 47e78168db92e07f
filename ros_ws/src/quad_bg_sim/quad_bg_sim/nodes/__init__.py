"""The simulator's ROS 2 nodes: thin layers over the plant (``sim``) and the run bring-up."""
