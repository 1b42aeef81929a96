"""Scale-out on PostgreSQL: ``relay`` (each replica's instructions to the others, LISTEN/NOTIFY)
and ``forward`` (predictions for a cell another replica owns, forwarded to its owner)."""
