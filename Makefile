# Set-up and the two jobs of the README: `make run` and `make test`.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
# The versions the suite passed with; `make lock` resolves pyproject.toml's ranges anew.
LOCK := requirements.lock
# tests/test_meshcat_browser.py opens the meshcat page in Debian's chromium, headless.
CHROMIUM ?= chromium
export MUJOCO_GL ?= egl
# Test workers (pytest-xdist): auto is one per core; each test file runs whole on one
# worker, so its module-scoped set-up runs once. The tests marked realtime run after the
# rest, one at a time, with no other test beside them (tests/conftest.py); both parts run
# whatever the first gives, and either failing fails the target.
WORKERS ?= auto
PYTEST_PARALLEL := -n $(WORKERS) --dist loadfile
# The realtime part collects only the files that use the mark: collecting the whole suite
# imports every test module, seconds of work for tests it deselects.
REALTIME_FILES := $(shell grep -l 'pytest.mark.realtime' tests/test_*.py)

.PHONY: run test test-fast bench install lock chromium clean

# torch 2.13.0 first: its CPU wheel is the one pip finds locally; any other torch pulls a
# CUDA build of several GB.
$(STAMP): pyproject.toml $(LOCK)
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -c $(LOCK) torch==2.13.0
	$(BIN)/pip install --quiet -c $(LOCK) -e '.[dev,cluster,export]'
	touch $(STAMP)

install: $(STAMP)

run: $(STAMP)
	$(BIN)/twin run --board open --episodes 1 --seed 0

# chromium first: a machine without it (and not root) stops here, before the install.
test: chromium $(STAMP)
	$(BIN)/python -m pytest -q $(PYTEST_PARALLEL) -m 'not realtime'; parallel=$$?; \
	$(BIN)/python -m pytest -q -m realtime $(REALTIME_FILES); realtime=$$?; \
	exit $$(( parallel || realtime ))

# Everything but the tests marked slow (over 0.8 s, or an outside tool: pip install, chromium);
# a quick test of each file that has one stays, so every part is still touched.
test-fast: $(STAMP)
	$(BIN)/python -m pytest -q $(PYTEST_PARALLEL) -m 'not slow and not realtime'; parallel=$$?; \
	$(BIN)/python -m pytest -q -m 'realtime and not slow' $(REALTIME_FILES); realtime=$$?; \
	exit $$(( parallel || realtime ))

# Installs Debian's chromium when missing, as root; otherwise names the command that does.
chromium:
	@command -v $(CHROMIUM) >/dev/null || { \
	  if [ "$$(id -u)" = 0 ]; then \
	    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium; \
	  else \
	    echo "make test: $(CHROMIUM) is missing (tests/test_meshcat_browser.py); fix: sudo apt-get install -y chromium" >&2; \
	    exit 1; \
	  fi; }

bench: $(STAMP)
	$(BIN)/twin bench --json

# Re-resolves every dependency in a scratch venv and writes the lock; then run make test.
lock:
	rm -rf .venv-lock
	$(PYTHON) -m venv .venv-lock
	.venv-lock/bin/pip install --quiet --upgrade pip
	.venv-lock/bin/pip install --quiet torch==2.13.0
	.venv-lock/bin/pip install --quiet -e '.[dev,cluster,export]'
	{ sed -n '1,2p' $(LOCK); .venv-lock/bin/pip freeze --exclude-editable | sed 's/+cpu$$//'; } > $(LOCK).new
	mv $(LOCK).new $(LOCK)
	rm -rf .venv-lock
	@echo "wrote $(LOCK); make test checks it"

clean:
	rm -rf $(VENV)
