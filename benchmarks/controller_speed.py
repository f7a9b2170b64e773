"""Controller.update cost (issue 4). Prints median / p99 per call; asserts nothing.

  .venv/bin/python benchmarks/controller_speed.py

Inputs are a recorded fishhook's measurements (noisy, as the bus delivers them),
replayed through each mode; the feedforward modes with the Kalman estimator (the
default acceleration source) and with the driver-input model.
"""

from __future__ import annotations

import time

import numpy as np

from palsctl.control.controller import Controller, TorqueLimits
from palsctl.control.gate import GatedLaw
from palsctl.control.feedforward import default_calibration_path, load_calibration
from plant_sim.scenarios.manoeuvres import make_fishhook
from plant_sim.vehicle.params import load_vehicle
from plant_sim.sim import MeasurementLog, simulate


def main() -> None:
    rec = MeasurementLog()
    simulate(load_vehicle("pals"), make_fishhook(35), controller=rec, seed=2)
    cal = load_calibration(default_calibration_path(), "pals-suv")
    cases = [("PID", "kalman")] + [(mode, src) for mode in ("FF_PID", "FF_SS_PID") for src in ("kalman", "driver")]
    for mode, source in cases:
        c = GatedLaw(Controller(mode, cal, accel_source=source), TorqueLimits())
        times = []
        for _ in range(5):
            c.reset()
            for t, m in rec.samples:
                t0 = time.perf_counter_ns()
                c.update(m, t)
                times.append(time.perf_counter_ns() - t0)
        us = np.array(times) / 1000
        label = mode if mode == "PID" else f"{mode} ({source})"
        print(f"Controller.update {label:<20}: median {np.median(us):6.1f} us, p99 {np.percentile(us, 99):6.1f} us "
              f"({len(us)} calls)")


if __name__ == "__main__":
    main()
