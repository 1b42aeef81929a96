"""Publish a ROS 2 arm's telemetry to an HRC edge over zenoh (docs/telemetry.md).

    python3 docs/examples/ros2_joint_state_bridge.py --cell cell-1 --robot panda \\
        --connect tcp/edge-host:7447 --joint-prefix fr3_joint \\
        --state /franka_robot_state_broadcaster/measured_joint_states \\
        --external /franka_robot_state_broadcaster/external_joint_torques

Both topics are ``sensor_msgs/JointState``: ``--state`` gives q (position), dq (velocity) and
tau_J (effort), ``--external`` the external torque estimate (effort). Runs in the ROS 2
installation's Python (3.10 on Humble) with ``hrc-robot-client[telemetry]`` installed
(docs/robot-client.md).
"""

from __future__ import annotations

import argparse
import json
import math

from shared.keys import robot_joints_key
from shared.wire import ROBOT_DOF, JointSamples, encode_joints

BATCH = 10  # samples per message: 50 ms at 200 Hz


def stamp(msg) -> float:
    return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9


def sample_row(state, external, names, external_sign=1.0):
    """(t, tau_j, tau_ext, q, dq) of one sample, joints in the order ``names``, tau_ext times
    ``external_sign`` (docs/telemetry.md: the sign check); None when a joint or a value is
    missing or not finite (never filled in: a zero tau_ext would read as "no contact")."""
    try:
        i = [list(state.name).index(n) for n in names]
        k = [list(external.name).index(n) for n in names]
        row = ([state.effort[j] for j in i], [external_sign * external.effort[j] for j in k])
        row += ([state.position[j] for j in i], [state.velocity[j] for j in i])
    except (ValueError, IndexError):
        return None
    if not all(math.isfinite(v) for values in row for v in values):
        return None
    return (stamp(state), *row)


def payload(seq, rows) -> bytes:
    """One telemetry batch, encoded (and checked) by shared.wire."""
    t, tau_j, tau_ext, q, dq = zip(*rows, strict=True)
    samples = JointSamples(seq=seq, t=t, tau_j=tau_j, tau_ext=tau_ext, q=q, dq=dq)
    return encode_joints(samples)


def main() -> None:
    import rclpy
    import zenoh
    from rclpy.qos import qos_profile_sensor_data
    from sensor_msgs.msg import JointState

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    for name, text in (
        ("--cell", "the cell id"),
        ("--robot", "the robot id (as in its robot calibration)"),
        ("--connect", "the edge's zenoh endpoint, e.g. tcp/edge-host:7447"),
        ("--state", "JointState topic: q, dq, tau_J"),
        ("--external", "JointState topic: tau_ext in effort"),
    ):
        parser.add_argument(name, required=True, help=text)
    parser.add_argument("--joint-prefix", default="panda_joint", help="names PREFIX1..PREFIX7")
    parser.add_argument("--rate", type=float, default=200.0, help="Hz sent (decimated to)")
    parser.add_argument(
        "--max-skew-ms", type=float, default=0.1, help="stamps of one sample's two messages"
    )  # franka's broadcaster stamps both from one robot state: the same stamp
    parser.add_argument(
        "--external-sign", type=float, choices=(1.0, -1.0), default=1.0, help="see the sign check"
    )
    args = parser.parse_args()
    names = [f"{args.joint_prefix}{j}" for j in range(1, ROBOT_DOF + 1)]

    config = zenoh.Config()
    config.insert_json5("connect/endpoints", json.dumps([args.connect]))
    config.insert_json5("scouting/multicast/enabled", "false")
    session = zenoh.open(config)
    publisher = session.declare_publisher(
        robot_joints_key(args.cell, args.robot),
        encoding=zenoh.Encoding("application/msgpack"),
        congestion_control=zenoh.CongestionControl.BLOCK,
        priority=zenoh.Priority.DATA_HIGH,
    )
    latest = {"state": None, "external": None}
    out = {"rows": [], "seq": 0, "last_t": -math.inf, "dropped": 0}
    skew = args.max_skew_ms / 1000

    def on_message(kind: str, msg) -> None:
        latest[kind] = msg
        state, external = latest["state"], latest["external"]
        if state is None or external is None or abs(stamp(state) - stamp(external)) > skew:
            return  # the two topics come in either order: wait for the other one of this time
        if stamp(state) - out["last_t"] < 0.95 / args.rate:
            return  # taken already, or decimated: one sample per 1/rate (of a 1 kHz topic)
        out["last_t"] = stamp(state)
        row = sample_row(state, external, names, args.external_sign)
        if row is None:
            out["dropped"] += 1
            node.get_logger().warning(f"{out['dropped']} samples dropped", throttle_duration_sec=5)
            return
        out["rows"].append(row)
        if len(out["rows"]) == BATCH:
            publisher.put(payload(out["seq"], out["rows"]))
            out["seq"], out["rows"] = out["seq"] + 1, []

    rclpy.init()
    node = rclpy.create_node("hrc_telemetry_bridge")
    for kind, topic in (("state", args.state), ("external", args.external)):
        node.create_subscription(
            JointState, topic, lambda m, k=kind: on_message(k, m), qos_profile_sensor_data
        )
    try:
        rclpy.spin(node)
    finally:  # Ctrl-C included: the session's last messages still go out
        node.destroy_node()
        rclpy.shutdown()
        session.close()


if __name__ == "__main__":
    main()
