"""Joint-angle schedules, gaits and the joint servo (pure core) and the gait nodes."""
