"""Command-line entry points (one module per executable, each ending in main())."""
