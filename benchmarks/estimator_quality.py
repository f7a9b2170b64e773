"""Estimator quality (issue 5): RMSE of ay/ax against the plant's truth and the
lead on the steering-driven ay rise over the raw IMU (gravity removed), for the
Kalman filter, the raw IMU and the driver-input model alone. The measurements
are recorded from closed-loop FF-PID-non runs (the car the estimate serves) in
the step steer and the 35 mph fishhook, then replayed through each estimator.

  .venv/bin/python benchmarks/estimator_quality.py
"""

from __future__ import annotations

import numpy as np

from palsctl.control.controller import Controller, TorqueLimits
from palsctl.control.feedforward import default_calibration_path, load_calibration
from palsctl.control.inputs import kinematic_accelerations
from palsctl.estimation.kalman import from_calibration
from plant_sim.manoeuvres import StepSteer, make_fishhook
from plant_sim.params import load_vehicle
from plant_sim.sim import simulate


class Recording:
    """Wraps the controller and keeps every measurement it was given."""

    def __init__(self, controller):
        self.c = controller
        self.samples = []

    def update(self, m, t):
        self.samples.append((t, m))
        return self.c.update(m, t)


def first_crossing(t, y, level):
    k = np.nonzero(y >= level)[0]
    return t[k[0]] if len(k) else np.nan


def evaluate(cal, man):
    rec = Recording(Controller("FF_PID", cal, TorqueLimits((273.0,) * 4)))
    r = simulate(load_vehicle("pals"), man, controller=rec, seed=3)
    t = np.array([s[0] for s, _ in zip(rec.samples, range(len(rec.samples)))])
    n = len(t)
    truth_ay, truth_ax = r["ay"][:n], r["ax"][:n]
    kf, drv = from_calibration(cal), cal.inputs.fresh()
    est = {"Kalman": [], "IMU": [], "driver model": []}
    for tt, m in rec.samples:
        est["Kalman"].append(kf.update(m, tt))
        est["IMU"].append(kinematic_accelerations(m))
        est["driver model"].append(drv.update(m, tt))
    m = t > man.t_start - 0.5
    level = 0.5 * np.max(truth_ay[(t > man.t_start) & (t < man.t_start + 0.6)])
    t_imu = first_crossing(t, np.array(est["IMU"])[:, 1], level)
    out = []
    for name, e in est.items():
        e = np.array(e)
        ay_rmse = float(np.sqrt(np.mean((e[m, 1] - truth_ay[m]) ** 2)))
        ax_rmse = float(np.sqrt(np.mean((e[m, 0] - truth_ax[m]) ** 2)))
        lead = 1000 * (t_imu - first_crossing(t, e[:, 1], level))
        out.append(f"{name}: ay {ay_rmse:.3f}, ax {ax_rmse:.3f} m/s^2 RMSE, lead over IMU {lead:+.0f} ms")
    print(f"{man.name:<11} " + " | ".join(out))


def main() -> None:
    cal = load_calibration(default_calibration_path(), "pals-suv")
    for man in (StepSteer(), make_fishhook(35)):
        evaluate(cal, man)


if __name__ == "__main__":
    main()
