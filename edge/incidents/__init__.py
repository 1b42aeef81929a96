"""The edge's incident recorder (docs/incidents.md): the last seconds of the predictions, guard
messages and cloud instructions the edge saw, written as an MCAP file around every stop.

``edge.incidents.recorder``: the ring buffer and the recorder thread; ``edge.incidents.store``:
the directory of files (size cap, retention) and reading one back (``hrc incidents``).
"""
