"""Helpers of the OPC UA server tests: real processes (the server, the cloud), an asyncua client in
this process, guard messages on a real zenoh session, certificates made with cryptography."""

from __future__ import annotations

import contextlib
import datetime as dt
import json
import threading
import time
import uuid
from pathlib import Path
from typing import Any

import httpx
import zenoh
from cryptography import x509
from cryptography.hazmat.primitives import hashes, serialization
from cryptography.hazmat.primitives.asymmetric import rsa
from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

from hrc.faults.harness import CELL, HRC, World, free_port
from shared.guard import GuardMessage
from shared.keys import guard_key


def start_server(world: World, *args: str, cloud_url: str = "http://127.0.0.1:9") -> str:
    """``hrc opcua serve`` as a child; its endpoint once ready."""
    endpoint = f"opc.tcp://127.0.0.1:{free_port()}/hrc/"
    argv = [*HRC, "opcua", "serve", "--cell", CELL, "--cloud-url", cloud_url]
    argv += ["--endpoint", endpoint, "--wait", "1", *args]
    child = world.start("opcua", argv, world.env(HRC_CLOUD_TOKEN=world.token))
    return child.wait_for("HRC_OPCUA_ENDPOINT", 60)


def make_cert(dirpath: Path, name: str, uri: str, *, server: bool) -> tuple[Path, Path]:
    """A self-signed RSA 2048 / SHA-256 application certificate (DER) and key (PEM) with the
    application URI in subjectAltName, as OPC UA requires."""
    key = rsa.generate_private_key(public_exponent=65537, key_size=2048)
    subject = x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, name)])
    now = dt.datetime.now(dt.UTC)
    usage = [ExtendedKeyUsageOID.SERVER_AUTH if server else ExtendedKeyUsageOID.CLIENT_AUTH]
    cert = (
        x509.CertificateBuilder()
        .subject_name(subject)
        .issuer_name(subject)
        .public_key(key.public_key())
        .serial_number(x509.random_serial_number())
        .not_valid_before(now - dt.timedelta(minutes=5))
        .not_valid_after(now + dt.timedelta(days=1))
        .add_extension(
            x509.SubjectAlternativeName(
                [x509.UniformResourceIdentifier(uri), x509.DNSName("localhost")]
            ),
            critical=False,
        )
        .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
        .add_extension(
            x509.KeyUsage(
                digital_signature=True,
                content_commitment=True,
                key_encipherment=True,
                data_encipherment=True,
                key_agreement=False,
                key_cert_sign=False,
                crl_sign=False,
                encipher_only=False,
                decipher_only=False,
            ),
            critical=True,
        )
        .add_extension(x509.ExtendedKeyUsage(usage), critical=False)
        .sign(key, hashes.SHA256())
    )
    cert_path, key_path = dirpath / f"{name}-cert.der", dirpath / f"{name}-key.pem"
    cert_path.write_bytes(cert.public_bytes(serialization.Encoding.DER))
    key_path.write_bytes(
        key.private_bytes(
            serialization.Encoding.PEM,
            serialization.PrivateFormat.TraditionalOpenSSL,
            serialization.NoEncryption(),
        )
    )
    return cert_path, key_path


class GuardPublisher:
    """An edge's guard on a real zenoh session (listening): ``level``/``speed`` as set, at
    20 Hz while ``on`` is set."""

    def __init__(self) -> None:
        self.endpoint = f"tcp/127.0.0.1:{free_port()}"
        config = zenoh.Config()
        config.insert_json5("scouting/multicast/enabled", "false")
        config.insert_json5("listen/endpoints", json.dumps([self.endpoint]))
        self.session = zenoh.open(config)
        self.publisher = self.session.declare_publisher(guard_key(CELL))
        self.level, self.speed = "safe", 1.0
        self.on = threading.Event()
        self._done = threading.Event()
        self._seq = 0
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._done.wait(0.05):
            if not self.on.is_set():
                continue
            self._seq += 1
            now = time.time()
            message = GuardMessage(
                CELL,
                "edge-1",
                self._seq,
                now,
                now,
                self.level,
                self.speed,
                2.0,
                0.5,
                None,
                "clear",
                0.2,
            )
            self.publisher.put(message.encode())

    def close(self) -> None:
        self._done.set()
        self._thread.join(2)
        self.publisher.undeclare()
        self.session.close()


class Perception:
    """POSTs, every 0.3 s while ``on`` is set, two fresh predictions that make the cloud plan
    a move (nobody near, the operator picking parts and the robot leaving)."""

    def __init__(self, url: str, token: str) -> None:
        self.url, self.token = url, token
        self.on = threading.Event()
        self._done = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        with httpx.Client(headers={"Authorization": f"Bearer {self.token}"}) as http:
            while not self._done.wait(0.3):
                if not self.on.is_set():
                    continue
                now = dt.datetime.now(dt.UTC).isoformat()
                body = {
                    "predictions": [_prediction(a, now) for a in ("part_picking", "robot_leaving")]
                }
                # a killed or stopped cloud: the test watches the stop
                with contextlib.suppress(httpx.HTTPError):
                    http.post(f"{self.url}/v1/predictions", json=body, timeout=2)

    def close(self) -> None:
        self._done.set()
        self._thread.join(5)


def _prediction(action: str, now: str) -> dict[str, Any]:
    return {
        "id": uuid.uuid4().hex,
        "cell_id": CELL,
        "camera_id": "cam-1",
        "edge_id": "edge-1",
        "captured_at": now,
        "action": {"label": action, "confidence": 0.9},
        "safety": {"label": "passing", "confidence": 0.8},
    }
