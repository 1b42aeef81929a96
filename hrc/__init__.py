"""The ``hrc`` command line: one entry point for every process of the product."""
