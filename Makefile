# The two set-up commands of the README: `make demo` and `make test`.
# Both create .venv/ on first use and reinstall when pyproject.toml changes.
VENV   := .venv
PY     := $(VENV)/bin/python
PIP    := $(PY) -m pip
HRC    := $(VENV)/bin/hrc

.PHONY: demo test lint bench clean

$(PY):
	python3.11 -m venv $(VENV) || python3 -m venv $(VENV)
	$(PIP) install -q -U pip setuptools wheel

# The demo builds its models on first run, so it needs the train extra (torch).
$(VENV)/.stamp-demo: pyproject.toml | $(PY)
	$(PIP) install -q -e '.[train]'
	touch $@

$(VENV)/.stamp-test: pyproject.toml | $(PY)
	$(PIP) install -q -e '.[train,dev,postgres,openvino,twin]'
	touch $@

demo: $(VENV)/.stamp-demo
	$(HRC) demo

test: $(VENV)/.stamp-test
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .
	$(VENV)/bin/pytest

lint: $(VENV)/.stamp-test
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .

clean:
	rm -rf $(VENV) .pytest_cache .ruff_cache .hypothesis
