"""The edge process composed: ``runtime`` (models, ingest, worker, contact, uplink wired
together and supervised) and ``health`` (HTTP ``/healthz``, ``/readyz``, ``/metrics``)."""
