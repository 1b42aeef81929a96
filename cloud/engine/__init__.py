"""The one decision thread per cell: ``loop`` (the engine thread and its API), ``jobs`` (the
requests it runs), ``cellbook`` (its cells and seq numbering), ``writer`` (the database writer
thread), ``lease`` (one engine per cell), ``records`` (epochs, telemetry, latches) and
``versions`` (the CDM rules and planner versions an engine starts with)."""
