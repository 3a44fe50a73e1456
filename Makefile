# Each target sets itself up: a fresh clone needs only Python >= 3.11.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed-stamp

.PHONY: demo test bench lint wheel clean lock browser

# The environment is installed from requirements.lock (every package pinned, with hashes), so
# that a result made here can be made again anywhere; pyproject.toml keeps the version ranges
# for people who install the package into their own environment. The project itself goes in
# without build isolation: its build backend (setuptools) is pinned in the lock too.
$(STAMP): requirements.lock pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --require-hashes --no-deps -r requirements.lock
	$(BIN)/python -m pip install --quiet --no-deps --no-build-isolation -e .
	$(BIN)/python -m pip check
	touch $(STAMP)

# Refreshes the lock from pyproject.toml's ranges (needs the package index). uv resolves for
# every platform (--universal) and records every file's hash; rerun the studies after it.
lock:
	$(PYTHON) -m pip install --quiet uv
	$(PYTHON) -m uv pip compile pyproject.toml --extra dev --universal --python-version 3.11 \
		--generate-hashes --no-header --upgrade -o requirements.lock

demo: $(STAMP)
	$(BIN)/rover-sim compare step_carpet --controllers fixed,smac,oracle --seeds 20 --video --out out/demo --force

# The browser test's Chromium: Debian's package, driven by Playwright (whose own browser
# download needs more than the package index). Installed once where apt-get can (as root);
# elsewhere that one test skips, saying so. Quick when it is there already.
browser:
	@command -v chromium >/dev/null 2>&1 || { [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1 \
		&& { DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null 2>&1 \
			|| { apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null; }; }; } \
		|| echo "chromium not installed (needs root and apt-get): the browser test will skip"

# What CI runs (.ci/run): lint, the installed wheel, Chromium for the browser test, the
# test suite. -n auto: one pytest worker per core (pytest-xdist); worksteal: a worker that runs
# out of tests takes some of the other's, so one long test at the end does not leave a core idle.
test: lint wheel browser
	$(BIN)/python -m pytest -n auto --dist worksteal

bench: $(STAMP)
	$(BIN)/python bench/bench_throughput.py

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

# The wheel, installed (not editable) in a fresh venv, runs a shipped scenario from another
# directory. The fresh venv borrows only the dependencies from .venv (a .pth line: the
# editable install there is not activated) so that nothing is downloaded again; pip check
# confirms they satisfy the wheel's requirements. build/ goes first: setuptools would
# otherwise ship files left there by an earlier build. The installed code must have the
# checkout's code hash (provenance), or results would not say which code made them.
CODE_HASH := -c 'from rover_sim.sim.provenance import code_hash; print(code_hash())'
wheel: $(STAMP)
	@set -e; tmp=$$(mktemp -d); trap 'rm -rf "$$tmp"' EXIT; \
	checkout=$$($(BIN)/python $(CODE_HASH)); \
	rm -rf build; \
	$(BIN)/python -m pip wheel --quiet --no-deps --no-build-isolation --wheel-dir "$$tmp/dist" .; \
	rm -rf build; \
	$(BIN)/python -m venv --without-pip "$$tmp/venv"; \
	$(BIN)/python -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])' \
		> "$$("$$tmp/venv/bin/python" -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')/deps.pth"; \
	$(BIN)/python -m pip --python "$$tmp/venv/bin/python" install --quiet --no-deps "$$tmp"/dist/*.whl; \
	$(BIN)/python -m pip --python "$$tmp/venv/bin/python" check; \
	cd "$$tmp"; \
	venv/bin/python -c 'import rover_sim, sys; sys.exit(not rover_sim.__file__.startswith(sys.prefix))'; \
	venv/bin/rover-sim --help | grep -q 'step_carpet'; \
	venv/bin/rover-sim run step_carpet --set duration=1 --out run; \
	test -s run/summary.json; \
	test "$$(venv/bin/python $(CODE_HASH))" = "$$checkout"; \
	echo "wheel: installed in a fresh venv, ran step_carpet from $$tmp"

clean:
	rm -rf $(VENV) out runs build
