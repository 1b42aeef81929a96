"""The OpenAPI schema against the real service: no 5xx, every response as documented.

Generated requests (schemathesis, bounded) hit a live server with an admin token; long-polls
and SSE streams are capped at a fraction of a second by settings so that generated waits
stay short. The schema comes from an app built (not started) at collection.
"""

from __future__ import annotations

import pytest
import schemathesis
from hypothesis import HealthCheck, settings

from cloud.app import create_app
from cloud.settings import Settings
from tests.cloud.conftest import ADMIN, start_live, write_tokens

# 413 is this API's answer to a batch over 1000 predictions (and to an oversized body);
# everything else keeps schemathesis' defaults (but for the exception below), and no 5xx is
# ever expected.
CONFIG = schemathesis.Config.from_str(
    f"""
[auth.openapi.HTTPBearer]
bearer = "{ADMIN}"

[checks.negative_data_rejection]
expected-statuses = [400, 401, 403, 404, 405, 406, 409, 413, 415, 422, 428, 429]

# A schema-valid prediction may still be refused, naming it, when its capture time lies in
# the future on the server's clock (generated dates reach year 9999): JSON Schema cannot
# say "not after now".
[[operations]]
include-path = "/v1/predictions"
include-method = "POST"
checks.positive_data_acceptance.expected-statuses = [200, 401, 403, 404, 409, 422, 429]
"""
)
schema = schemathesis.openapi.from_dict(
    create_app(Settings(dev=True, dev_token="unused", database_url="sqlite://")).openapi(),
    config=CONFIG,
)


@pytest.fixture(scope="module")
def live(tmp_path_factory):
    d = tmp_path_factory.mktemp("schemathesis")
    server = start_live(
        Settings(
            database_url=f"sqlite:///{d / 'cloud.db'}",
            tokens_file=write_tokens(d / "tokens.json"),
            long_poll_max=0.05,
            stream_max_seconds=0.05,
        )
    )
    yield server
    server.stop()


@schema.parametrize()
@pytest.mark.slow
@settings(max_examples=30, deadline=None, suppress_health_check=list(HealthCheck))
def test_api_conforms_to_its_schema(case, live):
    case.call_and_validate(base_url=live.url, timeout=10)
