"""deploy/prometheus/scrape.yml scrapes the cloud with a bearer token file (its /metrics takes
a metrics or admin token), and the Kubernetes probes ask the endpoints that mean what they
need: liveness /healthz (alive and working), readiness /readyz."""

from __future__ import annotations

from pathlib import Path

import yaml

DEPLOY = Path(__file__).resolve().parents[2] / "deploy"


def _jobs() -> dict[str, dict]:
    config = yaml.safe_load((DEPLOY / "prometheus" / "scrape.yml").read_text())
    return {job["job_name"]: job for job in config["scrape_configs"]}


def test_every_cloud_scrape_job_sends_the_metrics_token_over_https():
    jobs = _jobs()
    cloud = [job for name, job in jobs.items() if name.startswith("hrc-cloud")]
    assert len(cloud) == 2
    for job in cloud:
        assert job["scheme"] == "https" and job["metrics_path"] == "/metrics"
        assert job["authorization"]["type"] == "Bearer"
        assert job["authorization"]["credentials_file"].endswith("/metrics.token")
        assert "ca_file" in job["tls_config"]
    assert "authorization" not in jobs["hrc-edge"]  # the edge's /metrics takes none


def test_the_cloud_pods_liveness_probe_is_healthz_and_readiness_readyz():
    docs = yaml.safe_load_all((DEPLOY / "k8s" / "cloud.yaml").read_text())
    deployment = next(d for d in docs if d and d["kind"] == "Deployment")
    (container,) = deployment["spec"]["template"]["spec"]["containers"]
    assert container["livenessProbe"]["httpGet"]["path"] == "/healthz"
    assert container["readinessProbe"]["httpGet"]["path"] == "/readyz"
