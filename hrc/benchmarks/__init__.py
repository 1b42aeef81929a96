"""Every ``hrc bench`` target, one room (``docs/performance.md`` says what each measures).

One pattern:

- ``<target>.py`` is ``hrc bench <target>``, named as on the command line; its
  ``main(argv) -> int`` parses the target's own arguments and prints a table, or one JSON
  report with ``--json``. ``hrc.commands.bench`` imports it when it runs.
- ``<target>_<helper>.py`` is a helper of that one target (and of targets built on it, as
  ``reaction`` is on ``e2e``): ``e2e_cameras`` and ``e2e_robot`` (child processes of the
  run, ``python -m``), ``e2e_latency`` and ``e2e_report`` (its arithmetic and its table),
  ``profile_graph``, ``profile_layers``, ``profile_levers`` and ``profile_ortov`` (the
  profiler's jobs).
- ``common.py`` is what they share: the one percentile definition (nearest rank), the CPU and
  memory of processes, the environment of a benchmark's ``hrc cloud`` and its server process
  (``Process``), and ``machine()`` (CPU model, cores, ISA flags, load average), which every
  report carries (``"machine"`` in JSON, one line of the table).

Names cross modules only when public: no module imports another's ``_private`` name. What
needs torch (building, exporting and timing networks) stays in ``edge.train.timing``, imported
when ``models`` or ``profile`` runs, so every module here imports without torch. The room is
the composition layer's, never the cloud image's (it carries no load generator).
"""
