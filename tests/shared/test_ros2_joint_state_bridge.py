"""docs/examples/ros2_joint_state_bridge.py without ROS 2: it imports nothing the project lacks
but rclpy and sensor_msgs, its conversion gives what shared.wire decodes to the right joints
and torques, and its main loop (rclpy stubbed through sys.modules, a real zenoh session)
publishes 200 Hz batches on the robot's telemetry key."""

from __future__ import annotations

import ast
import importlib.util
import json
import math
import socket
import sys
import types
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import zenoh

from shared.keys import robot_joints_key
from shared.wire import WireError, decode_joints
from tests.polling import wait_until

REPO = Path(__file__).resolve().parents[2]
EXAMPLE = REPO / "docs" / "examples" / "ros2_joint_state_bridge.py"
NAMES = [f"fr3_joint{j}" for j in range(1, 8)]
#: What the example may import beyond the standard library: the robot client wheel's modules
#: and dependencies (clients/python: the telemetry extra), and ROS 2's own packages.
ALLOWED = {"shared", "zenoh", "numpy", "msgpack", "rclpy", "sensor_msgs"}


def _load():
    spec = importlib.util.spec_from_file_location("ros2_joint_state_bridge", EXAMPLE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def joint_state(t: float, names, *, position=(), velocity=(), effort=()):
    """A sensor_msgs/JointState as rclpy hands it over (the fields the bridge reads)."""
    sec = math.floor(t)
    header = SimpleNamespace(stamp=SimpleNamespace(sec=sec, nanosec=round((t - sec) * 1e9)))
    return SimpleNamespace(
        header=header,
        name=list(names),
        position=[float(v) for v in position],  # rclpy gives Python floats
        velocity=[float(v) for v in velocity],
        effort=[float(v) for v in effort],
    )


def arm_values(k: int):
    """Distinct values per joint and sample: q, dq, tau_J, tau_ext of sample k, in joint order."""
    j = np.arange(1, 8)
    return 0.1 * j + 0.001 * k, 0.01 * j, 10.0 * j + k, -0.5 * j + 0.01 * k


def messages(k: int, t: float, order):
    """The state and external-torque messages of sample k, joints listed in ``order``."""
    q, dq, tau_j, tau_ext = arm_values(k)
    idx = [NAMES.index(n) for n in order]
    state = joint_state(t, order, position=q[idx], velocity=dq[idx], effort=tau_j[idx])
    external = joint_state(t, order, effort=tau_ext[idx])
    return state, external


def test_the_example_parses_as_python_3_10_and_imports_only_what_the_project_has():
    tree = ast.parse(EXAMPLE.read_text(), feature_version=(3, 10))
    imported = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            imported |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0:
            imported.add(node.module.split(".")[0])
    outside = {m for m in imported if m not in sys.stdlib_module_names and m != "__future__"}
    assert {"rclpy", "sensor_msgs", "shared", "zenoh"} <= outside <= ALLOWED, outside


def test_loading_the_example_needs_no_ros(monkeypatch):
    # rclpy is imported only by main(): a missing ROS 2 still lets the conversion be used.
    monkeypatch.setitem(sys.modules, "rclpy", None)  # None: an import of it raises
    monkeypatch.setitem(sys.modules, "sensor_msgs", None)
    assert callable(_load().payload)


def test_a_batch_decodes_to_the_joints_and_torques_in_joint_order():
    bridge = _load()
    shuffled = [NAMES[i] for i in (3, 0, 6, 2, 5, 1, 4)]  # JointState names come in any order
    t0 = 1_766_000_000.0
    rows = [
        bridge.sample_row(*messages(k, t0 + k / 200, shuffled if k % 2 else NAMES), NAMES)
        for k in range(10)
    ]
    decoded = decode_joints(bridge.payload(7, rows))
    assert decoded.seq == 7 and len(decoded) == 10
    np.testing.assert_allclose(decoded.t, t0 + np.arange(10) / 200, atol=1e-6)
    for k in range(10):
        q, dq, tau_j, tau_ext = arm_values(k)
        np.testing.assert_allclose(decoded.q[k], q, rtol=1e-6)
        np.testing.assert_allclose(decoded.dq[k], dq, rtol=1e-6)
        np.testing.assert_allclose(decoded.tau_j[k], tau_j, rtol=1e-6)
        np.testing.assert_allclose(decoded.tau_ext[k], tau_ext, rtol=1e-6)


@pytest.mark.parametrize("broken", ["nan_torque", "inf_position", "missing_joint", "short_effort"])
def test_a_sample_with_a_missing_or_non_finite_value_is_not_made(broken):
    bridge = _load()
    state, external = messages(0, 100.0, NAMES)
    if broken == "nan_torque":
        external.effort[4] = math.nan
    elif broken == "inf_position":
        state.position[6] = math.inf
    elif broken == "missing_joint":
        state.name[2] = "gripper_joint"
    else:
        state.effort = state.effort[:6]
    assert bridge.sample_row(state, external, NAMES) is None


def test_the_external_sign_flips_tau_ext_only():
    bridge = _load()
    state, external = messages(3, 100.0, NAMES)
    plain = bridge.sample_row(state, external, NAMES)
    flipped = bridge.sample_row(state, external, NAMES, -1.0)
    assert flipped[2] == [-v for v in plain[2]] and plain[2] != flipped[2]
    assert flipped[:2] + flipped[3:] == plain[:2] + plain[3:]


def test_times_that_do_not_increase_are_refused_by_the_encoder():
    bridge = _load()
    rows = [bridge.sample_row(*messages(k, 100.0, NAMES), NAMES) for k in range(2)]
    with pytest.raises(WireError, match="strictly increasing"):
        bridge.payload(0, rows)


# --- main(), with rclpy stubbed ----------------------------------------------------------------


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class FakeNode:
    def __init__(self, feed) -> None:
        self.feed = feed
        self.subscriptions: dict[str, object] = {}
        self.warnings: list[str] = []

    def create_subscription(self, _type, topic, callback, _qos):
        self.subscriptions[topic] = callback

    def get_logger(self):
        return SimpleNamespace(warning=lambda text, **_: self.warnings.append(text))

    def destroy_node(self) -> None:
        pass


def _fake_ros(monkeypatch, feed) -> list[FakeNode]:
    nodes: list[FakeNode] = []
    rclpy = types.ModuleType("rclpy")
    rclpy.init = lambda: None
    rclpy.shutdown = lambda: None
    rclpy.create_node = lambda _name: nodes.append(FakeNode(feed)) or nodes[-1]
    rclpy.spin = lambda node: node.feed(node.subscriptions)
    qos = types.ModuleType("rclpy.qos")
    qos.qos_profile_sensor_data = object()
    msg = types.ModuleType("sensor_msgs.msg")
    msg.JointState = type("JointState", (), {})
    sensor_msgs = types.ModuleType("sensor_msgs")
    sensor_msgs.msg = msg
    for name, module in {
        "rclpy": rclpy,
        "rclpy.qos": qos,
        "sensor_msgs": sensor_msgs,
        "sensor_msgs.msg": msg,
    }.items():
        monkeypatch.setitem(sys.modules, name, module)
    return nodes


def test_main_publishes_200_hz_batches_from_a_1_khz_topic(monkeypatch):
    endpoint = f"tcp/127.0.0.1:{_free_port()}"
    config = zenoh.Config()
    config.insert_json5("listen/endpoints", json.dumps([endpoint]))
    config.insert_json5("scouting/multicast/enabled", "false")
    got = []
    t0 = 1_766_000_000.0

    def feed(subscriptions) -> None:
        on_state = subscriptions["/arm/joint_states"]
        on_external = subscriptions["/arm/external_torques"]
        for k in range(200):  # 0.2 s at 1 kHz: 40 samples at 200 Hz, 4 batches
            state, external = messages(k, t0 + k / 1000, NAMES)
            if k == 55:
                external.effort[0] = math.nan  # a sample the bridge must not send
            # The topics arrive in either order.
            for deliver in (on_external, on_state) if k % 2 else (on_state, on_external):
                deliver(external if deliver is on_external else state)

    nodes = _fake_ros(monkeypatch, feed)
    argv = ["bridge", "--cell", "cell-1", "--robot", "panda", "--connect", endpoint]
    argv += ["--state", "/arm/joint_states", "--external", "/arm/external_torques"]
    argv += ["--joint-prefix", "fr3_joint", "--external-sign", "-1"]
    monkeypatch.setattr(sys, "argv", argv)
    with zenoh.open(config) as session:
        key = robot_joints_key("cell-1", "panda")
        session.declare_subscriber(key, lambda s: got.append(decode_joints(s.payload.to_bytes())))
        _load().main()
        wait_until(lambda: len(got) >= 3, what="three telemetry batches")
    assert [b.seq for b in got] == list(range(len(got)))
    offsets = np.concatenate([b.t for b in got]) - t0
    steps = np.diff(offsets)
    assert (steps > 0).all() and np.isclose(steps, 0.005, atol=2e-4).sum() == len(steps) - 1
    assert not np.isclose(offsets, 0.055, rtol=0, atol=1e-4).any()  # the NaN sample was dropped
    assert np.isclose(offsets, 0.060, rtol=0, atol=1e-4).any()  # and the next one taken
    assert nodes[0].warnings and "1 samples dropped" in nodes[0].warnings[0]
    for batch in got:
        k = np.rint((batch.t - t0) * 1000).astype(int)
        np.testing.assert_allclose(batch.tau_ext, [-arm_values(i)[3] for i in k], rtol=1e-5)
        np.testing.assert_allclose(batch.q, [arm_values(i)[0] for i in k], rtol=1e-5)
