"""Predictions out to the cloud, never lost: ``spool`` (the disk queue that survives
restarts and outages) and ``uplink`` (batched, retried POSTs through the spool)."""
