# The two set-up commands of the README: `make demo` and `make test`.
# Both create .venv/ on first use and reinstall when pyproject.toml or the lock changes.
# Every install is constrained by requirements.lock (exact versions, sha256 hashes checked);
# `make lock` re-resolves it after a change to pyproject.toml.
VENV   := .venv
PY     := $(VENV)/bin/python
PIP    := $(PY) -m pip
HRC    := $(VENV)/bin/hrc
LOCK   := requirements.lock
# The extras of the lock (not kinect: its native SDK is not on these machines).
LOCK_EXTRAS := cloud edge robot train openvino postgres twin opcua dev

.PHONY: demo test lint bench clean chromium lock

$(PY):
	python3.11 -m venv $(VENV) || python3 -m venv $(VENV)
	$(PIP) install -q -U pip setuptools wheel

# The lock is exactly the test environment (every extra but kinect), hashes required; the
# project itself goes in editable on top, without touching the locked dependencies.
$(VENV)/.stamp-test: pyproject.toml $(LOCK) | $(PY)
	$(PIP) install -q --require-hashes -r $(LOCK)
	$(PIP) install -q --no-deps -e .
	touch $@

# The demo builds its models on first run, so it needs torch: the same locked environment.
# `make demo LIVE=1` also turns on the edge's live view (hrc demo --live).
demo: $(VENV)/.stamp-test
	$(HRC) demo $(if $(LIVE),--live)

# The dashboard's browser tests drive Debian's chromium; they skip where it is missing
# (CI sets HRC_REQUIRE_CHROMIUM=1, so there they fail instead).
chromium:
	@command -v chromium >/dev/null 2>&1 || \
	  { DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null 2>&1 || \
	    { apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium; } \
	    >/dev/null 2>&1; } || echo "make: chromium not installed; the browser tests will skip"

# The type checker reads its paths and strictness from pyproject.toml ([tool.mypy]).
test: $(VENV)/.stamp-test chromium
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .
	$(VENV)/bin/mypy
	$(VENV)/bin/pytest

lint: $(VENV)/.stamp-test
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .
	$(VENV)/bin/mypy

# Re-resolve the lock against the package indexes pip is configured with (torch must come out
# as the CPU wheel, 2.13.0+cpu; tests/deploy/test_lock.py checks it).
lock: $(VENV)/.stamp-test
	$(VENV)/bin/pip-compile -q --generate-hashes --strip-extras --no-emit-index-url \
	  --no-emit-find-links --unsafe-package hrc $(addprefix --extra ,$(LOCK_EXTRAS)) \
	  --output-file $(LOCK) pyproject.toml

clean:
	rm -rf $(VENV) .pytest_cache .ruff_cache .mypy_cache .hypothesis
