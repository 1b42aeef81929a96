"""The review findings of issue 12, each kept fixed by a static check (CI's .ci/stack also
checks the running containers): volume ownership, placeholder digests, .dockerignore, the
slim cloud image, floating bases, secrets in the environment, models in the edge image."""

from __future__ import annotations

import fnmatch
import re
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest
import yaml
from packaging.requirements import Requirement

ROOT = Path(__file__).resolve().parents[2]
DOCKER = ROOT / "docker"
DEPLOY = ROOT / "deploy"
IMAGE_OF = {"cloud": "cloud.Dockerfile", "edge": "edge.Dockerfile", "replay": "edge.Dockerfile"}
EDGE_ONLY = {"onnxruntime", "opencv-python-headless", "eclipse-zenoh", "numpy", "msgpack"}
CLOUD_ONLY = {"fastapi", "uvicorn", "sqlalchemy", "starlette"}


def _compose(name: str = "docker-compose.yml") -> dict:
    return yaml.safe_load((DEPLOY / name).read_text())


def _dockerfile(name: str) -> str:
    return (DOCKER / name).read_text()


def _lock() -> dict[str, dict]:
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


def _closure(roots: set[str], lock: dict[str, dict]) -> set[str]:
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


def _pyproject() -> dict:
    return tomllib.loads((ROOT / "pyproject.toml").read_text())


def _names(requirements: list[str]) -> set[str]:
    return {Requirement(r).name.lower() for r in requirements if not r.startswith("hrc")}


# --- volumes ---------------------------------------------------------------------------------


@pytest.mark.parametrize("compose", ["docker-compose.yml", "site-compose.yml"])
def test_every_named_volume_mount_point_exists_in_the_image_owned_by_the_service_user(compose):
    """Docker and podman give a new named volume the owner of the image's directory; one the
    image lacks is created owned by root, and uid 10001 cannot write its database there."""
    spec = _compose(compose)
    named = set(spec.get("volumes", {}))
    checked = 0
    for name, service in spec["services"].items():
        dockerfile = IMAGE_OF.get(name, "edge.Dockerfile" if name.startswith("edge") else None)
        for mount in service.get("volumes", []):
            source, target = mount.split(":")[:2]
            if source not in named:
                continue
            text = _dockerfile(dockerfile)
            owned = re.findall(r"install -d -o hrc -g hrc -m 0750 ([^\n\\]+)", text)
            assert owned and target in owned[0].split(), f"{name}: {target} not made in image"
            assert re.search(r"^USER 10001:10001$", text, re.M)
            assert re.search(r"useradd --system --uid 10001 ", text)
            checked += 1
    assert checked >= 2


# --- placeholder digests, pinned bases, file secrets -----------------------------------------


def _looks_like_placeholder(hexdigest: str) -> bool:
    return len(set(hexdigest)) <= 2 or hexdigest in "0123456789abcdef" * 8


def test_nothing_under_deploy_carries_a_placeholder_token_digest():
    """example.env once pointed at sha256:000.../111... digests (the edge got 401 forever);
    now no tokens are committed at all: deploy/make-secrets makes them on the box."""
    for path in DEPLOY.rglob("*"):
        if path.is_file():
            for digest in re.findall(r"sha256:([0-9a-fA-F]{64})", path.read_text()):
                assert not _looks_like_placeholder(digest.lower()), path
    assert not list(DEPLOY.rglob("tokens*.json")), "tokens files are made, not committed"
    env = (DEPLOY / "example.env").read_text()
    assert not re.search(r"(?i)token\s*=|password\s*=|replace-with", env)


def test_both_images_build_on_one_base_argument_pinned_by_digest():
    bases = set()
    for name in ("cloud.Dockerfile", "edge.Dockerfile"):
        text = _dockerfile(name)
        default = re.search(r"^ARG BASE=(\S+)$", text, re.M)
        assert default, name
        image, _, digest = default[1].partition("@sha256:")
        assert image.startswith("python:3.11-") and re.fullmatch(r"[0-9a-f]{64}", digest)
        assert not _looks_like_placeholder(digest)
        froms = re.findall(r"^FROM (\S+)", text, re.M)
        assert froms and all(f == "${BASE}" for f in froms), f"{name}: {froms}"
        assert len(froms) >= 2, f"{name} is not multi-stage"
        bases.add(default[1])
    assert len(bases) == 1


def test_the_zenoh_router_image_is_the_locked_zenoh_release():
    version = _lock()["eclipse-zenoh"]["version"]
    for compose in ("docker-compose.yml", "site-compose.yml"):
        assert _compose(compose)["services"]["zenoh"]["image"] == f"eclipse/zenoh:{version}"


def test_no_token_or_password_is_put_in_a_service_environment():
    for compose in ("docker-compose.yml", "site-compose.yml", "compose.ci.yml"):
        for name, service in _compose(compose)["services"].items():
            env = service.get("environment", {})
            assert "HRC_CLOUD_TOKEN" not in env and "HRC_CLOUD_DEV_TOKEN" not in env, name
            for key, value in env.items():
                assert not re.search(r"(?i)password|secret", key), (name, key)
                assert "token" not in key.lower() or key.endswith("_FILE"), (name, key)
                assert not str(value).startswith("sha256:"), (name, key)
    edge = _compose()["services"]["edge"]["environment"]
    assert edge["HRC_CLOUD_TOKEN_FILE"].startswith("/run/secrets/")


def test_every_service_uses_the_host_network():
    for compose in ("docker-compose.yml", "site-compose.yml"):
        for name, service in _compose(compose)["services"].items():
            assert service.get("network_mode") == "host", name
            assert "ports" not in service and "networks" not in service, name


# --- .dockerignore ---------------------------------------------------------------------------


def _ignored(path: str, patterns: list[str]) -> bool:
    """Docker's rule: the last matching pattern wins; "!" re-includes."""
    ignored = False
    for pattern in patterns:
        negate = pattern.startswith("!")
        body = pattern[1:] if negate else pattern
        body = body.rstrip("/")
        matches = (
            body == "**"
            or fnmatch.fnmatch(path, body)
            or path.startswith(body + "/")
            or fnmatch.fnmatch(path, body.replace("**/", "*/"))
            or (body.startswith("**/") and fnmatch.fnmatch(path.rsplit("/", 1)[-1], body[3:]))
        )
        if matches:
            ignored = not negate
    return ignored


def test_the_build_context_leaves_out_environments_secrets_and_state():
    patterns = [
        line.strip()
        for line in (ROOT / ".dockerignore").read_text().splitlines()
        if line.strip() and not line.startswith("#")
    ]
    for path in (".venv/lib/python3.11/site-packages/torch/__init__.py", ".git/HEAD",
                 "var/ci/stack.log", "deploy/secrets/edge.token", "tests/conftest.py",
                 "cloud/__pycache__/app.cpython-311.pyc", "hrc.egg-info/PKG-INFO"):  # fmt: skip
        assert _ignored(path, patterns), path
    for name in ("cloud.Dockerfile", "edge.Dockerfile"):
        for line in re.findall(r"^COPY (?!--from)(.+)$", _dockerfile(name), re.M):
            for source in line.split()[:-1]:
                source = source.replace("model[s]", "models")
                assert not _ignored(source, patterns), f"{name} copies {source}, ignored"
    for kept in ("repository.json", "fusion/edge/model.onnx", "fusion/edge/model.int8.json"):
        assert not _ignored(f"models/{kept}", patterns), kept
    for left in ("model.pt", "model.last.pt", "log.jsonl", "metrics.json"):
        assert _ignored(f"models/fusion/edge/{left}", patterns), left  # training stays out


# --- slim images -----------------------------------------------------------------------------


def test_the_cloud_extra_pulls_none_of_the_edges_dependencies_and_vice_versa():
    project = _pyproject()["project"]
    extras = project["optional-dependencies"]
    base = _names(project["dependencies"])
    lock = _lock()
    cloud = _closure(base | _names(extras["cloud"]) | _names(extras["postgres"]), lock)
    edge = _closure(base | _names(extras["edge"]), lock)
    assert not cloud & EDGE_ONLY, cloud & EDGE_ONLY
    assert not edge & CLOUD_ONLY, edge & CLOUD_ONLY
    assert "torch" not in cloud | edge


def test_the_cloud_image_copies_no_edge_code_and_the_edge_image_no_cloud_code():
    cloud, edge = _dockerfile("cloud.Dockerfile"), _dockerfile("edge.Dockerfile")
    assert not re.search(r"^COPY edge\b", cloud, re.M)
    assert re.search(r"install-locked /opt/hrc cloud,postgres$", cloud, re.M)
    assert not re.search(r"^COPY cloud\b", edge, re.M)
    assert re.search(r"install-locked /opt/hrc edge$", edge, re.M)


# --- models ----------------------------------------------------------------------------------


def test_the_edge_image_bakes_the_repository_models_and_a_models_mount_replaces_them():
    edge = _dockerfile("edge.Dockerfile")
    assert re.search(r"^COPY docker/models.txt model\[s\] /models/$", edge, re.M)
    assert re.search(r"HRC_MODELS=/models\b", edge)
    assert "export" not in edge and "torch" not in edge.lower().replace("torch-free", "")
    ci_edge = _compose("compose.ci.yml")["services"]["edge"]
    assert any(re.search(r":/models(:ro)?$", v) for v in ci_edge["volumes"])


def test_only_the_ci_overlay_lets_the_edge_run_untrained_models():
    # CI mounts `hrc export --variant tiny` models (random weights); production must refuse
    # them, so no production file and not the image may turn the refusal off.
    assert _compose("compose.ci.yml")["services"]["edge"]["environment"]["HRC_ALLOW_UNTRAINED"]
    for compose in ("docker-compose.yml", "site-compose.yml"):
        for name, service in _compose(compose)["services"].items():
            assert "HRC_ALLOW_UNTRAINED" not in service.get("environment", {}), (compose, name)
            assert "--allow-untrained" not in str(service.get("command", "")), (compose, name)
    assert "ALLOW_UNTRAINED" not in _dockerfile("edge.Dockerfile")


# --- the lock --------------------------------------------------------------------------------


def test_every_locked_package_has_hashes_and_torch_is_the_cpu_wheel():
    lock = _lock()
    assert all(entry["hashes"] for entry in lock.values())
    assert lock["torch"]["version"] == "2.13.0+cpu"
    assert not [n for n in lock if n.startswith(("nvidia-", "triton"))]


def test_every_requirement_of_pyproject_is_locked_at_a_version_it_allows():
    project = _pyproject()["project"]
    lock = _lock()
    groups = dict(project["optional-dependencies"], base=project["dependencies"])
    groups.pop("kinect")  # needs a native SDK these machines lack; never locked
    for group, requirements in groups.items():
        for text in requirements:
            requirement = Requirement(text)
            if requirement.name == "hrc":
                continue
            entry = lock.get(requirement.name.lower())
            assert entry, f"{group}: {requirement.name} is not in requirements.lock"
            assert requirement.specifier.contains(entry["version"], prereleases=True), (
                f"{group}: {text} but the lock has {entry['version']}"
            )


def test_the_cli_starts_without_the_edge_side_as_in_the_cloud_image():
    # The cloud image carries shared/, cloud/ and hrc/ only: every command must register
    # without importing edge/ (the stack's cloud died on `hrc.commands.faults` doing so).
    blocker = (
        "import sys, importlib.abc\n"
        "class Block(importlib.abc.MetaPathFinder):\n"
        "    def find_spec(self, name, path=None, target=None):\n"
        "        if name.split('.')[0] in {'edge', 'torch', 'onnxruntime', 'cv2', 'zenoh'}:\n"
        "            raise ImportError(f'blocked: {name}')\n"
        "sys.meta_path.insert(0, Block())\n"
        "from hrc.cli import main\n"
        "sys.exit(main(['cloud', '--help']))\n"
    )
    result = subprocess.run(
        [sys.executable, "-c", blocker], capture_output=True, text=True, timeout=60, cwd=ROOT
    )
    assert result.returncode == 0, result.stderr
    assert "--port" in result.stdout
