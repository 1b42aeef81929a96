"""deploy/make-secrets run for real (openssl and the project's own ``hrc tokens new``): the
secrets one cell's stack needs, the edge token bound to its edge id, digests only in the
cloud's tokens file."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from cloud.auth import Role, TokenTable

ROOT = Path(__file__).resolve().parents[2]
HRC = Path(sys.executable).with_name("hrc")

pytestmark = pytest.mark.skipif(
    shutil.which("openssl") is None or not HRC.exists(), reason="needs openssl and hrc"
)


@pytest.fixture(scope="module")
def secrets(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("site") / "secrets"
    env = {k: v for k, v in os.environ.items() if not k.startswith("HRC_")}
    env.update(HRC=str(HRC), HRC_CELL="cell-7", HRC_EDGE_ID="edge-box-7", HRC_ROBOT="panda-7")
    done = subprocess.run(
        [str(ROOT / "deploy" / "make-secrets"), str(out)],
        env=env, capture_output=True, text=True, timeout=180,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    return out


def _token(secrets: Path, name: str) -> str:
    return (secrets / f"{name}.token").read_text().strip()


def test_the_edge_token_is_bound_to_its_edge_id_and_cell(secrets):
    table = TokenTable.from_file(secrets / "tokens.json")
    edge = table.authenticate(_token(secrets, "edge"))
    assert edge.role is Role.EDGE
    assert edge.edge_id == "edge-box-7" and edge.cells == frozenset({"cell-7"})


def test_the_robot_token_reads_only_its_cell_and_the_admin_token_everything(secrets):
    table = TokenTable.from_file(secrets / "tokens.json")
    robot = table.authenticate(_token(secrets, "robot"))
    assert robot.role is Role.ROBOT and robot.cells == frozenset({"cell-7"})
    assert table.authenticate(_token(secrets, "admin")).role is Role.ADMIN


def test_the_metrics_token_is_prometheus_own(secrets):
    table = TokenTable.from_file(secrets / "tokens.json")
    scraper = table.authenticate(_token(secrets, "metrics"))
    assert scraper.role is Role.METRICS and scraper.name == "prometheus"


def test_the_tokens_file_keeps_only_digests(secrets):
    text = (secrets / "tokens.json").read_text()
    for name in ("edge", "robot", "admin", "metrics"):
        assert _token(secrets, name) not in text
    assert all(e["token"].startswith("sha256:") for e in json.loads(text)["tokens"])


def test_a_second_run_into_the_same_folder_is_refused_and_changes_nothing(secrets):
    before = (secrets / "tokens.json").read_bytes()
    done = subprocess.run(
        [str(ROOT / "deploy" / "make-secrets"), str(secrets)],
        env={**os.environ, "HRC": str(HRC)}, capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert done.returncode == 1 and "not empty" in done.stderr
    assert (secrets / "tokens.json").read_bytes() == before


def test_the_replicas_database_password_is_in_files_only_the_cloud_and_postgres_read(secrets):
    password = (secrets / "postgres" / "password").read_text().strip()
    assert len(password) >= 32
    host, _port, db, user, same = (secrets / "pgpass").read_text().strip().split(":")
    assert (host, db, user, same) == ("127.0.0.1", "hrc", "hrc", password)
    # libpq ignores a password file that anyone else may read
    assert (secrets / "pgpass").stat().st_mode & 0o077 == 0
    assert (secrets / "postgres" / "password").stat().st_mode & 0o077 == 0
