"""``hrc bench twin``: how fast the twin renders, simulates and records on this machine.

Rows:

- ``render WxH``: frames per second of one camera rendering RGB + registered depth in one
  pass, and RGB only, at 320x240 and 640x360 (the cell with a person in view), plus the
  wire encoding of such a frame (JPEG colour, 16-bit PNG depth) separately;
- ``physics``: bare ``mj_step`` of the cell per second, and full control ticks per second
  (measurement, impedance control on the nominal model, physics, momentum observer), i.e.
  how many times faster than real time telemetry-only (contact) data is made;
- ``mcap write``: MB/s of ``RecordingWriter`` writing 640x360 frame messages with labels
  (zstd chunks).

Medians (nearest rank, ``hrc.benchmarks.common.percentile``) over ``--repeat`` runs after a
warm-up. Numbers depend on the OpenGL in use (``MUJOCO_GL``, printed) and on the machine and
its load (``"machine"``, printed). It needs the twin extra (mujoco), imported when it runs: the
module itself imports without it.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from hrc.benchmarks import common
from shared.errors import MissingExtraError
from shared.extras import require_extra


def _rate(fn, repeat: int) -> float:
    fn()  # warm-up (the first render compiles shaders)
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return 1.0 / common.percentile(times, 0.5)


def _world(size: tuple[int, int]):
    from edge.twin.cameras import draw_rig
    from edge.twin.human import HumanModel, draw_subject
    from edge.twin.scene import Layout
    from edge.twin.world import World

    rng = np.random.default_rng(0)
    person = HumanModel(draw_subject(rng, 0))
    cameras = draw_rig(np.random.default_rng(1), 1, centre=Layout.CENTRE, size=size)
    world = World(rng, person, cameras)
    q = person.rest()
    x, y, yaw = Layout.WORK_SPOT
    q[person.index["root_x"]], q[person.index["root_y"]], q[person.index["root_yaw"]] = x, y, yaw
    world.set_person(q)
    return world


def run(repeat: int = 20, ticks: int = 2000) -> list[dict]:
    import mujoco

    from edge.images import encode_depth, encode_rgb
    from edge.twin.cameras import depth_mm
    from edge.twin.recording import Label, RecordingWriter

    rows = []
    for size in ((320, 240), (640, 360)):
        world = _world(size)
        both = _rate(lambda w=world: w.render(0, depth=True), repeat)
        rgb_only = _rate(lambda w=world: w.render(0, depth=False), repeat)
        rgb, depth = world.render(0, depth=True)
        encode = _rate(
            lambda c=rgb, d=depth: (encode_rgb(c, "jpeg"), encode_depth(depth_mm(d))), repeat
        )
        rows.append(
            {
                "what": f"render {size[0]}x{size[1]} RGB+depth",
                "per_s": round(both, 1),
                "ms": round(1e3 / both, 1),
            }
        )
        rows.append(
            {
                "what": f"render {size[0]}x{size[1]} RGB only",
                "per_s": round(rgb_only, 1),
                "ms": round(1e3 / rgb_only, 1),
            }
        )
        rows.append(
            {
                "what": f"encode {size[0]}x{size[1]} JPEG + depth PNG",
                "per_s": round(encode, 1),
                "ms": round(1e3 / encode, 1),
            }
        )
        world.close()
    world = _world((320, 240))
    start = time.perf_counter()
    for _ in range(ticks):
        mujoco.mj_step(world.model, world.data)
    bare = ticks / (time.perf_counter() - start)
    start = time.perf_counter()
    for _ in range(ticks):
        world.tick()
    control = ticks / (time.perf_counter() - start)
    rows.append(
        {"what": "physics mj_step (cell)", "per_s": round(bare), "ms": round(1e3 / bare, 3)}
    )
    tick_row = {"what": "physics control tick (1 kHz loop)", "per_s": round(control)}
    tick_row.update(ms=round(1e3 / control, 3), realtime_x=round(control / 1000, 1))
    rows.append(tick_row)
    world.close()
    frame = b"\x00" * 60_000  # a 640x360 JPEG-sized message
    label = Label(key="hrc/c/camera/cam0/frame", seq=0, t=0.0, subject="S00000")
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "bench.mcap"
        start = time.perf_counter()
        with RecordingWriter(path, cell="c", metadata={"bench": "1"}) as writer:
            for i in range(300):
                rnd = np.random.default_rng(i).bytes(6000)  # not all compressible
                writer.write_wire("hrc/c/camera/cam0/frame", i / 30, rnd + frame)
                writer.write_label(Label(**{**label.__dict__, "seq": i, "t": i / 30}))
        seconds = time.perf_counter() - start
        megabytes = 300 * (len(frame) + 6000) / 1e6
    rows.append(
        {
            "what": "mcap write (frames + labels)",
            "per_s": round(megabytes / seconds, 1),
            "unit": "MB/s",
        }
    )
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="hrc bench twin", description=__doc__)
    parser.add_argument("--repeat", type=int, default=20)
    parser.add_argument("--ticks", type=int, default=2000)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    import edge.twin  # noqa: F401  (sets the headless GL default before mujoco loads)

    try:
        require_extra("mujoco", "twin", "hrc bench twin")
    except MissingExtraError as exc:
        print(exc, file=sys.stderr)
        return 2
    machine = common.machine()
    rows = run(args.repeat, args.ticks)
    if args.json:
        report = {"machine": machine, "mujoco_gl": os.environ.get("MUJOCO_GL"), "rows": rows}
        print(json.dumps(report, indent=1))
        return 0
    print(f"hrc bench twin (MUJOCO_GL={os.environ.get('MUJOCO_GL')})")
    print(common.machine_line(machine))
    for row in rows:
        unit = row.get("unit", "per s")
        extra = f"  ({row['ms']} ms)" if "ms" in row else ""
        extra += f"  {row['realtime_x']}x real time" if "realtime_x" in row else ""
        print(f"  {row['what']:<38} {row['per_s']:>10} {unit}{extra}")
    return 0
