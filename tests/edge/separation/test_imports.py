"""edge.separation is pure numpy: importing it loads no model runtime, simulator, OpenCV or
zenoh (the guard must run wherever the edge's skeleton path runs)."""

from __future__ import annotations

import subprocess
import sys

_HEAVY = ("torch", "onnxruntime", "openvino", "mujoco", "cv2", "zenoh")


def test_importing_it_loads_nothing_heavy() -> None:
    code = (
        "import sys\n"
        "import edge.separation, edge.separation.monitor, edge.separation.robot\n"
        f"bad = sorted(m for m in sys.modules if m.split('.')[0] in {_HEAVY!r})\n"
        "print(bad)\n"
        "sys.exit(1 if bad else 0)\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stdout + done.stderr
