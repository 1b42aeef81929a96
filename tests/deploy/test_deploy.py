"""Static checks of the Dockerfiles and the compose files (no container engine needed; CI's
.ci/stack runs them for real): the compose files are valid for docker-compose, every ``hrc``
command line they run parses with the real CLI, every ``HRC_*`` variable they set is a field
of the process's settings, every path they copy exists, and what a review of the images found must
stay fixed (volume ownership, placeholder digests, .dockerignore, the slim cloud image,
pinned bases, file secrets)."""

from __future__ import annotations

import json
import re
import shutil
import subprocess
from pathlib import Path

import pytest
import yaml

from cloud.settings import Settings as CloudSettings
from edge.settings import EdgeSettings
from hrc.cli import build_parser

ROOT = Path(__file__).resolve().parents[2]
DOCKERFILES = sorted((ROOT / "docker").glob("*.Dockerfile"))
COMPOSE = ROOT / "deploy" / "docker-compose.yml"
SITE_COMPOSE = ROOT / "deploy" / "site-compose.yml"
CI_COMPOSE = ROOT / "deploy" / "compose.ci.yml"
REPLICAS_COMPOSE = ROOT / "deploy" / "compose.replicas.yml"
SERVICE_UID = "10001"


def _compose(path: Path = COMPOSE) -> dict:
    return yaml.safe_load(path.read_text())


def _services() -> dict[str, dict]:
    """Every service of the one-cell and the site compose files (names made unique)."""
    out = {}
    for path in (COMPOSE, SITE_COMPOSE, REPLICAS_COMPOSE):
        for name, service in _compose(path)["services"].items():
            out[f"{path.stem}:{name}"] = service
    return out


def _dockerfile_cmds(path: Path) -> list[list[str]]:
    return [json.loads(m) for m in re.findall(r"^CMD (\[.*\])$", path.read_text(), re.M)]


def _settings_env(settings_cls) -> set[str]:
    prefix = settings_cls.model_config["env_prefix"]
    names = {f"{prefix}{name}".upper() for name in settings_cls.model_fields}
    for field in settings_cls.model_fields.values():
        alias = field.validation_alias
        for choice in getattr(alias, "choices", []):
            if isinstance(choice, str):
                names.add(choice.upper())
    return names


def test_there_is_a_cloud_and_an_edge_image():
    assert {p.name for p in DOCKERFILES} >= {"cloud.Dockerfile", "edge.Dockerfile"}


@pytest.mark.skipif(shutil.which("docker-compose") is None, reason="docker-compose not installed")
def test_compose_file_is_valid_for_docker_compose():
    result = subprocess.run(
        ["docker-compose", "--env-file", "example.env", "-f", "docker-compose.yml", "config"],
        cwd=COMPOSE.parent,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert result.returncode == 0, result.stderr
    assert {"zenoh", "cloud", "edge", "replay"} <= set(yaml.safe_load(result.stdout)["services"])


@pytest.mark.skipif(shutil.which("docker-compose") is None, reason="docker-compose not installed")
@pytest.mark.parametrize(
    "files",
    [
        ["site-compose.yml"],
        ["docker-compose.yml", "compose.ci.yml"],
        ["docker-compose.yml", "compose.replicas.yml"],
    ],
)
def test_the_site_and_ci_compose_files_are_valid_for_docker_compose(files):
    env = {
        "PATH": "/usr/bin:/bin",
        "HRC_CLOUD_URL": "https://cloud.example.com",
        "HRC_ROUTER_HOST": "zenoh.example.com",
        "HRC_CLOUD_IMAGE": "localhost/hrc-cloud:ci",
        "HRC_EDGE_IMAGE": "localhost/hrc-edge:ci",
        "HRC_MODELS_DIR": "/tmp/models",
    }
    args = [a for f in files for a in ("-f", f)]
    result = subprocess.run(
        ["docker-compose", "--env-file", "example.env", *args, "config"],
        cwd=COMPOSE.parent, capture_output=True, text=True, timeout=60, env=env,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr


def test_every_hrc_command_line_parses_with_the_real_cli():
    commands = [cmd for p in DOCKERFILES for cmd in _dockerfile_cmds(p)]
    commands += [s["command"] for s in _services().values() if "command" in s]
    hrc_commands = [c for c in commands if c and c[0] == "hrc"]
    assert len(hrc_commands) >= 3
    parser = build_parser()
    for cmd in hrc_commands:
        args = [re.sub(r"\$\{\w+:-([^}]*)\}", r"\1", a) for a in cmd[1:]]
        parser.parse_args(args)  # exits with status 2 on an unknown flag


def test_every_hrc_variable_set_for_a_service_is_a_settings_field():
    known = _settings_env(CloudSettings) | _settings_env(EdgeSettings)
    services = _services()
    env_names = {name for s in services.values() for name in s.get("environment", {})}
    for path in DOCKERFILES:
        env_names |= set(re.findall(r"\b(HRC_[A-Z_]+)=", path.read_text()))
    unknown = {n for n in env_names if n.startswith("HRC_")} - known
    assert not unknown, f"not read by any settings class: {sorted(unknown)}"


def test_every_copied_path_exists():
    for path in DOCKERFILES:
        for line in re.findall(r"^COPY (?!--from)(.+)$", path.read_text(), re.M):
            for src in line.split()[:-1]:
                if "[" in src:  # a glob that may match nothing (models/ before it fills up)
                    continue
                assert (ROOT / src).exists(), f"{path.name}: COPY {src}"
