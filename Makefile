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

# The main job. Until the CAN bench lands (issue 6) this runs the batch plant:
# the 50 mph fishhook and the ISO step steer on the passive car.
bench: $(STAMP)
	$(VENV)/bin/plant-sim run --manoeuvre fishhook --mes-mph 50 --config passive --out runs/bench-fishhook
	$(VENV)/bin/plant-sim run --manoeuvre step-steer --config passive --out runs/bench-step-steer

test: $(STAMP)
	$(PY) -m pytest -n 2 tests

perf: $(STAMP)
	$(PY) benchmarks/plant_speed.py
	$(PY) benchmarks/bus_speed.py
	$(PY) benchmarks/controller_speed.py

# The paper's section IV on our plant: results/report.md and figures.
reproduce: $(STAMP)
	$(VENV)/bin/plant-sim study --out results

clean:
	rm -rf $(VENV) runs .pytest_cache
