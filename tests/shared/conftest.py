"""The robot client's tests run against a real cloud: the cloud tests' server fixtures."""

from tests.cloud.conftest import make_server, server  # noqa: F401 (fixtures)
