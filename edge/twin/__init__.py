"""The digital-twin cell (DESIGN.md section 11): a MuJoCo operator, Panda and cameras that
record labelled wire messages as MCAP (``docs/twin.md``).

Only the simulation modules import mujoco (the ``twin`` extra); ``edge.twin.recording`` needs
only ``mcap``, ``shared`` and ``edge.errors``, so training, evaluation and
``hrc sim replay`` read recordings without a simulator installed.

MuJoCo picks its OpenGL backend when it is first imported, so the headless default is set
here, before any twin module imports it: ``MUJOCO_GL`` when set, else EGL where libEGL is
installed, else OSMesa (Debian's ``libosmesa6``) where that is (docs/twin.md).
"""

import ctypes.util
import os

if "MUJOCO_GL" not in os.environ:
    if ctypes.util.find_library("EGL") or not ctypes.util.find_library("OSMesa"):
        os.environ["MUJOCO_GL"] = "egl"
    else:
        os.environ["MUJOCO_GL"] = "osmesa"
