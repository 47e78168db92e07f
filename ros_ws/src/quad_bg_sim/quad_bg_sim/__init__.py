"""Bond-graph engine, walking-robot models and the simulator node (pure core, thin nodes)."""
