"""Benchmark suite of the walking-robot simulator: ``python -m bench`` (see bench/__main__.py)."""
