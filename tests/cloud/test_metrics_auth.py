"""/metrics (edge ids, clock offsets, cell counts) takes a token of role admin or metrics
by default; ``metrics_open`` serves it to anyone, for a scraper inside a trusted network.
A metrics token reads nothing else."""

from __future__ import annotations

import json

from tests.cloud.conftest import ADMIN, ROBOT_1

SCRAPER = "metrics-token-for-tests"


def _tokens(tmp_path):
    path = tmp_path / "tokens-metrics.json"
    path.write_text(
        json.dumps(
            {
                "tokens": [
                    {"token": ADMIN, "role": "admin"},
                    {"token": ROBOT_1, "role": "robot", "cells": ["cell-1"]},
                    {"token": SCRAPER, "role": "metrics", "name": "prometheus"},
                ]
            }
        )
    )
    return path


def test_metrics_need_an_admin_or_metrics_token_by_default(make_server, tmp_path):
    live = make_server(tokens_file=_tokens(tmp_path))
    with live.client(None) as anon:
        r = anon.get("/metrics")
        assert r.status_code == 401
        assert "hrc_cloud" not in r.text
        assert r.headers["www-authenticate"] == "Bearer"
        assert anon.get("/healthz").status_code == 200  # the probes stay open
        assert anon.get("/readyz").status_code == 200
    with live.client(ROBOT_1) as robot:
        assert robot.get("/metrics").status_code == 403
    for token in (ADMIN, SCRAPER):
        with live.client(token) as c:
            r = c.get("/metrics")
            assert r.status_code == 200
            assert "hrc_cloud_predictions_total" in r.text


def test_a_metrics_token_reads_nothing_but_the_metrics(make_server, tmp_path):
    live = make_server(tokens_file=_tokens(tmp_path))
    with live.client(SCRAPER) as scraper:
        assert scraper.get("/v1/cells/cell-1/instruction").status_code == 403
        assert scraper.get("/v1/cdm/rules").status_code == 403
        assert scraper.get("/v1/planner/tree").status_code == 403


def test_metrics_open_serves_them_without_a_token(make_server, tmp_path):
    live = make_server(tokens_file=_tokens(tmp_path), metrics_open=True)
    with live.client(None) as anon:
        r = anon.get("/metrics")
        assert r.status_code == 200
        assert "hrc_cloud_predictions_total" in r.text
