"""The OPC UA server's user file: user names and salted password hashes (never passwords).

The file is JSON, ``{"users": {"NAME": "pbkdf2_sha256$ITERATIONS$SALT$HASH"}}`` (salt and hash
in base64), written by ``hrc opcua add-user``. PBKDF2-HMAC-SHA256 from the standard library:
the file can leak without giving the passwords away, and a login costs a few tens of ms.
"""

from __future__ import annotations

import base64
import hashlib
import hmac
import json
import os
import re
from pathlib import Path
from typing import Any

from hrc.opcua.errors import UserFileError

__all__ = ["UserFileError", "add_user", "hash_password", "load_users", "verify"]

ITERATIONS = 200_000
_NAME = re.compile(r"^[A-Za-z0-9_.@-]{1,64}$")
_SCHEME = "pbkdf2_sha256"


def hash_password(password: str, *, iterations: int = ITERATIONS, salt: bytes | None = None) -> str:
    salt = salt if salt is not None else os.urandom(16)
    digest = hashlib.pbkdf2_hmac("sha256", password.encode(), salt, iterations)
    b64 = base64.b64encode
    return f"{_SCHEME}${iterations}${b64(salt).decode()}${b64(digest).decode()}"


def verify(password: str, stored: str) -> bool:
    """Whether ``password`` matches the stored hash (constant time; False for a bad entry)."""
    try:
        scheme, iterations, salt, digest = stored.split("$")
        if scheme != _SCHEME:
            return False
        want = base64.b64decode(digest, validate=True)
        got = hashlib.pbkdf2_hmac(
            "sha256", password.encode(), base64.b64decode(salt, validate=True), int(iterations)
        )
    except (ValueError, TypeError):
        return False
    return hmac.compare_digest(got, want)


def load_users(path: Path) -> dict[str, str]:
    """name -> stored hash; ``UserFileError`` for a file that is not one (never empty)."""
    try:
        data: Any = json.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise UserFileError(f"user file {path}: cannot read it ({exc.strerror})") from None
    except ValueError as exc:
        raise UserFileError(f"user file {path}: not JSON ({exc})") from None
    users = data.get("users") if isinstance(data, dict) else None
    if not isinstance(users, dict) or not users:
        raise UserFileError(f'user file {path}: expected {{"users": {{NAME: HASH, ...}}}}')
    for name, stored in users.items():
        if not _NAME.match(name) or not isinstance(stored, str) or stored.count("$") != 3:
            raise UserFileError(f"user file {path}: bad entry for {name!r}")
    return dict(users)


def add_user(path: Path, name: str, password: str) -> None:
    """Add or replace ``name`` in the file (created if missing, mode 0600)."""
    if not _NAME.match(name):
        raise UserFileError(f"user name {name!r}: expected {_NAME.pattern}")
    if not password:
        raise UserFileError("empty password")
    users = load_users(path) if path.exists() else {}
    users[name] = hash_password(password)
    tmp = path.with_name(path.name + ".tmp")
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "w", encoding="utf-8") as f:
        json.dump({"users": users}, f, indent=2)
    tmp.replace(path)
