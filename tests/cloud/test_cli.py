"""``hrc cloud`` as a real process: refuses without tokens, --dev prints one admin token."""

from __future__ import annotations

import os
import queue
import subprocess
import sys
import threading
import time
from pathlib import Path

import httpx
import pytest

from tests.cloud.conftest import EDGE, auth, prediction, write_tokens

REPO = Path(__file__).resolve().parents[2]


def _env(tmp_path: Path, **extra: str) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("HRC_")}
    env["HRC_DATABASE_URL"] = f"sqlite:///{tmp_path / 'cli.db'}"
    env["PYTHONPATH"] = str(REPO)
    env.update(extra)
    return env


class Proc:
    def __init__(self, args: list[str], env: dict[str, str], cwd: Path) -> None:
        self.p = subprocess.Popen(
            [sys.executable, "-m", "hrc", *args],
            env=env, cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        )  # fmt: skip
        self.lines: queue.Queue[str] = queue.Queue()
        threading.Thread(target=self._pump, daemon=True).start()

    def _pump(self) -> None:
        for line in self.p.stdout:
            self.lines.put(line.rstrip("\n"))

    def value(self, key: str, timeout: float = 30.0) -> str:
        """The value of the first stdout line ``KEY=value``."""
        deadline = time.monotonic() + timeout
        while True:
            try:
                line = self.lines.get(timeout=max(0.01, deadline - time.monotonic()))
            except queue.Empty:
                raise AssertionError(f"no {key}= line within {timeout} s") from None
            if line.startswith(key + "="):
                return line.split("=", 1)[1]

    def stop(self) -> int:
        self.p.terminate()
        return self.p.wait(15)


@pytest.fixture
def run_cloud(tmp_path):
    procs: list[Proc] = []

    def start(*args: str, **env: str) -> Proc:
        proc = Proc(["cloud", "--port", "0", *args], _env(tmp_path, **env), tmp_path)
        procs.append(proc)
        return proc

    yield start
    for proc in procs:
        if proc.p.poll() is None:
            proc.stop()


def test_without_tokens_file_and_without_dev_it_refuses_with_one_line(run_cloud):
    proc = run_cloud()
    assert proc.p.wait(30) == 1
    err = proc.p.stderr.read().strip().splitlines()
    assert len(err) == 1
    assert "no tokens" in err[0] and "--dev" in err[0]


def test_dev_prints_one_machine_readable_admin_token_that_works(run_cloud):
    proc = run_cloud("--dev")
    token = proc.value("HRC_DEV_TOKEN")
    url = proc.value("HRC_CLOUD_URL")
    assert len(token) >= 32
    with httpx.Client(base_url=url, headers=auth(token), timeout=10) as c:
        assert c.get("/v1/cdm/rules").status_code == 200
        r = c.post("/v1/predictions", json={"predictions": [prediction("cell-1")]})
        assert r.status_code == 200  # the admin token also posts, like an edge
        assert c.get("/v1/cells/cell-1/instruction").status_code == 200
        assert c.get("/v1/cdm/rules", headers=auth("guess")).status_code == 401
    proc.stop()  # SIGTERM: a graceful shutdown (uvicorn then re-raises the signal)
    assert "Application shutdown complete" in proc.p.stderr.read()


def test_dev_token_can_be_given_in_the_environment(run_cloud):
    proc = run_cloud("--dev", HRC_CLOUD_DEV_TOKEN="launcher-chosen-token")
    assert proc.value("HRC_DEV_TOKEN") == "launcher-chosen-token"
    url = proc.value("HRC_CLOUD_URL")
    with httpx.Client(base_url=url, headers=auth("launcher-chosen-token"), timeout=10) as c:
        assert c.get("/readyz").json()["status"] == "ready"
        assert c.get("/v1/planner/tree").status_code == 200


def test_with_a_tokens_file_it_serves_without_dev_and_prints_no_token(run_cloud, tmp_path):
    tokens = write_tokens(tmp_path / "tokens.json")
    proc = run_cloud(HRC_CLOUD_TOKENS_FILE=str(tokens))
    url = proc.value("HRC_CLOUD_URL")
    with httpx.Client(base_url=url, headers=auth(EDGE), timeout=10) as c:
        assert c.post("/v1/predictions", json={"predictions": [prediction("c")]}).status_code == 200
    proc.stop()
    out = proc.p.stdout.read() if proc.p.stdout else ""
    assert "HRC_DEV_TOKEN" not in out


@pytest.fixture
def certificate(tmp_path):
    """A CA made now and a server certificate of it for localhost and 127.0.0.1."""
    import trustme

    ca = trustme.CA()
    cert = ca.issue_cert("localhost", "127.0.0.1")
    cert.private_key_pem.write_to_path(tmp_path / "tls.key")
    (tmp_path / "tls.crt").write_bytes(b"".join(p.bytes() for p in cert.cert_chain_pems))
    return ca, tmp_path / "tls.crt", tmp_path / "tls.key"


def test_with_a_certificate_and_key_it_serves_https_and_not_plain_http(
    run_cloud, tmp_path, certificate
):
    import ssl

    ca, cert_file, key_file = certificate
    tokens = write_tokens(tmp_path / "tokens.json")
    proc = run_cloud(
        HRC_CLOUD_TOKENS_FILE=str(tokens),
        HRC_CLOUD_TLS_CERTFILE=str(cert_file),
        HRC_CLOUD_TLS_KEYFILE=str(key_file),
    )
    url = proc.value("HRC_CLOUD_URL")
    assert url.startswith("https://127.0.0.1:")
    trust = ssl.create_default_context()
    ca.configure_trust(trust)
    with httpx.Client(base_url=url, verify=trust, timeout=10) as client:
        assert client.get("/readyz").status_code == 200
        posted = client.post("/v1/predictions", json={"predictions": [prediction("cell-1")]},
                             headers=auth(EDGE))  # fmt: skip
        assert posted.status_code == 200, posted.text
    with pytest.raises(httpx.ConnectError):  # a client that does not trust the CA
        httpx.get(f"{url}/readyz", timeout=10)
    with pytest.raises(httpx.HTTPError):  # plain HTTP on the HTTPS port gets no answer
        httpx.get(url.replace("https://", "http://") + "/readyz", timeout=10)


def test_a_certificate_without_its_key_is_refused_in_one_line(run_cloud, tmp_path, certificate):
    _, cert_file, _ = certificate
    tokens = write_tokens(tmp_path / "tokens.json")
    proc = run_cloud(HRC_CLOUD_TOKENS_FILE=str(tokens), HRC_CLOUD_TLS_CERTFILE=str(cert_file))
    assert proc.p.wait(30) == 1
    err = proc.p.stderr.read().strip().splitlines()
    assert len(err) == 1 and "tls_keyfile" in err[0], err


def test_a_key_that_does_not_match_the_certificate_is_refused_in_one_line(
    run_cloud, tmp_path, certificate
):
    import trustme

    _, cert_file, _ = certificate
    other_key = tmp_path / "other.key"
    trustme.CA().issue_cert("localhost").private_key_pem.write_to_path(other_key)
    tokens = write_tokens(tmp_path / "tokens.json")
    proc = run_cloud(
        HRC_CLOUD_TOKENS_FILE=str(tokens),
        HRC_CLOUD_TLS_CERTFILE=str(cert_file),
        HRC_CLOUD_TLS_KEYFILE=str(other_key),
    )
    assert proc.p.wait(30) == 1
    err = proc.p.stderr.read().strip().splitlines()
    assert len(err) == 1 and "certificate" in err[0], err


def test_dev_mode_from_the_environment_warns_as_loudly_as_the_flag(run_cloud):
    proc = run_cloud(HRC_CLOUD_DEV="true", HRC_CLOUD_DEV_TOKEN="env-dev-token")
    url = proc.value("HRC_CLOUD_URL")
    with httpx.Client(base_url=url, headers=auth("env-dev-token"), timeout=10) as c:
        assert c.get("/v1/cdm/rules").status_code == 200  # dev mode is on
    proc.stop()
    err = proc.p.stderr.read()
    assert "dev mode" in err and "admin token" in err and "not for production" in err
