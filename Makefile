# Two commands do all the set-up on a fresh machine: `make bench` and `make test`.
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed

.PHONY: install bench test test-fast perf reproduce campaign clean wheel install-daemon check-daemon

$(STAMP): pyproject.toml
	@echo "make: creating $(VENV) and installing pals[sim,tools,test] from the package registry:"
	@echo "      numpy, scipy, numba, matplotlib, distributed, python-can, cantools, eclipse-zenoh, mcap,"
	@echo "      foxglove-sdk, pyarrow, rich, pytest, ... (once; 1-7 min on 2 shared cores: 68 s at load 4, 6 min 46 s at load 16-23)"
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[sim,tools,test]'
	touch $(STAMP)
	@echo "make: installed; the first simulation compiles the plant with numba (~2 min, then cached)"

install: $(STAMP)

# The main job: the real palsctl daemon and the plant node closing the loop over
# a CAN bus (vcan0, else udp_multicast in a private netns, else in-process), in
# lockstep, with the batch results beside it: the 55 mph fishhook, FF-PID-non -- the
# entrance speed where the passive car tips up and FF-PID-non keeps its wheels down.
bench: $(STAMP)
	$(VENV)/bin/plant-sim bench --manoeuvre fishhook --mes-mph 55 --mode FF_PID --out runs

# Everything (what CI runs): unit, property and in-process tests, and the `slow`
# ones that start processes, clusters and network namespaces or run long closed
# loops. Each test has a time limit (pyproject.toml's [tool.pytest.ini_options]).
test: $(STAMP)
	$(VENV)/bin/ruff check palsctl plant_sim tests benchmarks
	$(PY) -m pytest -n 2 tests

# The edit loop: the tests not marked `slow` (unit, property, in-process), one
# interpreter per core, no subprocess among them (tests/spawn_guard.py).
test-fast: $(STAMP)
	$(VENV)/bin/ruff check palsctl plant_sim tests benchmarks
	$(PY) -m pytest -n 2 -m "not slow" tests

# Performance figures (printed, never asserted); ~8 minutes.
perf: $(STAMP)
	$(PY) benchmarks/plant_speed.py
	$(PY) benchmarks/bus_speed.py --seconds 60
	$(PY) benchmarks/controller_speed.py
	$(PY) benchmarks/daemon_speed.py --seconds 60
	$(PY) benchmarks/estimator_quality.py
	$(PY) benchmarks/bench_realtime.py --seconds 60
	$(PY) benchmarks/bench_realtime.py --seconds 60 --daemon-clock timer --burners 2
	$(PY) benchmarks/recorder_speed.py --seconds 60
	$(PY) benchmarks/campaign_speed.py

# The paper's section IV on our plant: results/report.md and figures.
reproduce: $(STAMP)
	$(VENV)/bin/plant-sim study --out results

# A robustness campaign on Dask (a local cluster, one worker per core):
# results/campaign/summary.md, figures and runs.parquet. Interrupted (Ctrl-C,
# SIGTERM), it resumes; `make campaign CAMPAIGN_ARGS=--fresh` replaces rows of
# another campaign file or code version.
CAMPAIGN_ARGS ?=
campaign: $(STAMP)
	$(VENV)/bin/plant-sim campaign campaigns/fishhook-robustness.toml --out results/campaign $(CAMPAIGN_ARGS)

# --- the ECU install: the daemon alone, from the wheel, in its own venv ---------
# the wheel alone is the daemon (palsctl run/check-config/status/mode/busload);
# EXTRAS=tools adds the workstation tools (record, monitor, foxglove, export); the
# simulator (`sim`) never goes on the ECU. The venv has no pip (nothing in it
# changes after install; rerun this target to upgrade).
PREFIX ?= /opt/palsctl
EXTRAS ?=
HOST_PYTHON ?= python3

# dist/pals-<version>-cp311-cp311-linux_<arch>.whl (the daemon's kernels
# compiled by Cython, setup.py: for the host's CPython and architecture; build
# it on or for the ECU -- README, "The ECU build"), built from a copy of the
# files git tracks (a stale pals.egg-info or build/ in the checkout can
# otherwise add files the repository does not ship), in a throw-away venv:
# needs git, python3 -m venv, a C compiler with the Python headers and the
# package registry (setuptools and Cython for the build), not the development .venv.
wheel:
	rm -rf dist build
	mkdir -p dist/.src
	git ls-files -z | xargs -0 cp -P --parents -t dist/.src
	$(HOST_PYTHON) -m venv dist/.build
	cd dist/.src && ../.build/bin/python -m pip wheel --quiet --no-deps -w .. .
	rm -rf dist/.build dist/.src

install-daemon: wheel
	@if [ -e '$(PREFIX)' ] && [ ! -f '$(PREFIX)/pyvenv.cfg' ]; then \
	    echo "install-daemon: $(PREFIX) exists and is not a venv; refusing to replace it" >&2; exit 1; fi
	umask 022 && $(HOST_PYTHON) -m venv --clear '$(PREFIX)' \
	  && '$(PREFIX)/bin/python' -m pip install --quiet "$$(ls dist/pals-*.whl)$(if $(EXTRAS),[$(EXTRAS)])" \
	  && '$(PREFIX)/bin/python' -m pip uninstall --quiet --yes pip setuptools
	@echo "installed: $(PREFIX)/bin/palsctl ($$(du -sm '$(PREFIX)' | cut -f1) MB)"

# The deployed install, checked: wheel contents, no simulator dependencies,
# size, check-config of the shipped configuration and an FF_PID run that
# reaches ACTIVE with feedforward (CI runs it). Into a scratch venv, not PREFIX.
CHECK_PREFIX ?= /tmp/palsctl-check
check-daemon:
	$(MAKE) --no-print-directory install-daemon PREFIX=$(CHECK_PREFIX)
	$(HOST_PYTHON) .ci/check_daemon_install.py $(CHECK_PREFIX)

clean:
	rm -rf $(VENV) runs .pytest_cache dist build
