"""Adding tokens to a tokens file (``hrc tokens new``).

A new token is 32 random bytes (``secrets.token_urlsafe``); only its ``sha256:`` digest is
written, so the tokens file holds nothing that lets a reader call the API and may be
readable by the service user (mode 0644). The clear token is returned once, for the caller
to hand to the edge or robot (a secret file); it cannot be recovered from the file.

The entry is validated with the cloud's own ``TokenEntry`` model and the whole file is read
back with ``read_tokens_file`` and ``TokenTable`` before it replaces the old one (written
beside it, then renamed), so a file this writes is one ``hrc cloud`` accepts.
"""

from __future__ import annotations

import json
import os
import secrets
import tempfile
from pathlib import Path
from typing import Any

from pydantic import ValidationError

from cloud.auth import TokenEntry, TokenTable, hash_token, read_tokens_file
from cloud.errors import ConfigError

__all__ = ["TOKENS_FILE_MODE", "new_token"]

#: Digests only: the service user (another uid in a container) must be able to read it.
TOKENS_FILE_MODE = 0o644


def new_token(path: Path, **fields: Any) -> str:
    """Append an entry with a fresh token to the tokens file at ``path`` (created when
    missing) and return the clear token. ``fields`` are ``TokenEntry`` fields other than
    ``token`` (``role``, ``cells``, ``name``, ...). Raises ``ConfigError`` when the entry or
    the existing file is invalid; the file is then left as it was."""
    path = Path(path)
    token = secrets.token_urlsafe(32)
    try:
        entry = TokenEntry(token=hash_token(token), **fields)
    except ValidationError as exc:
        first = exc.errors()[0]
        where = ".".join(str(p) for p in first["loc"]) or "entry"
        raise ConfigError(f"new token: {where}: {first['msg']}") from exc
    entries = read_tokens_file(path) if path.exists() else []
    if entry.name is not None and any(e.name == entry.name for e in entries):
        raise ConfigError(f"tokens file {path}: an entry named {entry.name!r} exists already")
    body = {"tokens": [e.model_dump(mode="json", exclude_none=True) for e in [*entries, entry]]}
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            json.dump(body, f, indent=2)
            f.write("\n")
        os.chmod(tmp, TOKENS_FILE_MODE)
        TokenTable(read_tokens_file(Path(tmp)))  # what hrc cloud will do with it
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return token
