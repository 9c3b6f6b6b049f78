# Everything installs from this repository's own files into .venv.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: setup demo test test-all bench lint clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -e '.[test]'
	touch $(STAMP)

setup: $(STAMP)

# The main job: the knee-contact scenario in MuJoCo (see README).
demo: $(STAMP)
	$(BIN)/mcc-drake run knee-contact

# Fast suite (no slow closed-loop runs).
test: $(STAMP)
	$(BIN)/python -m pytest -q -m "not slow"

# Everything, the slow closed-loop tests included (what CI runs).
test-all: $(STAMP) chromium
	$(BIN)/python -m pytest -q

bench: $(STAMP)
	$(BIN)/python -m benchmarks

lint: $(STAMP)
	$(BIN)/ruff check mcc_drake tests benchmarks

clean:
	rm -rf $(VENV) .pytest_cache

# Headless browser for tests/test_browser_recording.py (Debian's chromium), if missing.
.PHONY: chromium
chromium:
	test -x /usr/bin/chromium || (apt-get update && DEBIAN_FRONTEND=noninteractive apt-get install -y chromium)
