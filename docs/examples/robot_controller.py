"""A robot controller loop on the cloud's instructions and the edge's guard (docs/robot-client.md).

    python docs/examples/robot_controller.py --url http://127.0.0.1:8080 --cell cell-1
    (token from --token or HRC_ROBOT_TOKEN)
    ... --guard-connect tcp/edge-host:7447    (also follow the edge's guard channel)

Without ``--guard-connect`` it prints one line per instruction and drives a pretend robot.
With it, the cloud's long-poll runs on a thread and a control loop at ``--rate`` Hz moves at
the minimum of the latest instruction's speed scale and the guard's (``min_speed``): the
guard stops the robot when the edge sees a person too close, or goes silent, even while the
cloud is unreachable. It prints a line whenever what the robot does changes.

A real controller maps the command onto its own motion interface and keeps its certified
safety functions on: this loop adds awareness on top of them, it never replaces them.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import threading
import time

from shared.errors import RobotClientError
from shared.guard import GuardClient, GuardCommand, min_speed
from shared.messages import Instruction
from shared.robot_client import RobotClient, local_stop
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

    def step(self, instruction: Instruction, guard: GuardCommand) -> str:
        """One control step: the instruction's command at the guard-limited speed."""
        c = instruction.command
        if c.kind in (CommandKind.STOP, CommandKind.HOLD):
            return f"{c.kind.value}: no motion"
        speed = min_speed(c.speed_scale, guard)
        if speed <= 0.0:
            return f"stop: no motion (guard {guard.reason})"
        return (
            f"{c.kind.value} at {speed:.0%} speed "
            f"(cloud {c.speed_scale:.0%}, guard {guard.speed_scale:.0%})"
        )


def guard_config(endpoint: str):
    """A zenoh client configuration that connects to the edge (no multicast scouting)."""
    import zenoh

    config = zenoh.Config()
    config.insert_json5("mode", json.dumps("client"))
    config.insert_json5("connect/endpoints", json.dumps([endpoint]))
    config.insert_json5("scouting/multicast/enabled", "false")
    return config


def guarded_loop(client: RobotClient, guard: GuardClient, robot: PretendRobot, args) -> int:
    """The cloud's instructions on a thread, the control loop here at ``args.rate`` Hz."""
    latest = {"instruction": local_stop(args.cell, 0, _now())}
    failure: list[BaseException] = []
    stop = threading.Event()

    def follow_cloud() -> None:
        try:
            for instruction in client.instructions():
                latest["instruction"] = instruction
                if stop.is_set():
                    return
        except BaseException as exc:  # RobotClientError: the loop below stops the robot
            failure.append(exc)

    threading.Thread(target=follow_cloud, name="cloud", daemon=True).start()
    period, last, steps = 1.0 / args.rate, None, 0
    try:
        while not failure:
            instruction = latest["instruction"]
            if client.time_left() <= 0:  # the cloud's deadline passed: its stop
                instruction = local_stop(args.cell, instruction.seq, _now())
            command = guard.current()
            action = robot.step(instruction, command)
            if action != last:
                print(f"cloud seq={instruction.seq} guard={command.level}/{command.reason} "
                      f"-> {action}", flush=True)  # fmt: skip
                last = action
            steps += 1
            if args.count and steps >= args.count:
                return 0
            time.sleep(period)
        print(robot.protective_stop(), f"({failure[0]})", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(robot.protective_stop(), file=sys.stderr)
        return 130
    finally:
        stop.set()


def _now():
    from datetime import datetime, timezone

    return datetime.now(timezone.utc)  # not datetime.UTC: robot programs may run Python 3.10


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--url", required=True)
    parser.add_argument("--cell", required=True)
    parser.add_argument("--token", default=os.environ.get("HRC_ROBOT_TOKEN"))
    parser.add_argument("--count", type=int, default=0, help="stop after N instructions")
    parser.add_argument("--wait", type=float, default=10.0, help="long-poll seconds")
    parser.add_argument("--guard-connect", metavar="EP", help="the edge's zenoh endpoint")
    parser.add_argument("--rate", type=float, default=50.0, help="control loop Hz (guard)")
    args = parser.parse_args(argv)
    if not args.token:
        parser.error("give --token or set HRC_ROBOT_TOKEN")

    robot = PretendRobot()
    if args.guard_connect:
        with (
            RobotClient(args.url, args.token, args.cell, wait=args.wait) as client,
            GuardClient(guard_config(args.guard_connect), args.cell) as guard,
        ):
            return guarded_loop(client, guard, robot, args)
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
