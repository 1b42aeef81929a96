"""CPU time of ``SeparationMonitor.update_camera`` with and without its opinion cache.

Four cameras at 30 fps (staggered, 120 frames/s in all), one person each walking slowly
about 1-1.5 m from the Panda, for ``--seconds`` of synthetic frames; both monitors get the
same inputs, the one called first alternating frame by frame. Three telemetry cases: the
arm still (a new sample every 10 ms with the same q, dq), the arm moving with a sample every
50 ms (a robot node's batch period is 10-50 ms, docs/wire.md), and the arm moving with a new
sample before every frame (nothing to reuse across frames). Prints the median and p99
(nearest rank) and mean of each call's ``time.process_time`` in ms (the mean times 120 frames/s
is the share of a core), and the load average.

    OPENBLAS_NUM_THREADS=1 PYTHONPATH=. python -m tests.edge.separation.cost [--seconds 10]
"""

from __future__ import annotations

import argparse
import math
import os
import time

import numpy as np

from edge.separation import ProtectiveParams, SeparationMonitor
from tests.edge.separation.scene import (
    HOME,
    body,
    calibration,
    camera_pose,
    panda_pose,
    standing,
    yaw_transform,
)

CASES = {
    "still_10ms": (False, 0.010),
    "moving_50ms": (True, 0.050),
    "moving_every_frame": (True, 0.0),
}


def _pct(values: list[float], p: float) -> float:
    ordered = sorted(values)
    return ordered[max(0, math.ceil(p / 100.0 * len(ordered)) - 1)]


def run(case: str, seconds: float, seed: int = 0) -> dict[str, list[float]]:
    moving, period = CASES[case]
    rng = np.random.default_rng(seed)
    cals = {
        f"cam{k}": calibration(yaw_transform((0, 0, 0), k * math.pi / 2) @ camera_pose(), f"cam{k}")
        for k in range(4)
    }
    mons = {
        "cached": SeparationMonitor("cell", ProtectiveParams()),
        "uncached": SeparationMonitor("cell", ProtectiveParams(), cache=False),
    }
    for mon in mons.values():
        mon.set_robot(panda_pose())
    people = {c: np.array([rng.uniform(-0.5, 0.5), rng.uniform(-1.5, -1.0)]) for c in cals}
    times: dict[str, list[float]] = {name: [] for name in mons}
    next_sample = 0.0
    for n in range(int(seconds * 120)):
        t = n / 120.0
        if t >= next_sample:
            q = HOME + (0.3 * math.sin(t) if moving else 0.0)
            dq = np.full(7, 0.3 * math.cos(t) if moving else 0.0)
            for mon in mons.values():
                mon.update_robot("panda", t, q, dq)
            next_sample = t + period
        camera = f"cam{n % 4}"
        people[camera] += rng.normal(0.0, 0.01, 2)
        x, y = people[camera]
        bodies = [body(standing(x, y, math.pi / 2), cals[camera])]
        order = list(mons) if n % 2 == 0 else list(mons)[::-1]
        for name in order:
            started = time.process_time()
            mons[name].update_camera(camera, t, 1_000.0 + t, bodies, cals[camera])
            times[name].append((time.process_time() - started) * 1e3)
    return times


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=10.0)
    args = parser.parse_args()
    print("load average before: {:.2f} / {:.2f} / {:.2f}".format(*os.getloadavg()))
    for case in CASES:
        times = run(case, args.seconds)
        cells = [
            f"{name} p50 {_pct(v, 50):.2f} p99 {_pct(v, 99):.2f} mean {sum(v) / len(v):.2f}"
            for name, v in times.items()
        ]
        print(f"{case}: {len(times['cached'])} frames, ms: " + ", ".join(cells))
    print("load average after: {:.2f} / {:.2f} / {:.2f}".format(*os.getloadavg()))


if __name__ == "__main__":
    main()
