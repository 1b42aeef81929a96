# The two set-up commands of the README: `make demo` and `make test`.
# Both create .venv/ on first use and reinstall when pyproject.toml changes.
VENV   := .venv
PY     := $(VENV)/bin/python
PIP    := $(PY) -m pip
HRC    := $(VENV)/bin/hrc

.PHONY: demo test lint bench clean chromium

$(PY):
	python3.11 -m venv $(VENV) || python3 -m venv $(VENV)
	$(PIP) install -q -U pip setuptools wheel

# The demo builds its models on first run, so it needs the train extra (torch).
$(VENV)/.stamp-demo: pyproject.toml | $(PY)
	$(PIP) install -q -e '.[train]'
	touch $@

$(VENV)/.stamp-test: pyproject.toml | $(PY)
	$(PIP) install -q -e '.[train,dev,postgres,openvino]'
	touch $@

demo: $(VENV)/.stamp-demo
	$(HRC) demo

# The dashboard's browser tests drive Debian's chromium; they skip where it is missing
# (CI sets HRC_REQUIRE_CHROMIUM=1, so there they fail instead).
chromium:
	@command -v chromium >/dev/null 2>&1 || \
	  { DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null 2>&1 || \
	    { apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium; } \
	    >/dev/null 2>&1; } || echo "make: chromium not installed; the browser tests will skip"

test: $(VENV)/.stamp-test chromium
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .
	$(VENV)/bin/pytest

lint: $(VENV)/.stamp-test
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .

clean:
	rm -rf $(VENV) .pytest_cache .ruff_cache .hypothesis
