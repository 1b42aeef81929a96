"""A robot controller loop on the cloud's instructions (docs/robot-client.md).

    python docs/examples/robot_controller.py --url http://127.0.0.1:8080 --cell cell-1
    (token from --token or HRC_ROBOT_TOKEN)

It prints one line per instruction and drives a pretend robot. A real controller maps the
command onto its own motion interface and keeps its certified safety functions on: this
loop adds planning on top of them, it never replaces them.
"""

from __future__ import annotations

import argparse
import os
import sys

from shared.messages import Instruction
from shared.robot_client import RobotClient, RobotClientError
from shared.vocab import CommandKind


class PretendRobot:
    """Stands in for the robot's motion interface."""

    def apply(self, instruction: Instruction) -> str:
        c = instruction.command
        if c.kind in (CommandKind.STOP, CommandKind.HOLD):
            return f"{c.kind.value}: no motion"
        where = f"({c.target.x:.2f}, {c.target.y:.2f}, {c.target.theta:.2f})" if c.target else "-"
        extra = f" keeping {c.follow_distance:.2f} m" if c.follow_distance is not None else ""
        return f"{c.kind.value} to {where} at {c.speed_scale:.0%} speed{extra}"

    def protective_stop(self) -> str:
        return "stop: protective stop"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--url", required=True)
    parser.add_argument("--cell", required=True)
    parser.add_argument("--token", default=os.environ.get("HRC_ROBOT_TOKEN"))
    parser.add_argument("--count", type=int, default=0, help="stop after N instructions")
    parser.add_argument("--wait", type=float, default=10.0, help="long-poll seconds")
    args = parser.parse_args(argv)
    if not args.token:
        parser.error("give --token or set HRC_ROBOT_TOKEN")

    robot = PretendRobot()
    seen = 0
    with RobotClient(args.url, args.token, args.cell, wait=args.wait) as client:
        try:
            for instruction in client.instructions():
                action = robot.apply(instruction)
                origin = "local" if client.last_was_local else "cloud"
                print(
                    f"seq={instruction.seq} {origin} level={instruction.safety_level.value} "
                    f"reason={instruction.basis.reason.value} -> {action}",
                    flush=True,
                )
                seen += 1
                if args.count and seen >= args.count:
                    return 0
        except RobotClientError as exc:
            print(robot.protective_stop(), f"({exc})", file=sys.stderr)
            return 2
        except KeyboardInterrupt:
            print(robot.protective_stop(), file=sys.stderr)
            return 130
    return 0


if __name__ == "__main__":
    sys.exit(main())
