"""The quad_gait nodes (one module per node, each ending in main())."""
