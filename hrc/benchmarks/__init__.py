"""The ``hrc bench`` targets that start real processes (``hrc bench cloud``, ``fleet``,
``replicas``, ``dashboard``, ``e2e``, ``reaction``, ``detection``): they run the cloud, the
edge, sources and robot clients from outside, and so live in the composition layer, never in
the cloud image."""
