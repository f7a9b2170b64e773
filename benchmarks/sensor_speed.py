"""The sensor model's cost per sample (issue 19, item 4). Prints medians; asserts nothing.

  PYTHONPATH=. .venv/bin/python benchmarks/sensor_speed.py [--rounds 15] [--calls 4000]

Rounds of ``--calls`` back-to-back ``SensorModel.sample_vector`` calls on a
plant at 20 m/s (the batch loop's call, once a control period), interleaved
with the two floors it cannot go below: the noise block's refill per sample
(``standard_normal`` of a block, divided by the block's rows) and an empty
numba function of the compiled sample's signature (the dispatcher's type
check and unboxing of its arguments). Run it with another tree first on
``PYTHONPATH`` to compare two versions (the floors then still describe this
tree's kernel signature).

Measured (2 shared cores, load 1.4-1.6, integ c88ec41's tree and the sensors
branch run alternately, three rounds of --rounds 9): sample_vector 2.46 / 2.48
/ 1.72 us -> 0.66 / 0.79 / 1.08 us; a later run: 0.86 us, of which the floors
0.24 us (noise refill) and 0.31 us (dispatcher, 4 arrays + 3 floats).
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
from numba import njit

from palsctl.config import default_period
from plant_sim.vehicle.params import load_vehicle
from plant_sim.vehicle.plant import PLANT_DT, Plant
from plant_sim.vehicle.sensors import N_CHANNELS, SensorModel


@njit(cache=True)
def _empty(x, aux, p, steer, throttle, brake, m):
    """Nothing, behind the compiled sample's argument types."""
    return False


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=15)
    ap.add_argument("--calls", type=int, default=4000)
    args = ap.parse_args()
    plant = Plant(load_vehicle("pals"), PLANT_DT, "pmsm", speed=20.0)
    sensors = SensorModel(plant.vehicle.sensors, default_period(), 0)
    sensors.load(plant)
    sensors.sample_vector(plant, 0.1, 0.0, 0.0)
    state = np.zeros((SensorModel._BLOCK + 30, N_CHANNELS))
    block = np.zeros((SensorModel._BLOCK, N_CHANNELS))
    rng = np.random.default_rng(0)
    _empty(plant.x, plant.aux, plant.p, 0.1, 0.0, 0.0, state)
    ns = time.perf_counter_ns

    def sample():
        f = sensors.sample_vector
        t0 = ns()
        for _ in range(args.calls):
            f(plant, 0.1, 0.0, 0.0)
        return (ns() - t0) / args.calls

    def refill():
        t0 = ns()
        rng.standard_normal(out=block)
        return (ns() - t0) / SensorModel._BLOCK

    def dispatch():
        x, aux, p = plant.x, plant.aux, plant.p
        t0 = ns()
        for _ in range(args.calls):
            _empty(x, aux, p, 0.1, 0.0, 0.0, state)
        return (ns() - t0) / args.calls

    cases = {"sample_vector": sample, "floor: noise refill": refill, "floor: dispatcher (empty kernel)": dispatch}
    times = {name: [] for name in cases}
    for _ in range(args.rounds):
        for name, fn in cases.items():
            times[name].append(fn())
    for name, t in times.items():
        print(f"{name:34s} median {statistics.median(t) / 1e3:6.3f} us  (min {min(t) / 1e3:.3f}, max {max(t) / 1e3:.3f})")


if __name__ == "__main__":
    main()
