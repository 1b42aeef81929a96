"""The data's path from zenoh to a ``Prediction``: ``ingest`` (bounded per-camera histories
and per-robot telemetry), ``predictor`` (sampler, pre-processing, fusion + safety models)
and ``contact`` (the contact 1D-CNN and P2 eq. (1) on robot telemetry)."""
