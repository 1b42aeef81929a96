"""Bearer tokens: who may call what (docs/cloud.md, "Auth").

The tokens file (``HRC_CLOUD_TOKENS_FILE``) is JSON::

    {"tokens": [{"token": "s3cret", "role": "edge"},
                {"token": "sha256:<64 hex>", "role": "robot", "cells": ["cell-1"]}]}

A token may be stored in the clear or as ``sha256:<hex>`` of its UTF-8 bytes; either way only
digests are kept in memory and a presented token is compared against every entry with
``hmac.compare_digest`` (no early exit, so timing does not say which entry came close).
Roles: ``admin`` may do everything; ``edge`` posts predictions (for the cells it lists, or
any cell when it lists none; as the ``edge_id`` it names, or any edge id when it names
none); ``robot`` reads the instructions of the cells it lists (at least one); ``viewer`` is
a person who only looks: it signs in to the dashboard and reads the cells it lists (every
cell when it lists none), never changes anything; ``metrics`` reads ``/metrics`` and nothing
else (a Prometheus scraper's token; admin tokens may read it too). The HTTP mapping
(401/403) lives in ``cloud.api.deps`` (bearer) and ``cloud.dashboard.auth`` (cookie); a
prediction outside an edge token's cells or edge id is refused on its own (422 naming its
index, ``cloud.api.predictions``).
"""

from __future__ import annotations

import hashlib
import hmac
import json
from collections.abc import Iterable
from dataclasses import dataclass
from enum import StrEnum
from pathlib import Path

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from cloud.errors import ConfigError
from shared.messages import Id

__all__ = ["Principal", "Role", "TokenEntry", "TokenTable", "hash_token", "read_tokens_file"]

_SHA_PREFIX = "sha256:"


class Role(StrEnum):
    ADMIN = "admin"
    EDGE = "edge"
    ROBOT = "robot"
    VIEWER = "viewer"
    METRICS = "metrics"  # a Prometheus scraper: /metrics and nothing else


@dataclass(frozen=True)
class Principal:
    """An authenticated caller. ``cells`` None means every cell."""

    role: Role
    cells: frozenset[str] | None
    name: str
    edge_id: str | None = None  # an edge token bound to one edge: its predictions only

    def may_access_cell(self, cell_id: str) -> bool:
        return self.cells is None or cell_id in self.cells


class TokenEntry(BaseModel):
    model_config = ConfigDict(extra="forbid")

    token: str = Field(min_length=1)
    role: Role
    cells: list[Id] = Field(default_factory=list)
    name: str | None = None
    edge_id: Id | None = Field(
        default=None, description="edge tokens: the only edge_id its predictions may carry"
    )

    @model_validator(mode="after")
    def _robot_needs_cells(self) -> TokenEntry:
        if self.role is Role.ROBOT and not self.cells:
            raise ValueError("a robot token must list the cells it may read")
        if self.edge_id is not None and self.role is not Role.EDGE:
            raise ValueError("only an edge token may name an edge_id")
        if self.role is Role.METRICS and self.cells:
            raise ValueError("a metrics token reads no cells: list none")
        if self.token.startswith(_SHA_PREFIX):
            hexpart = self.token[len(_SHA_PREFIX) :]
            if len(hexpart) != 64 or any(c not in "0123456789abcdefABCDEF" for c in hexpart):
                raise ValueError("sha256: tokens need exactly 64 hex digits after the prefix")
        return self


class _TokensFile(BaseModel):
    model_config = ConfigDict(extra="forbid")
    tokens: list[TokenEntry] = Field(min_length=1)


def hash_token(token: str) -> str:
    """The ``sha256:<hex>`` form of a clear token, for writing tokens files."""
    return _SHA_PREFIX + hashlib.sha256(token.encode()).hexdigest()


def _digest(entry_token: str) -> bytes:
    if entry_token.startswith(_SHA_PREFIX):
        return bytes.fromhex(entry_token[len(_SHA_PREFIX) :])
    return hashlib.sha256(entry_token.encode()).digest()


class TokenTable:
    """Digests of the accepted tokens and the principal each one stands for."""

    def __init__(self, entries: Iterable[TokenEntry]) -> None:
        self._entries: list[tuple[bytes, Principal]] = []
        seen: set[bytes] = set()
        for i, e in enumerate(entries):
            digest = _digest(e.token)
            if digest in seen:
                raise ConfigError(f"tokens: entry {i} repeats an earlier token")
            seen.add(digest)
            if e.role is Role.ADMIN or (e.role in (Role.EDGE, Role.VIEWER) and not e.cells):
                cells = None
            else:
                cells = frozenset(e.cells)
            name = e.name or f"{e.role}#{i}"
            self._entries.append((digest, Principal(e.role, cells, name, e.edge_id)))

    def __len__(self) -> int:
        return len(self._entries)

    @classmethod
    def from_file(cls, path: Path) -> TokenTable:
        return cls(read_tokens_file(path))

    def authenticate(self, token: str) -> Principal | None:
        """The principal of ``token``, or None. Compares against every entry."""
        presented = hashlib.sha256(token.encode("utf-8", "surrogatepass")).digest()
        found: Principal | None = None
        for digest, principal in self._entries:
            if hmac.compare_digest(presented, digest):
                found = principal
        return found


def read_tokens_file(path: Path) -> list[TokenEntry]:
    """The entries of a tokens file; ``ConfigError`` saying what is wrong and where."""
    try:
        raw = json.loads(Path(path).read_text(encoding="utf-8"))
    except OSError as exc:
        raise ConfigError(f"tokens file {path}: cannot read it ({exc.strerror})") from exc
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ConfigError(f"tokens file {path}: not JSON ({exc})") from exc
    try:
        return _TokensFile.model_validate(raw).tokens
    except ValidationError as exc:
        first = exc.errors()[0]
        where = ".".join(str(p) for p in first["loc"]) or "(top level)"
        raise ConfigError(
            f'tokens file {path}: {where}: {first["msg"]} (expected {{"tokens": '
            '[{"token": ..., "role": "admin"|"edge"|"robot"|"viewer"|"metrics", "cells": [...]}]})'
        ) from exc
