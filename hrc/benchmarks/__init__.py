"""Benchmarks of the whole system (``hrc bench e2e``, ``hrc bench fleet``): they start the real
processes (cloud, edge, sources, robot clients) and so live in the composition layer."""
