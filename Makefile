# Two commands on a fresh machine with Python 3.11+ and make:
#   make run    set everything up and open hfdlab on the built-in lab
#   make test   set everything up (with the test extras) and run the whole suite
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin

# The browser test drives Debian's Chromium (Playwright's own browser download is not
# used). As root (CI) it is installed when missing; otherwise the test says what to do.
CHROMIUM := /usr/bin/chromium

.PHONY: run test warm lint bench clean

$(BIN)/python:
	@$(PYTHON) -c 'import sys; sys.exit(0 if sys.version_info >= (3, 11) else "hfdlab needs Python 3.11 or newer")'
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip

$(VENV)/.installed: pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install --quiet -e .
	@touch $@

$(VENV)/.installed-test: pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install --quiet -e '.[test]'
	@touch $@ $(VENV)/.installed

# numba compiles the fast engine once per machine and set of sources (tens of seconds,
# said while it happens); later runs check a marker and go on at once.
warm: $(VENV)/.installed
	@$(BIN)/python -m hfdlab.core.warm

run: warm
	$(BIN)/hfdlab

$(CHROMIUM):
	@if [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null; then \
		apt-get update -q && DEBIAN_FRONTEND=noninteractive apt-get install -y -q chromium; \
	else \
		echo "warning: no $(CHROMIUM): tests/test_serve.py will fail; install it with" \
			"'sudo apt-get install -y chromium'" >&2; \
	fi

# The suite mostly waits (on pseudo-terminals, a browser, servers, timers): serially it
# keeps under half a core busy, so it runs in more workers than cores, each test handed
# to whichever worker is free (worksteal: a few tests take a minute, most a second).
TEST_WORKERS ?= 4

test: $(VENV)/.installed-test | $(CHROMIUM)
	$(BIN)/ruff check .
	@$(BIN)/python -m hfdlab.core.warm
	$(BIN)/python -m pytest -n $(TEST_WORKERS) --dist worksteal

bench: $(VENV)/.installed
	$(BIN)/python benchmarks/engine.py

clean:
	rm -rf $(VENV) build *.egg-info
