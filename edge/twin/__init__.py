"""The digital-twin cell (DESIGN.md section 11): a MuJoCo operator, Panda and cameras that
record labelled wire messages as MCAP (``docs/twin.md``).

Only the simulation modules import mujoco (the ``twin`` extra); ``edge.twin.recording`` and
``edge.twin.errors`` need only ``mcap`` and ``shared``, so training, evaluation and
``hrc sim replay`` read recordings without a simulator installed.

MuJoCo picks its OpenGL backend when it is first imported, so the headless default is set
here, before any twin module imports it: EGL unless ``MUJOCO_GL`` says otherwise (``osmesa``
with Debian's ``libosmesa6`` is the fallback; docs/twin.md).
"""

import os

os.environ.setdefault("MUJOCO_GL", "egl")
