"""The app factory's production defaults: the API docs and schema are off unless asked for."""

from __future__ import annotations

import pytest

from cloud.settings import Settings
from tests.cloud.conftest import start_live

DOC_PATHS = ("/docs", "/redoc", "/openapi.json")


@pytest.mark.parametrize(
    ("options", "served"),
    [
        ({}, False),
        ({"docs": True}, True),
        ({"dev": True, "dev_token": "dev-token-for-tests"}, True),
        ({"dev": True, "dev_token": "dev-token-for-tests", "docs": False}, False),
    ],
    ids=["production-default", "asked-for", "dev-mode", "dev-mode-turned-off"],
)
def test_api_docs_are_served_only_in_dev_mode_or_when_asked_for(
    tmp_path, tokens_file, options, served
):
    live = start_live(
        Settings(
            database_url=f"sqlite:///{tmp_path / 'docs.db'}", tokens_file=tokens_file, **options
        )
    )
    try:
        with live.client(token=None) as client:
            for path in DOC_PATHS:
                assert (client.get(path).status_code == 200) is served, path
            assert client.get("/readyz").status_code == 200
    finally:
        live.stop()
