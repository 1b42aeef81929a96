"""The edge process: sensor streams in, predictions out. Torch-free at run time: torch lives
only in ``edge.nets`` and ``edge.train`` (the ``train`` extra).

Rooms, lowest first (each imports only rooms before it; ``tests/test_layering.py``):

- ground floor: ``errors``, ``settings``, ``metrics``, ``zenoh_config``, ``images`` (the
  image codec), ``processes`` (child processes), ``model_contract`` (what the networks and
  their feeders agree on: input format, sizes, architecture versions);
- ``sampler``: Algorithm 1;
- ``preprocess``: pure pre-processing (projection, crop, skeleton, overlay, clips);
- ``inference``: manifests, the checked model set, the backends;
- ``delivery``: spool and uplink;
- ``pipeline``: ingest, predictor, contact (zenoh to ``Prediction``);
- ``service``: the runtime composed, health;
- ``sources``: sensor publishers; ``benchmarks``: ``hrc bench edge|preprocess``;
- ``nets``, ``train``: the networks, export, int8, the model benchmark (torch).
"""
