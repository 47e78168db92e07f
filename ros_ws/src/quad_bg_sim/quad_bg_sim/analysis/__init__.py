"""Run analysis: the run record, its metrics and plots (numpy; matplotlib when plotting)."""
