# Two commands do all the set-up on a fresh machine: `make bench` and `make test`.
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed

.PHONY: install bench test perf reproduce clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[test]'
	touch $(STAMP)

install: $(STAMP)

# The main job: the real palsctl daemon and the plant node closing the loop over
# a CAN bus (vcan0, else udp_multicast in a private netns, else in-process), in
# lockstep, with the batch results beside it: the 50 mph fishhook, FF-PID-non.
bench: $(STAMP)
	$(VENV)/bin/plant-sim bench --manoeuvre fishhook --mes-mph 50 --mode FF_PID --out runs

test: $(STAMP)
	$(VENV)/bin/ruff check palsctl plant_sim tests benchmarks
	$(PY) -m pytest -n 2 tests

# Performance figures (printed, never asserted); ~6 minutes.
perf: $(STAMP)
	$(PY) benchmarks/plant_speed.py
	$(PY) benchmarks/bus_speed.py --seconds 60
	$(PY) benchmarks/controller_speed.py
	$(PY) benchmarks/daemon_speed.py --seconds 60
	$(PY) benchmarks/estimator_quality.py
	$(PY) benchmarks/bench_realtime.py --seconds 60
	$(PY) benchmarks/recorder_speed.py --seconds 60

# The paper's section IV on our plant: results/report.md and figures.
reproduce: $(STAMP)
	$(VENV)/bin/plant-sim study --out results

clean:
	rm -rf $(VENV) runs .pytest_cache
