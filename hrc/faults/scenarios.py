"""The fault scenarios: each starts its own ``World``, injects one fault, measures, and says
whether what was measured is what the product promises (``Record``).

``quick`` shortens the long ones (outage lengths, mutation counts, camera counts) for
``make test``; every scenario still runs. Times are measured on this box's monotonic clock
from the moment the fault was injected; they include the robot client's long-poll cadence
(``wait=1``), so a bound is ``stale_after`` plus that slack.
"""

from __future__ import annotations

import contextlib
import json
import random
import threading
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from hrc.faults.harness import (
    CELL,
    HRC,
    World,
    free_port,
    get_json,
    kill,
    metrics_of,
    post_json,
    wait_for,
)

__all__ = ["SCENARIOS", "Record", "run_scenario"]

STALE_AFTER_S = 2.0  # the cloud's default stale_after
SLACK_S = 1.5  # the robot client's long-poll wait (1 s) and scheduling on a loaded box
FLOW_TIMEOUT_S = 180.0  # first predictions through a cold start on a loaded 2-core box


@dataclass
class Record:
    name: str
    expected: str
    measured: dict[str, Any]
    passed: bool

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


def _metric(url: str, name: str, token: str | None = None, **labels: str) -> float:
    return metrics_of(url, token).get((name, tuple(sorted(labels.items()))), 0.0)


def _total(url: str, name: str, token: str | None = None) -> float:
    return sum(v for (n, _), v in metrics_of(url, token).items() if n == name)


def _s(value: float | None) -> float | None:
    return None if value is None else round(value, 2)


def _flowing(world: World, cameras: int = 1, cloud_clock: Path | None = None, **edge_env: str):
    """Cloud, edge (listening on zenoh), synthetic cameras and a robot client, until the
    robot gets an instruction based on predictions. ``cloud_clock``: a file with the cloud's
    wall-clock shift (``World.cloud``)."""
    cloud, url = world.cloud(clock_file=cloud_clock)
    zport = free_port()
    endpoint = f"tcp/127.0.0.1:{zport}"
    edge, http = world.edge(url, zenoh=["--zenoh-listen", endpoint], **edge_env)
    world.synthetic(endpoint, cameras=cameras)
    follower = world.follower(url)
    if wait_for(lambda: any(s.perceived for s in follower.seen), FLOW_TIMEOUT_S) is None:
        raise RuntimeError(f"no instruction based on predictions within {FLOW_TIMEOUT_S} s")
    return cloud, url, edge, http, endpoint, follower


def _audit_ids(url: str, token: str) -> list[str]:
    """Every stored prediction id of the cell, newest first, paging through the whole audit
    trail (a run can store more than one page)."""
    ids: list[str] = []
    before: int | None = None
    while True:
        query = f"limit=1000&before={before}" if before else "limit=1000"
        status, page = get_json(f"{url}/v1/cells/{CELL}/predictions?{query}", token)
        if status != 200:
            raise RuntimeError(f"audit trail: HTTP {status}")
        ids += [entry["prediction"]["id"] for entry in page["predictions"]]
        before = page.get("next_before")
        if before is None:
            return ids


def _served_stop(s) -> bool:
    """A stop the cloud served because perception went stale: not the robot client's own
    local stop (a frozen cloud would produce that one too)."""
    return s.kind == "stop" and not s.local and s.reason == "stale"


def _counted(ids: list[str], name: str, new: float, redelivered: float) -> dict[str, Any]:
    return {
        "stored_distinct": len(set(ids)),
        "stored_rows_repeated": len(ids) - len(set(ids)),
        name: new,
        "accepted_twice": max(0, int(new) - len(set(ids))),
        "redelivered": redelivered,
    }


def _delivery(edge_http: str, url: str, token: str) -> tuple[list[str], dict[str, Any]]:
    """The audit trail's ids, and what the edge delivered against them: each id acknowledged
    as new once (``accepted_twice`` counts acknowledgements beyond the distinct ids stored,
    a duplicate the cloud took as new); redeliveries the cloud recognised are
    ``redelivered``, at-least-once's expected cost. The counters are read before the audit
    trail: an acknowledged prediction is stored before its acknowledgement, so one arriving
    in between cannot count as taken twice."""
    acked = _total(edge_http, "hrc_edge_uplink_sent_total")
    again = _total(edge_http, "hrc_edge_uplink_duplicates_total")
    ids = _audit_ids(url, token)
    return ids, _counted(ids, "acknowledged_new", acked, again)


def _stored(url: str, token: str) -> tuple[list[str], dict[str, Any]]:
    """``_delivery`` from the cloud's side, for a run whose edge restarted: predictions the
    cloud stored as new (accepted, late or old) against the distinct ids it holds."""
    found = metrics_of(url, token)

    def result(name: str) -> float:
        return found.get(("hrc_cloud_predictions_total", (("result", name),)), 0.0)

    new = sum(result(r) for r in ("accepted", "late", "old"))
    ids = _audit_ids(url, token)
    return ids, _counted(ids, "stored_new", new, result("duplicate"))


# --- scenarios --------------------------------------------------------------------------------
def second_engine(world: World, quick: bool) -> Record:
    world.cloud()
    second = world.start(
        "cloud-2",
        [*HRC, "cloud", "--dev", "--port", str(free_port())],
        world.env(
            HRC_CLOUD_DEV_TOKEN=world.token,
            HRC_DATABASE_URL=f"sqlite:///{world.root / 'cloud.db'}",
        ),
    )
    try:
        status = second.proc.wait(60)
    except Exception:
        status = None
    second.stop()
    line = second.tail().splitlines()[-1] if second.tail() else ""
    clear = "another engine" in line and "cloud.db" in line
    return Record(
        "second engine refused",
        "a second hrc cloud on the same database exits non-zero with one line naming the "
        "database and that another engine holds it",
        {"exit_status": status, "line": line[-200:], "names_the_cause": clear},
        status not in (None, 0) and clear,
    )


def second_engine_symlink(world: World, quick: bool) -> Record:
    first, _ = world.cloud()
    alias = world.root / "elsewhere" / "alias.db"
    alias.parent.mkdir(parents=True)
    alias.symlink_to(world.root / "cloud.db")
    second = world.start(
        "cloud-2",
        [*HRC, "cloud", "--dev", "--port", str(free_port())],
        world.env(HRC_CLOUD_DEV_TOKEN=world.token, HRC_DATABASE_URL=f"sqlite:///{alias}"),
    )
    try:
        status = second.proc.wait(60)
    except Exception:
        status = None
    second.stop()
    line = second.tail().splitlines()[-1] if second.tail() else ""
    names_db = "alias.db" in line and str(world.root / "cloud.db") in line
    names_holder = f"pid {first.proc.pid}" in line and "in use by another engine" in line
    return Record(
        "second engine through a symlink refused",
        "a second hrc cloud on a symlink to the same database exits non-zero with one line "
        "naming the database and the engine holding it",
        {
            "exit_status": status,
            "names_database": names_db,
            "names_holder": names_holder,
            "line": line[-300:],
        },
        status not in (None, 0) and names_db and names_holder,
    )


def engine_dead(world: World, quick: bool) -> Record:
    """The cloud's engine thread ends (``hrc.faults.engine_dies``): the process must notice,
    say so on /healthz and exit non-zero, so the orchestrator starts a fresh one."""
    db = world.root / "cloud.db"
    cloud = world.start(
        "cloud",
        [HRC[0], "-m", "hrc.faults.engine_dies", "2", "cloud", "--dev", "--port", "0"],
        world.env(HRC_CLOUD_DEV_TOKEN=world.token, HRC_DATABASE_URL=f"sqlite:///{db}"),
    )
    url = cloud.wait_for("HRC_CLOUD_URL", 90)
    healthz_before, _ = get_json(url + "/healthz")
    started = time.monotonic()
    unhealthy: list[int] = []

    def ended_or_failing() -> bool:
        if cloud.proc.poll() is not None:
            return True
        try:
            status, _ = get_json(url + "/healthz", timeout=2)
        except OSError:  # (closing its socket as it exits)
            return False
        if status == 503:
            unhealthy.append(status)
        return False

    waited = wait_for(ended_or_failing, 30 if quick else 60, interval=0.1)
    status = cloud.proc.poll()
    cloud.stop()
    lines = [line for line in cloud.tail().splitlines() if "engine" in line]
    return Record(
        "engine dead",
        "the engine thread ends 2 s after start: hrc cloud exits non-zero within 12 s of being "
        "ready, its last engine line naming the dead thread; /healthz answered 200 before",
        {
            "exit_status": status,
            "exit_after_ready_s": _s(None if waited is None else time.monotonic() - started),
            "healthz_before": healthz_before,
            "healthz_503_seen": bool(unhealthy),
            "line": lines[-1][-200:] if lines else "",
        },
        status not in (None, 0)
        and healthz_before == 200
        and waited is not None
        and time.monotonic() - started < 12
        and "engine: thread ended" in (lines[-1] if lines else ""),
    )


def corrupt_spool(world: World, quick: bool) -> Record:
    spool = world.root / "spool"
    spool.mkdir(parents=True)
    (spool / "spool.sqlite3").write_bytes(b"not a database: a torn write" * 200)
    _, url = world.cloud()
    _, http = world.edge(url, zenoh=["--zenoh-listen", f"tcp/127.0.0.1:{free_port()}"])
    _, ready = get_json(http + "/readyz")
    recovered = ready["checks"]["uplink"]["detail"]["spool_recovered"]
    aside = sorted(p.name for p in spool.glob("spool.sqlite3.corrupt-*"))
    counted = _metric(http, "hrc_edge_spool_recovered_total")
    return Record(
        "corrupt spool at start",
        "moved aside (kept), a new spool opened, reported in /readyz and a metric; edge ready",
        {"ready": ready["ready"], "moved_aside": aside, "reported": recovered, "counted": counted},
        bool(aside) and recovered is not None and counted == 1 and ready["ready"],
    )


def edge_sigkill(world: World, quick: bool) -> Record:
    _, url, edge, _, endpoint, follower = _flowing(world)
    time.sleep(3.0)  # some predictions on the record before the fault
    killed = time.monotonic()
    kill(edge)
    wait_for(lambda: follower.first_after(killed, _served_stop), 30)
    stop_s = follower.first_after(killed, _served_stop)
    world.edge(url, zenoh=["--zenoh-listen", endpoint], name="edge-2")
    restarted = time.monotonic()
    # The synthetic source reconnects to the new edge on the same endpoint by itself.
    wait_for(lambda: follower.first_after(restarted, lambda s: s.perceived), FLOW_TIMEOUT_S)
    back_s = follower.first_after(restarted, lambda s: s.perceived)
    ids, stored = _stored(url, world.token)
    runs = sorted({i.split(":")[1] for i in ids})
    bound = STALE_AFTER_S + SLACK_S
    return Record(
        "edge SIGKILL and restart",
        f"the cloud serves a stale stop within stale_after + slack ({bound} s); after the "
        "restart, predictions again; no prediction stored as new twice",
        {
            "stop_after_kill_s": _s(stop_s),
            "perceived_again_after_restart_s": _s(back_s),
            **stored,
            "runs": runs,
        },
        stop_s is not None
        and stop_s <= bound
        and back_s is not None
        and stored["accepted_twice"] == 0
        and stored["stored_rows_repeated"] == 0,
    )


def telemetry_lost(world: World, quick: bool) -> Record:
    _, _url, _, http, endpoint, follower = _flowing(world)
    robot = world.synthetic(endpoint, cameras=1, camera="rcam", robot="panda", name="robot")
    runs = lambda: _metric(http, "hrc_edge_contact_runs_total", robot="panda")  # noqa: E731
    if wait_for(lambda: runs() > 20, 120) is None:
        raise RuntimeError("the contact model never ran on the robot's telemetry")
    time.sleep(1.0)
    lost = time.monotonic()
    # SIGKILL: the feed ends at this moment (a graceful stop of the source took up to its
    # 8 s SIGINT grace on a loaded box, and the telemetry went on meanwhile)
    kill(robot)

    def unknown(s) -> bool:
        return s.perceived and s.contact_unknown is not None and s.level != "safe"

    wait_for(lambda: follower.first_after(lost, unknown), 30)
    after = follower.first_after(lost, unknown)
    reasons = sorted(
        {s.contact_unknown for s in follower.seen if s.contact_unknown and s.at > lost}
    )
    bound = STALE_AFTER_S + 1.0 + SLACK_S  # + the edge's contact_max_age (1 s)
    return Record(
        "telemetry lost",
        f"contact unknown and caution/danger within stale_after + contact max age + slack "
        f"({bound} s)",
        {"unknown_and_not_safe_after_s": _s(after), "reasons": reasons},
        after is not None and after <= bound,
    )


def router_restart(world: World, quick: bool) -> Record:
    _, url = world.cloud()
    port = free_port()
    router = world.router(port)
    endpoint = f"tcp/127.0.0.1:{port}"
    client = ["--zenoh-connect", endpoint, "--zenoh-mode", "client"]
    _, http = world.edge(url, zenoh=client)
    world.start(
        "synthetic",
        [
            *HRC,
            "sim",
            "synthetic",
            "--cell",
            CELL,
            "--camera",
            "cam",
            "--zenoh-connect",
            endpoint,
            "--zenoh-mode",
            "client",
            "--realtime",
            "--size",
            "320x180",
        ],
        world.env(),
    )

    def frames() -> float:
        return _total(http, "hrc_edge_frames_received_total")

    if wait_for(lambda: frames() > 30, FLOW_TIMEOUT_S) is None:
        raise RuntimeError("no frames through the router")
    kill(router)
    time.sleep(1.0)
    _, ready_down = get_json(http + "/readyz")
    world.router(port, name="router-2")
    restarted = time.monotonic()
    base = frames()
    flowing = wait_for(lambda: frames() > base + 30, 60)
    _, ready_up = get_json(http + "/readyz")
    return Record(
        "zenoh router restart",
        "frames flow again within 10 s of the router's restart; /readyz says zenoh is not "
        "connected while it is down",
        {
            "frames_again_after_s": _s(flowing),
            "zenoh_ready_while_down": ready_down["checks"]["zenoh"]["ok"],
            "zenoh_ready_after": ready_up["checks"]["zenoh"]["ok"],
            "since_restart_s": _s(time.monotonic() - restarted),
        },
        flowing is not None
        and flowing <= 10
        and not ready_down["checks"]["zenoh"]["ok"]
        and ready_up["checks"]["zenoh"]["ok"],
    )


def cloud_killed(world: World, quick: bool) -> Record:
    cameras, outage = (2, 8.0) if quick else (4, 60.0)
    cloud, url, _edge, http, endpoint, follower = _flowing(world, cameras=cameras)
    port = int(url.rsplit(":", 1)[1])
    produced: set[str] = set()
    from edge.zenoh_config import build_zenoh_config, open_session
    from shared.messages import Prediction

    session = open_session(build_zenoh_config(connect=[endpoint]))
    sub = session.declare_subscriber(
        f"hrc/{CELL}/edge/*/prediction",
        lambda s: produced.add(Prediction.model_validate_json(s.payload.to_bytes()).id),
    )
    try:
        time.sleep(2.0)
        kill(cloud)
        killed = time.monotonic()
        time.sleep(outage)
        stop_s = follower.first_after(killed, lambda s: s.kind == "stop" and s.local)
        world.cloud(name="cloud-2", port=port)
        up = time.monotonic()
        wait_for(lambda: follower.first_after(up, lambda s: s.perceived), 60)
        recovery = follower.first_after(up, lambda s: s.perceived)
        sub.undeclare()
        made = set(produced)
        drained = wait_for(lambda: _metric(http, "hrc_edge_spool_depth") == 0, 120)
    finally:
        session.close()
    ids, delivery = _delivery(http, url, world.token)
    lost = len(made - set(ids))
    bound = STALE_AFTER_S + SLACK_S
    return Record(
        f"cloud killed {outage:.0f} s under {cameras} cameras",
        f"the robot client stops on its own within {bound} s; 0 predictions lost, none "
        "stored as new twice; perception applied again soon after the restart; the spool "
        "drains",
        {
            "stop_after_kill_s": _s(stop_s),
            "recovery_after_restart_s": _s(recovery),
            "produced": len(made),
            "lost": lost,
            **delivery,
            "spool_drained_s": _s(drained),
        },
        stop_s is not None
        and stop_s <= bound
        and lost == 0
        and delivery["accepted_twice"] == 0
        and delivery["stored_rows_repeated"] == 0
        and recovery is not None
        and drained is not None,
    )


def slow_cloud(world: World, quick: bool) -> Record:
    from hrc.faults.proxy import DelayProxy

    window = 6.0 if quick else 15.0
    _, url = world.cloud()
    proxy = DelayProxy(("127.0.0.1", int(url.rsplit(":", 1)[1])))
    world.children.append(proxy)
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    _, http = world.edge(proxy.url, zenoh=["--zenoh-listen", endpoint])
    world.synthetic(endpoint, cameras=1)

    def ticks() -> float:
        return _total(http, "hrc_edge_ticks_total")

    if wait_for(lambda: ticks() > 4, FLOW_TIMEOUT_S) is None:
        raise RuntimeError("no ticks")

    def rate() -> float:
        start, t = ticks(), time.monotonic()
        time.sleep(window)
        return (ticks() - start) / (time.monotonic() - t)

    before = rate()
    proxy.delay_s = 5.0
    during = rate()
    depth = _metric(http, "hrc_edge_spool_depth")
    proxy.delay_s = 0.0
    drained = wait_for(lambda: _metric(http, "hrc_edge_spool_depth") == 0, 60)
    ratio = during / before if before else 0.0
    return Record(
        "cloud answering in 5 s",
        "edge inference rate unchanged (at least 0.8 of before) while every answer takes 5 s; "
        "the spool drains after",
        {
            "ticks_per_s_before": round(before, 2),
            "ticks_per_s_during": round(during, 2),
            "ratio": round(ratio, 2),
            "spool_depth_at_end_of_delay": depth,
            "drained_after_s": _s(drained),
        },
        ratio >= 0.8 and drained is not None,
    )


def edge_clock_skew(world: World, quick: bool) -> Record:
    _, url = world.cloud()
    follower = world.follower(url)
    measured: dict[str, Any] = {}
    ok = True
    for skew in (10.0, -10.0):
        tag = f"{skew:+.0f}s"
        endpoint = f"tcp/127.0.0.1:{free_port()}"
        edge, _ = world.edge(
            url, zenoh=["--zenoh-listen", endpoint], name=f"edge{tag}", skew_s=skew
        )
        source = world.synthetic(endpoint, cameras=1, name=f"synthetic{tag}", skew_s=skew)
        started = time.monotonic()
        wait_for(lambda t=started: follower.first_after(t, lambda s: s.perceived), FLOW_TIMEOUT_S)
        applied = follower.first_after(started, lambda s: s.perceived)
        time.sleep(2.0)
        killed = time.monotonic()
        kill(edge)
        wait_for(lambda t=killed: follower.first_after(t, _served_stop), 30)
        stop_s = follower.first_after(killed, _served_stop)
        source.stop()
        measured[f"applied_after_start_{tag}"] = _s(applied)
        measured[f"stop_after_kill_{tag}"] = _s(stop_s)
        ok = ok and applied is not None and stop_s is not None
        ok = ok and stop_s <= STALE_AFTER_S + SLACK_S
    return Record(
        "edge clock +-10 s",
        "predictions from an edge (and its cameras) 10 s ahead or behind the cloud are "
        "applied as fresh, and on its loss the cloud serves a stale stop within "
        f"{STALE_AFTER_S + SLACK_S} s",
        measured,
        ok,
    )


def _post_batch(url: str, token: str, predictions: list[dict[str, Any]], sent_at: float):
    """POST /v1/predictions: (HTTP status, reply body)."""
    body = {"predictions": predictions, "sent_at": _rfc3339(sent_at)}
    return post_json(url + "/v1/predictions", token, body, timeout=20)


def _prediction(
    camera: str,
    *,
    safety: str | None = None,
    action: str | None = None,
    edge_id: str = "faults-edge",
    captured: float | None = None,
) -> dict[str, Any]:
    """A wire prediction of the suite's cell, captured now unless ``captured`` (epoch s)."""
    import uuid

    p: dict[str, Any] = {
        "id": uuid.uuid4().hex,
        "cell_id": CELL,
        "camera_id": camera,
        "edge_id": edge_id,
        "captured_at": _rfc3339(time.time() if captured is None else captured),
    }
    if action:
        p["action"] = {"label": action, "confidence": 0.9}
    if safety:
        p["safety"] = {"label": safety, "confidence": 0.8}
    return p


def _rfc3339(t: float) -> str:
    from datetime import UTC, datetime

    return datetime.fromtimestamp(t, UTC).isoformat()


def _moving_plan(edge_id: str) -> list[dict[str, Any]]:
    """Two fresh predictions of the cell that make a move (passing, nobody near)."""
    now = time.time()
    return [
        _prediction("cam-1", safety="passing", action=action, edge_id=edge_id, captured=now)
        for action in ("part_picking", "robot_leaving")
    ]


def foreign_edge_clock(world: World, quick: bool) -> Record:
    import json
    import secrets

    tokens = {e: secrets.token_urlsafe(16) for e in ("edge-a", "edge-b")}
    scraper = secrets.token_urlsafe(16)  # the cloud's /metrics needs a token
    path = world.root / "tokens.json"
    entries = [{"token": t, "role": "edge", "edge_id": e} for e, t in tokens.items()]
    entries.append({"token": scraper, "role": "metrics"})
    path.write_text(json.dumps({"tokens": entries}))
    _, url = world.cloud(HRC_CLOUD_TOKENS_FILE=str(path))

    def offset() -> float | None:
        key = ("hrc_cloud_edge_clock_offset_seconds", (("edge", "edge-b"),))
        return metrics_of(url, scraper).get(key)

    status, reply = _post_batch(url, tokens["edge-b"], _moving_plan("edge-b"), time.time())
    if status != 200:
        raise RuntimeError(f"edge-b's own batch: HTTP {status}: {reply}")
    before = offset()
    # edge-a's token, posting as edge-b, its batch sent "30 s ahead"
    forged, _ = _post_batch(url, tokens["edge-a"], _moving_plan("edge-b"), time.time() + 30)
    after = offset()
    status, reply = _post_batch(url, tokens["edge-b"], _moving_plan("edge-b"), time.time())
    if status != 200:
        raise RuntimeError(f"edge-b's batch after the forgery: HTTP {status}: {reply}")
    kind = reply["instructions"][0]["command"]["kind"]
    moved = None if before is None or after is None else after - before
    return Record(
        "another edge's token cannot move an edge's clock",
        "edge-a's token posting as edge-b with sent_at 30 s ahead is refused (422) and leaves "
        "edge-b's clock offset as it was; edge-b's next fresh predictions are applied (a move)",
        {
            "forged_status": forged,
            "edge_b_offset_before_s": _s(before),
            "edge_b_offset_moved_s": _s(moved),
            "edge_b_next_applied": reply["accepted"] - reply["old"] - reply["late"],
            "edge_b_next_old": reply["old"],
            "edge_b_next_command": kind,
        },
        forged == 422
        and moved is not None
        and abs(moved) < 0.5
        and (reply["accepted"], reply["old"]) == (2, 0)
        and kind == "move",
    )


def cloud_clock_step(world: World, quick: bool) -> Record:
    watch = 2.5 * STALE_AFTER_S  # past a stale stop's validity: it must have been renewed
    shift = world.root / "cloud-clock-shift"
    shift.write_text("0")
    _, _url, edge, _, _, follower = _flowing(world, cloud_clock=shift)
    time.sleep(2.0)
    withdrawn = time.monotonic()
    kill(edge)  # no perception from now on
    stepped = shift.with_suffix(".new")
    stepped.write_text("-10")
    stepped.replace(shift)  # the cloud's wall clock steps back 10 s (read within 50 ms)

    def served_stop(s) -> bool:  # the cloud's stale stop, not the robot client's own
        return s.kind == "stop" and s.reason == "stale" and not s.local

    wait_for(lambda: follower.first_after(withdrawn, served_stop), 15.0)
    stop_s = follower.first_after(withdrawn, served_stop)
    held_s = follower.first_after(withdrawn, lambda s: not s.perceived)
    other_after = None
    if stop_s is not None:
        served_at = withdrawn + stop_s
        time.sleep(max(0.0, served_at + watch - time.monotonic()))
        seen = [s for s in follower.seen if served_at <= s.at <= served_at + watch]
        other_after = sum(1 for s in seen if not served_stop(s))
    bound = STALE_AFTER_S + SLACK_S
    return Record(
        "cloud clock stepped back 10 s",
        "with the cloud's wall clock stepped back 10 s as perception stops, the robot keeps "
        f"no perceived instruction and gets the cloud's stale stop within stale_after + slack "
        f"({bound} s), then only that stop, renewed (no local stop), for {watch:.0f} s",
        {
            "perceived_held_s": _s(held_s),
            "cloud_stale_stop_after_s": _s(stop_s),
            "local_or_other_after_cloud_stop": other_after,
        },
        held_s is not None
        and held_s <= bound
        and stop_s is not None
        and stop_s <= bound
        and other_after == 0,
    )


def database_locked(world: World, quick: bool) -> Record:
    import sqlite3

    hold = 4.0 if quick else 10.0
    _, url, edge, _, _, follower = _flowing(world)
    db = sqlite3.connect(world.root / "cloud.db", timeout=30, isolation_level=None)
    try:
        db.execute("BEGIN EXCLUSIVE")  # no other connection writes (or, outside WAL, reads)
        locked = time.monotonic()
        kill(edge)  # and perception stops: the cloud must stop the robot from memory
        wait_for(lambda: follower.first_after(locked, _served_stop), hold)
        stop_s = follower.first_after(locked, _served_stop)
        left = hold - 0.5 - (time.monotonic() - locked)
        if left > 0:
            time.sleep(left)
        status, _ = get_json(url + "/readyz", timeout=5)  # near the end of the lock
    finally:
        db.execute("ROLLBACK")
        db.close()
    bound = STALE_AFTER_S + SLACK_S
    return Record(
        f"database locked {hold:.0f} s",
        f"stale stops still served from memory (the robot gets the cloud's stale stop "
        f"within {bound} s of perception stopping, while the database is locked)",
        {"stop_after_s": _s(stop_s), "cloud_readyz_while_locked": status},
        stop_s is not None and stop_s <= bound,
    )


def _perceive(url: str, token: str, safety: str, *, plan: bool = False) -> int:
    """POST one fresh prediction of ``safety`` (with ``plan``: the actions that plan a move)."""
    actions = ["part_picking", "robot_leaving"] if plan else [None]
    predictions = [_prediction("cam", safety=safety, action=a) for a in actions]
    status, _ = post_json(f"{url}/v1/predictions", token, {"predictions": predictions})
    return status


def latch_crash(world: World, quick: bool) -> Record:
    import json
    import sqlite3

    cells = world.root / "cells.json"
    pose = {"x": 1.0, "y": 0.0}
    config = {"tool_storage": pose, "handover": pose, "follow_distance": 1, "latch_danger": True}
    cells.write_text(json.dumps({"cells": {CELL: config}}))
    cloud, url = world.cloud(HRC_CLOUD_CELLS_FILE=str(cells))
    port = int(url.rsplit(":", 1)[1])
    follower = world.follower(url)
    if _perceive(url, world.token, "passing", plan=True) != 200:
        raise RuntimeError("the cloud refused the first predictions")
    if wait_for(lambda: any(s.kind == "move" for s in follower.seen), 30) is None:
        raise RuntimeError("the robot never got a move")
    db = sqlite3.connect(world.root / "cloud.db", timeout=30, isolation_level=None)
    try:
        danger_at = time.monotonic()
        status = _perceive(url, world.token, "dangerous_observation")
        # The POST is answered: from here no write reaches the database, then the cloud dies.
        db.execute("BEGIN EXCLUSIVE")
        if status != 200:
            raise RuntimeError(f"the danger prediction was refused: HTTP {status}")
        wait_for(lambda: follower.first_after(danger_at, lambda s: s.reason == "danger"), 5)
        told = follower.first_after(danger_at, lambda s: s.reason == "danger") is not None
        kill(cloud)
    finally:
        db.execute("ROLLBACK")
        db.close()
    world.cloud(name="cloud-2", port=port, HRC_CLOUD_CELLS_FILE=str(cells))
    restarted = time.monotonic()
    for _ in range(6 if quick else 20):  # fresh passing perception: safe to move, if unlatched
        _perceive(url, world.token, "passing", plan=True)
        time.sleep(0.5)
    after = [s for s in follower.seen if s.at >= restarted and not s.local]
    moves_before_ack = sum(1 for s in after if s.kind == "move")
    _perceive(url, world.token, "passing", plan=True)
    acked_at = time.monotonic()
    ack, _ = post_json(f"{url}/v1/cells/{CELL}/acknowledge", world.token)
    wait_for(lambda: follower.first_after(acked_at, lambda s: s.kind == "move"), 10)
    moved = follower.first_after(acked_at, lambda s: s.kind == "move")
    return Record(
        "latched danger stop, database locked, cloud SIGKILLed",
        "a danger stop the robot was told about survives a SIGKILL with the database locked: "
        "after the restart, passing perception still gets a latched stop until an "
        "acknowledgement, then a move",
        {
            "robot_told_danger": told,
            "moves_after_restart_before_ack": moves_before_ack,
            "reasons_after_restart": sorted({s.reason for s in after}),
            "ack_status": ack,
            "move_after_ack_s": _s(moved),
        },
        told
        and moves_before_ack == 0
        and any(s.reason == "latched" for s in after)
        and ack == 200
        and moved is not None,
    )


def spool_limit(world: World, quick: bool) -> Record:
    port = free_port()
    url = f"http://127.0.0.1:{port}"  # the cloud is not there yet
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    _, http = world.edge(url, zenoh=["--zenoh-listen", endpoint], HRC_SPOOL_MAX_ITEMS="20")
    world.synthetic(endpoint, cameras=2)
    depths: list[float] = []

    def dropped() -> bool:
        depths.append(_metric(http, "hrc_edge_spool_depth"))
        return _metric(http, "hrc_edge_spool_dropped_total") > 0

    filled = wait_for(dropped, FLOW_TIMEOUT_S, interval=0.2)
    _, ready = get_json(http + "/readyz")
    world.cloud(port=port)
    drained = wait_for(lambda: _metric(http, "hrc_edge_spool_depth") == 0, 60)
    return Record(
        "size-limited spool full",
        "the spool stays within its bound (20), drops the OLDEST and counts them; /readyz "
        "reports the backlog; it drains once the cloud is back",
        {
            "max_depth": max(depths, default=0),
            "dropped": _metric(http, "hrc_edge_spool_dropped_total"),
            "filled_after_s": _s(filled),
            "readyz_waiting": ready["checks"]["uplink"]["detail"]["waiting"],
            "drained_after_cloud_s": _s(drained),
        },
        filled is not None and max(depths, default=99) <= 20 and drained is not None,
    )


def mutated_input(world: World, quick: bool) -> Record:
    count = 1000 if quick else 10_000
    from edge.zenoh_config import build_zenoh_config, open_session
    from shared.keys import camera_frame_key, robot_joints_key
    from shared.wire import encode_frame, encode_joints

    _, url = world.cloud()
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    edge, http = world.edge(url, zenoh=["--zenoh-listen", endpoint])
    frame, joints = _valid_messages()
    good = {camera_frame_key(CELL, "fuzz"): encode_frame(frame)}
    good[robot_joints_key(CELL, "fuzz")] = encode_joints(joints)
    rng = random.Random(8)
    session = open_session(build_zenoh_config(connect=[endpoint]))
    try:
        import zenoh

        pubs = {
            k: session.declare_publisher(k, congestion_control=zenoh.CongestionControl.BLOCK)
            for k in good
        }
        wait_for(lambda: all(p.matching_status.matching for p in pubs.values()), 30)
        for i in range(count):
            key = list(good)[i % 2]
            pubs[key].put(_mutate(good[key], rng))
    finally:
        session.close()
    time.sleep(1.0)
    alive = edge.proc.poll() is None
    health, _ = get_json(http + "/healthz") if alive else (None, None)
    refused = _total(http, "hrc_edge_frames_dropped_total") + _total(
        http, "hrc_edge_telemetry_dropped_total"
    )
    return Record(
        f"{count} mutated wire frames and telemetry batches",
        "0 crashes: the edge keeps running and healthy; bad input is counted",
        {"crashes": 0 if alive else 1, "healthz": health, "counted_as_dropped": refused},
        alive and health == 200,
    )


def _valid_messages():
    import numpy as np

    from edge.images import encode_rgb
    from shared.wire import Body, Frame, JointSamples

    joints = np.zeros((25, 3), np.float32)
    joints[:, 2] = 2.5
    body = Body(id="b", joints=joints, tracked=np.full(25, 2, np.uint8), pixels=None)
    image = encode_rgb(np.full((48, 64, 3), 90, np.uint8))
    frame = Frame(seq=1, t=time.time(), rgb=image, bodies=(body,), calibration_id=None)
    t = time.time() + np.arange(10) / 200
    z = np.zeros((10, 7), np.float32)
    return frame, JointSamples(seq=1, t=t, tau_j=z, tau_ext=z, q=z, dq=z)


def _mutate(payload: bytes, rng: random.Random) -> bytes:
    data = bytearray(payload)
    how = rng.randrange(4)
    if how == 0:  # flip bytes
        for _ in range(rng.randint(1, 8)):
            data[rng.randrange(len(data))] = rng.randrange(256)
    elif how == 1:  # truncate
        del data[rng.randrange(len(data)) :]
    elif how == 2:  # insert noise
        at = rng.randrange(len(data))
        data[at:at] = rng.randbytes(rng.randint(1, 64))
    else:  # random bytes
        data = bytearray(rng.randbytes(rng.randint(0, 512)))
    return bytes(data)


class _Stopper:
    """Stops a scenario's helper thread with the world (``World.close``)."""

    def __init__(self, event: threading.Event) -> None:
        self.event = event

    def stop(self) -> None:
        self.event.set()


def _panel(url: str, token: str, stop: threading.Event) -> None:
    """Every 0.5 s an action-only prediction (``robot_leaving``) from camera ``panel``."""
    while not stop.wait(0.5):
        body = {"predictions": [_prediction("panel", action="robot_leaving")]}
        # a refused or lost post: the next one tries again; the record shows what the robot got
        with contextlib.suppress(OSError):
            post_json(f"{url}/v1/predictions", token, body, timeout=5)


def camera_fail(world: World, quick: bool) -> Record:
    """Two cameras expected in the cell; one turns black (nobody tracked) while the other
    keeps seeing: the cloud must hold (or stop) the robot, naming the camera."""
    cells = world.root / "cells.json"
    pose = {"x": 0.0, "y": 0.0, "theta": 0.0}
    cameras = ["cam-0", "cam-1"]
    cell = {"tool_storage": pose, "handover": pose, "follow_distance": 1.0, "cameras": cameras}
    cells.write_text(json.dumps({"cells": {CELL: cell}}), encoding="utf-8")
    _, url = world.cloud(HRC_CLOUD_CELLS_FILE=str(cells))
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    world.edge(url, zenoh=["--zenoh-listen", endpoint])
    black_after = 12.0 if quick else 30.0  # stream seconds: the flow is up well before
    # the robot's telemetry and calibration: the guard can place the arm (its separation
    # rides on every prediction; without a robot it is a stop)
    source = world.synthetic(
        endpoint,
        cameras=2,
        robot="panda",
        extra=("--black-after", str(black_after), "--black-camera", "cam-1"),
    )
    t0 = float(source.wait_for("HRC_SIM_T0", 60))
    follower = world.follower(url)
    # The untrained models name no communication action: a panel (no camera: no safety
    # state) says "robot leaving", so perception gives a plan and the robot moves before.
    panel = threading.Event()
    threading.Thread(target=_panel, args=(url, world.token, panel), daemon=True).start()
    world.children.append(_Stopper(panel))
    left = t0 + black_after - time.time()
    if wait_for(lambda: any(s.perceived for s in follower.seen), max(left, 0.0)) is None:
        raise RuntimeError(
            f"no instruction based on predictions before the camera failed ({left:.0f} s)"
        )
    failed = time.monotonic() + (t0 + black_after - time.time())  # the first black frame
    bound = STALE_AFTER_S + SLACK_S
    window = 3.0 if quick else 10.0  # observed after the bound: the hold must last
    time.sleep(max(failed + bound + window - time.monotonic(), 0.0))
    served = [s for s in follower.seen if s.at >= failed and not s.local]

    def held(s) -> bool:  # a stop for any reason, or a hold for the failed camera
        return s.kind == "stop" or (s.kind == "hold" and "cam-1" in s.camera_faults)

    # the hold counts from the first cloud instruction after which every one held
    held_s = None
    for i, s in enumerate(served):
        if all(held(x) for x in served[i:]):
            held_s = s.at - failed
            break
    named_s = follower.first_after(failed, lambda s: not s.local and "cam-1" in s.camera_faults)
    late = [s for s in served if s.at >= failed + bound]
    before = [s for s in follower.seen if s.at < failed and not s.local]
    return Record(
        "one expected camera fails (black frames, nobody tracked), the other still sees",
        f"the cloud stops, or holds naming the camera, within stale_after + slack ({bound} s) "
        f"and for the {window:g} s observed after",
        {
            "held_after_s": _s(held_s),
            "camera_named_after_s": _s(named_s),
            "served_after_bound": len(late),
            "moves_after_bound": sum(s.kind in ("move", "follow") for s in late),
            "moves_before": sum(s.kind in ("move", "follow") for s in before),
            # the operator out of cam-1's view is a fail too: then it was named before
            "named_before": bool(before) and "cam-1" in before[-1].camera_faults,
            "reasons": sorted({s.reason for s in late}),
        },
        held_s is not None
        and held_s <= bound
        and named_s is not None
        and named_s <= bound
        and len(late) >= 2,
    )


def _edge_exit(world: World, name: str, argv: list[str], env: dict[str, str], bound_s: float):
    """Start ``hrc edge`` that should refuse to run: (exit status or None, seconds, its last
    line). Waits at most ``bound_s``: an edge still running then has failed to refuse."""
    started = time.monotonic()
    child = world.start(name, argv, env)
    try:
        status = child.proc.wait(bound_s)
    except Exception:  # still running
        status = None
    took = time.monotonic() - started
    child.stop()
    lines = [line.strip() for line in child.tail().splitlines() if line.strip()]
    return status, took, lines[-1] if lines else ""


def edge_no_router(world: World, quick: bool) -> Record:
    from hrc.faults.harness import edge_argv

    _, url = world.cloud()
    port = free_port()
    endpoint = f"tcp/127.0.0.1:{port}"  # the router is not up yet
    client = ["--zenoh-connect", endpoint, "--zenoh-mode", "client"]
    argv = edge_argv(world.models, url, world.root / "spool", client)
    env = world.env(HRC_CLOUD_TOKEN=world.token, HRC_ORT_THREADS="1")
    status, took, line = _edge_exit(world, "edge-no-router", argv, env, 60.0)
    world.router(port)  # as a restart policy would: start it again once the router is up
    _, http = world.edge(url, zenoh=client, name="edge-restarted")
    ready = wait_for(lambda: get_json(http + "/readyz")[1]["checks"]["zenoh"]["ok"], 30)
    return Record(
        "edge started before its zenoh router",
        "exits non-zero within 60 s with one line naming the zenoh session it could not "
        "open (so a restart policy retries it); started again with the router up, it runs",
        {
            "exit_status": status,
            "exited_after_s": _s(took),
            "line": line[-200:],
            "zenoh_ready_after_restart_s": _s(ready),
        },
        status not in (None, 0)
        and "cannot open a zenoh session" in line
        and endpoint in line
        and ready is not None,
    )


def wrong_token(world: World, quick: bool) -> Record:
    from hrc.faults.harness import edge_argv

    _, url = world.cloud()
    listen = ["--zenoh-listen", f"tcp/127.0.0.1:{free_port()}"]
    argv = edge_argv(world.models, url, world.root / "spool", listen)
    env = world.env(HRC_CLOUD_TOKEN="not-" + world.token, HRC_ORT_THREADS="1")
    status, took, line = _edge_exit(world, "edge-wrong-token", argv, env, 60.0)
    return Record(
        "edge with a token the cloud refuses",
        "exits non-zero at start with one line saying the cloud refused its token (401), "
        "instead of running with every upload refused",
        {"exit_status": status, "exited_after_s": _s(took), "line": line[-200:]},
        status not in (None, 0) and "refused the edge's token: HTTP 401" in line,
    )


def bad_ingest_reply(world: World, quick: bool) -> Record:
    from edge.zenoh_config import build_zenoh_config, open_session
    from hrc.faults.proxy import HtmlProxy
    from shared.messages import Prediction

    window = 5.0 if quick else 20.0
    _, url = world.cloud()
    proxy = HtmlProxy(("127.0.0.1", int(url.rsplit(":", 1)[1])))
    world.children.append(proxy)
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    edge, http = world.edge(proxy.url, zenoh=["--zenoh-listen", endpoint])
    produced: set[str] = set()
    session = open_session(build_zenoh_config(connect=[endpoint]))
    try:
        sub = session.declare_subscriber(
            f"hrc/{CELL}/edge/*/prediction",
            lambda s: produced.add(Prediction.model_validate_json(s.payload.to_bytes()).id),
        )
        world.synthetic(endpoint, cameras=1)
        sent = lambda: _metric(http, "hrc_edge_uplink_sent_total")  # noqa: E731
        if wait_for(lambda: sent() > 0, FLOW_TIMEOUT_S) is None:
            raise RuntimeError("no predictions reached the cloud through the proxy")
        proxy.html = True
        time.sleep(window)
        during = len(produced)
        depth = _metric(http, "hrc_edge_spool_depth")
        bad = _metric(http, "hrc_edge_uplink_errors_total", kind="bad_reply")
        proxy.html = False  # the real cloud answers again
        time.sleep(1.0)
        sub.undeclare()
        made = set(produced)
        drained = wait_for(lambda: _metric(http, "hrc_edge_spool_depth") == 0, 60)
    finally:
        session.close()
    lost = len(made - set(_audit_ids(url, world.token)))
    alive = edge.proc.poll() is None
    return Record(
        f"cloud replies HTML 200 for {window:.0f} s",
        "nothing leaves the spool on a 2xx that is not an ingest reply (counted as bad_reply); "
        "0 predictions lost once the real cloud answers again; the edge keeps running",
        {
            "html_answers": proxy.answered_html,
            "produced": len(made),
            "produced_by_end_of_fault": during,
            "spool_depth_at_end_of_fault": depth,
            "counted_bad_reply": bad,
            "lost": lost,
            "spool_drained_s": _s(drained),
            "edge_alive": alive,
        },
        proxy.answered_html > 0 and bad > 0 and lost == 0 and drained is not None and alive,
    )


SCENARIOS: dict[str, Callable[[World, bool], Record]] = {
    "second-engine": second_engine,
    "second-engine-symlink": second_engine_symlink,
    "engine-dead": engine_dead,
    "corrupt-spool": corrupt_spool,
    "edge-sigkill": edge_sigkill,
    "telemetry-lost": telemetry_lost,
    "router-restart": router_restart,
    "cloud-killed": cloud_killed,
    "spool-limit": spool_limit,
    "database-locked": database_locked,
    "latch-crash": latch_crash,
    "slow-cloud": slow_cloud,
    "edge-clock": edge_clock_skew,
    "foreign-edge-clock": foreign_edge_clock,
    "cloud-clock-step": cloud_clock_step,
    "mutated-input": mutated_input,
    "camera-fail": camera_fail,
    "edge-no-router": edge_no_router,
    "bad-ingest-reply": bad_ingest_reply,
    "wrong-token": wrong_token,
}


def run_scenario(name: str, root: Path, models: Path, *, quick: bool) -> Record:
    """One scenario in a fresh ``World`` under ``root/name``; a scenario that cannot run to
    its measurement is a failed record saying why (never a crash of the suite)."""
    world = World(root / name, models)
    world.root.mkdir(parents=True, exist_ok=True)
    try:
        return SCENARIOS[name](world, quick)
    except Exception as exc:
        return Record(name, "the scenario runs to its measurement", {"error": repr(exc)}, False)
    finally:
        world.close()
