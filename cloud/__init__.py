"""The cloud decision service: predictions in, robot instructions out. Never imports edge.

Rooms, lowest first, by what happens to a prediction (each imports only rooms before it;
``tests/test_layering.py``):

- ground floor: ``settings``, ``errors``, ``metrics``, ``clock`` (edge clock offsets),
  ``cells`` (cell configuration and state), ``auth`` (tokens and roles), ``tokens_file``;
- ``decide``: the pure rules (CDM, ID3, planner, decision), no I/O;
- ``store``: persistence;
- ``engine``: the one decision thread per cell (loop, jobs, cellbook, writer, lease, records,
  versions);
- ``replicas``: forward and relay, scale-out on PostgreSQL;
- ``api``: routes, auth dependencies, admission, REST schemas, the hub (long-poll and SSE);
- ``dashboard``: pages, feed, sessions;
- ``app`` (the factory) and ``serve`` (the process start), on top.
"""
