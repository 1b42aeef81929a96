"""The deployment files the static checks of tests/deploy/ read: compose files, Dockerfiles,
requirements.lock and pyproject.toml."""

from __future__ import annotations

import re
import tomllib
from pathlib import Path

import yaml
from packaging.requirements import Requirement

ROOT = Path(__file__).resolve().parents[2]
DOCKER = ROOT / "docker"
DEPLOY = ROOT / "deploy"


def read_compose(name: str = "docker-compose.yml") -> dict:
    return yaml.safe_load((DEPLOY / name).read_text())


def read_dockerfile(name: str) -> str:
    return (DOCKER / name).read_text()


def read_lock() -> dict[str, dict]:
    """name -> {"version", "hashes", "via"} from requirements.lock."""
    entries: dict[str, dict] = {}
    current = None
    for line in (ROOT / "requirements.lock").read_text().splitlines():
        if m := re.match(r"^([A-Za-z0-9_.-]+)==(\S+)", line):
            current = entries.setdefault(
                m[1].lower(), {"version": m[2], "hashes": [], "via": set()}
            )
        elif current and (h := re.search(r"--hash=sha256:([0-9a-f]{64})", line)):
            current["hashes"].append(h[1])
        elif current and (v := re.match(r"^\s+#\s+(?:via\s+)?([A-Za-z0-9_.-]+)", line)):
            current["via"].add(v[1].lower())
    return entries


def closure(roots: set[str], lock: dict[str, dict]) -> set[str]:
    children: dict[str, set[str]] = {}
    for name, entry in lock.items():
        for parent in entry["via"]:
            children.setdefault(parent, set()).add(name)
    seen, todo = set(), list(roots)
    while todo:
        name = todo.pop()
        if name not in seen:
            seen.add(name)
            todo.extend(children.get(name, ()))
    return seen


def read_pyproject() -> dict:
    return tomllib.loads((ROOT / "pyproject.toml").read_text())


def requirement_names(requirements: list[str]) -> set[str]:
    return {Requirement(r).name.lower() for r in requirements if not r.startswith("hrc")}


def looks_like_placeholder(hexdigest: str) -> bool:
    return len(set(hexdigest)) <= 2 or hexdigest in "0123456789abcdef" * 8
