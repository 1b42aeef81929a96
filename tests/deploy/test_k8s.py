"""deploy/k8s/: every manifest valid against the Kubernetes schemas (kubernetes-validate,
schemas shipped inside the package: nothing fetched), and the choices the docs promise."""

from __future__ import annotations

from pathlib import Path

import kubernetes_validate
import pytest
import yaml

K8S = Path(__file__).resolve().parents[2] / "deploy" / "k8s"
#: The oldest Kubernetes release the manifests are meant for (still in vendor support).
KUBERNETES_VERSION = "1.30.0"


def _docs() -> list[tuple[str, dict]]:
    return [
        (path.name, doc)
        for path in sorted(K8S.glob("*.yaml"))
        for doc in yaml.safe_load_all(path.read_text())
        if doc
    ]


def _kind(kind: str, name: str) -> dict:
    found = [d for _, d in _docs() if d["kind"] == kind and d["metadata"]["name"] == name]
    assert len(found) == 1, (kind, name)
    return found[0]


@pytest.mark.parametrize(("path", "doc"), _docs(), ids=lambda v: v if isinstance(v, str) else "")
def test_every_manifest_is_valid_against_the_kubernetes_schema(path, doc):
    kubernetes_validate.validate(doc, KUBERNETES_VERSION, strict=True)


def test_a_schema_violation_is_caught():
    doc = _kind("Deployment", "hrc-cloud")
    broken = {**doc, "spec": {**doc["spec"], "replicas": "one"}}
    with pytest.raises(kubernetes_validate.ValidationError):
        kubernetes_validate.validate(broken, KUBERNETES_VERSION, strict=True)


def test_the_cloud_runs_replicas_behind_one_service_each_reachable_by_the_others():
    cloud = _kind("Deployment", "hrc-cloud")
    assert cloud["spec"]["replicas"] > 1  # cells divided by the per-cell lease
    assert cloud["spec"]["strategy"]["rollingUpdate"]["maxUnavailable"] == 0
    service = _kind("Service", "hrc-cloud")
    assert service["spec"]["selector"] == cloud["spec"]["selector"]["matchLabels"]
    assert "sessionAffinity" not in service["spec"]  # any replica answers any request
    container = cloud["spec"]["template"]["spec"]["containers"][0]
    probe = container["readinessProbe"]["httpGet"]
    assert probe["path"] == "/readyz" and probe["scheme"] == "HTTPS"
    env = {e["name"]: e.get("value") for e in container["env"]}
    assert env["HRC_CLOUD_ADVERTISE_URL"] == "https://$(POD_IP):8443"
    assert env["HRC_CLOUD_REPLICA_TLS_NAME"] == service["metadata"]["name"]
    pdb = _kind("PodDisruptionBudget", "hrc-cloud")
    assert pdb["spec"]["selector"] == cloud["spec"]["selector"]


def test_the_edge_runs_on_selected_nodes_only_as_the_service_user():
    edge = _kind("DaemonSet", "hrc-edge")["spec"]["template"]["spec"]
    assert edge["nodeSelector"]["hrc.example.com/edge"] == "true"
    assert edge["securityContext"]["runAsUser"] == 10001
    assert edge["securityContext"]["runAsNonRoot"] is True
    env = {e["name"] for e in edge["containers"][0]["env"]}
    assert "HRC_CLOUD_TOKEN_FILE" in env and "HRC_CLOUD_TOKEN" not in env


def test_postgresql_is_referenced_by_the_cloud_through_a_secret():
    cloud = _kind("Deployment", "hrc-cloud")["spec"]["template"]["spec"]["containers"][0]
    url = next(e for e in cloud["env"] if e["name"] == "HRC_DATABASE_URL")
    assert url["valueFrom"]["secretKeyRef"]["name"] == "hrc-database"
    assert _kind("StatefulSet", "hrc-postgres") and _kind("Service", "hrc-postgres")
