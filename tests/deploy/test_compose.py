"""The compose files and deploy/: no token digest committed, the locked zenoh router, no
secret in a service's environment, host networking, untrained models in the CI overlay only."""

from __future__ import annotations

import re

from tests.deploy.files import (
    DEPLOY,
    looks_like_placeholder,
    read_compose,
    read_dockerfile,
    read_lock,
)


def test_nothing_under_deploy_carries_a_placeholder_token_digest():
    """example.env once pointed at sha256:000.../111... digests (the edge got 401 forever);
    now no tokens are committed at all: deploy/make-secrets makes them on the box."""
    for path in DEPLOY.rglob("*"):
        if path.is_file():
            for digest in re.findall(r"sha256:([0-9a-fA-F]{64})", path.read_text()):
                assert not looks_like_placeholder(digest.lower()), path
    assert not list(DEPLOY.rglob("tokens*.json")), "tokens files are made, not committed"
    env = (DEPLOY / "example.env").read_text()
    assert not re.search(r"(?i)token\s*=|password\s*=|replace-with", env)


def test_the_zenoh_router_image_is_the_locked_zenoh_release():
    version = read_lock()["eclipse-zenoh"]["version"]
    for compose in ("docker-compose.yml", "site-compose.yml"):
        assert read_compose(compose)["services"]["zenoh"]["image"] == f"eclipse/zenoh:{version}"


def test_no_token_or_password_is_put_in_a_service_environment():
    for compose in ("docker-compose.yml", "site-compose.yml", "compose.ci.yml"):
        for name, service in read_compose(compose)["services"].items():
            env = service.get("environment", {})
            assert "HRC_CLOUD_TOKEN" not in env and "HRC_CLOUD_DEV_TOKEN" not in env, name
            for key, value in env.items():
                assert not re.search(r"(?i)password|secret", key), (name, key)
                assert "token" not in key.lower() or key.endswith("_FILE"), (name, key)
                assert not str(value).startswith("sha256:"), (name, key)
    edge = read_compose()["services"]["edge"]["environment"]
    assert edge["HRC_CLOUD_TOKEN_FILE"].startswith("/run/secrets/")


def test_every_service_uses_the_host_network():
    for compose in ("docker-compose.yml", "site-compose.yml"):
        for name, service in read_compose(compose)["services"].items():
            assert service.get("network_mode") == "host", name
            assert "ports" not in service and "networks" not in service, name


def test_only_the_ci_overlay_lets_the_edge_run_untrained_models():
    # CI mounts `hrc export --variant tiny` models (random weights); production must refuse
    # them, so no production file and not the image may turn the refusal off.
    assert read_compose("compose.ci.yml")["services"]["edge"]["environment"]["HRC_ALLOW_UNTRAINED"]
    for compose in ("docker-compose.yml", "site-compose.yml"):
        for name, service in read_compose(compose)["services"].items():
            assert "HRC_ALLOW_UNTRAINED" not in service.get("environment", {}), (compose, name)
            assert "--allow-untrained" not in str(service.get("command", "")), (compose, name)
    assert "ALLOW_UNTRAINED" not in read_dockerfile("edge.Dockerfile")
