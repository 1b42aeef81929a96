"""The images, checked statically (CI's .ci/stack also checks the running containers):
volume mount points owned by the service user, one base pinned by digest, the build context,
slim images (the cloud image carries no edge code or dependency and no load generator), the
models baked into the edge image, and a CLI that starts without the edge side."""

from __future__ import annotations

import fnmatch
import re
import subprocess
import sys

import pytest

from tests.deploy.files import (
    ROOT,
    closure,
    looks_like_placeholder,
    read_compose,
    read_dockerfile,
    read_lock,
    read_pyproject,
    requirement_names,
)

IMAGE_OF = {"cloud": "cloud.Dockerfile", "edge": "edge.Dockerfile", "replay": "edge.Dockerfile"}
EDGE_ONLY = {"onnxruntime", "opencv-python-headless", "eclipse-zenoh", "numpy", "msgpack"}
CLOUD_ONLY = {"fastapi", "uvicorn", "sqlalchemy", "starlette"}


@pytest.mark.parametrize("compose", ["docker-compose.yml", "site-compose.yml"])
def test_every_named_volume_mount_point_exists_in_the_image_owned_by_the_service_user(compose):
    """Docker and podman give a new named volume the owner of the image's directory; one the
    image lacks is created owned by root, and uid 10001 cannot write its database there."""
    spec = read_compose(compose)
    named = set(spec.get("volumes", {}))
    checked = 0
    for name, service in spec["services"].items():
        dockerfile = IMAGE_OF.get(name, "edge.Dockerfile" if name.startswith("edge") else None)
        for mount in service.get("volumes", []):
            source, target = mount.split(":")[:2]
            if source not in named:
                continue
            text = read_dockerfile(dockerfile)
            owned = re.findall(r"install -d -o hrc -g hrc -m 0750 ([^\n\\]+)", text)
            assert owned and target in owned[0].split(), f"{name}: {target} not made in image"
            assert re.search(r"^USER 10001:10001$", text, re.M)
            assert re.search(r"useradd --system --uid 10001 ", text)
            checked += 1
    assert checked >= 2


def test_both_images_build_on_one_base_argument_pinned_by_digest():
    bases = set()
    for name in ("cloud.Dockerfile", "edge.Dockerfile"):
        text = read_dockerfile(name)
        default = re.search(r"^ARG BASE=(\S+)$", text, re.M)
        assert default, name
        image, _, digest = default[1].partition("@sha256:")
        assert image.startswith("python:3.11-") and re.fullmatch(r"[0-9a-f]{64}", digest)
        assert not looks_like_placeholder(digest)
        froms = re.findall(r"^FROM (\S+)", text, re.M)
        assert froms and all(f == "${BASE}" for f in froms), f"{name}: {froms}"
        assert len(froms) >= 2, f"{name} is not multi-stage"
        bases.add(default[1])
    assert len(bases) == 1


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
        for line in re.findall(r"^COPY (?!--from)(.+)$", read_dockerfile(name), re.M):
            for source in line.split()[:-1]:
                source = source.replace("model[s]", "models")
                assert not _ignored(source, patterns), f"{name} copies {source}, ignored"
    for kept in ("repository.json", "fusion/edge/model.onnx", "fusion/edge/model.int8.json"):
        assert not _ignored(f"models/{kept}", patterns), kept
    for left in ("model.pt", "model.last.pt", "log.jsonl", "metrics.json"):
        assert _ignored(f"models/fusion/edge/{left}", patterns), left  # training stays out


def test_the_cloud_extra_pulls_none_of_the_edges_dependencies_and_vice_versa():
    project = read_pyproject()["project"]
    extras = project["optional-dependencies"]
    base = requirement_names(project["dependencies"])
    lock = read_lock()
    cloud = closure(
        base | requirement_names(extras["cloud"]) | requirement_names(extras["postgres"]), lock
    )
    edge = closure(base | requirement_names(extras["edge"]), lock)
    assert not cloud & EDGE_ONLY, cloud & EDGE_ONLY
    assert not edge & CLOUD_ONLY, edge & CLOUD_ONLY
    assert "torch" not in cloud | edge


def test_the_cloud_image_copies_no_edge_code_and_the_edge_image_no_cloud_code():
    cloud, edge = read_dockerfile("cloud.Dockerfile"), read_dockerfile("edge.Dockerfile")
    assert not re.search(r"^COPY edge\b", cloud, re.M)
    assert re.search(r"install-locked /opt/hrc cloud,postgres$", cloud, re.M)
    assert not re.search(r"^COPY cloud\b", edge, re.M)
    assert re.search(r"install-locked /opt/hrc edge$", edge, re.M)


def test_the_cloud_image_carries_no_load_generator():
    """Every benchmark is in hrc/benchmarks/, which the cloud image's build removes before it
    installs; no module under cloud/ is one."""
    cloud = read_dockerfile("cloud.Dockerfile")
    build = re.findall(r"^(COPY hrc /src/hrc|RUN .*install-locked .*)$", cloud, re.M)
    assert build == [
        "COPY hrc /src/hrc",
        "RUN rm -rf /src/hrc/benchmarks && install-locked /opt/hrc cloud,postgres",
    ]
    assert not [p for p in (ROOT / "cloud").rglob("*.py") if "bench" in p.name]


def test_the_edge_image_bakes_the_repository_models_and_a_models_mount_replaces_them():
    edge = read_dockerfile("edge.Dockerfile")
    assert re.search(r"^COPY docker/models.txt model\[s\] /models/$", edge, re.M)
    assert re.search(r"HRC_MODELS=/models\b", edge)
    assert "export" not in edge and "torch" not in edge.lower().replace("torch-free", "")
    ci_edge = read_compose("compose.ci.yml")["services"]["edge"]
    assert any(re.search(r":/models(:ro)?$", v) for v in ci_edge["volumes"])


def test_the_cli_starts_without_the_edge_side_or_the_benchmarks_as_in_the_cloud_image():
    # The cloud image carries shared/, cloud/ and hrc/ but hrc/benchmarks/: every command must
    # register without importing edge/ (the stack's cloud died on `hrc.commands.faults` doing
    # so) or a benchmark.
    blocker = (
        "import sys, importlib.abc\n"
        "class Block(importlib.abc.MetaPathFinder):\n"
        "    def find_spec(self, name, path=None, target=None):\n"
        "        if name.split('.')[0] in {'edge', 'torch', 'onnxruntime', 'cv2', 'zenoh'} \\\n"
        "                or name.startswith('hrc.benchmarks'):\n"
        "            raise ImportError(f'blocked: {name}')\n"
        "sys.meta_path.insert(0, Block())\n"
        "import cloud.serve\n"  # what `hrc cloud` starts
        "from hrc.cli import main\n"
        "sys.exit(main(['cloud', '--help']))\n"
    )
    result = subprocess.run(
        [sys.executable, "-c", blocker], capture_output=True, text=True, timeout=60, cwd=ROOT
    )
    assert result.returncode == 0, result.stderr
    assert "--port" in result.stdout
