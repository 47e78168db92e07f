"""
The batch layer: a study file's design points run through the offline runner, many at a time.

``study`` reads a study file and makes its design points, ``worker`` runs them (one point is
one ``simulate`` run, bit for bit), ``backends`` spreads chunks of points over a process pool
(``ray_backend`` over a Ray cluster), ``results`` writes the rows incrementally (CSV + Parquet)
and ``plots`` draws them. Pure: no rclpy.
"""
