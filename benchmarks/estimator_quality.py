"""Estimator quality (issue 5): RMSE of ay/ax against the plant's truth (the
sprung mass centre's acceleration) and the lead on the steering-driven ay rise
over the raw IMU (gravity removed), for the Kalman filter, the raw IMU and the
driver-input model alone. The measurements are recorded from closed-loop
FF-PID-non runs (the car the estimate serves), then replayed through each
estimator; several sensor seeds (bias and noise draws) per manoeuvre.

The lead is the time between the IMU's and the estimate's first crossing of half
the first ay peak, interpolated between samples. Also printed: the filter's peak
smoothed NIS (for its health limit) and its update time.

  .venv/bin/python benchmarks/estimator_quality.py [--seeds 3]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from palsctl.control.controller import Controller, TorqueLimits
from palsctl.control.gate import GatedLaw
from palsctl.control.feedforward import default_calibration_path, load_calibration
from palsctl.control.inputs import kinematic_accelerations
from palsctl.estimation.kalman import from_calibration
from plant_sim.scenarios.manoeuvres import AccelerationBraking, BrakeInTurn, Sinusoid, StepSteer, make_fishhook
from plant_sim.vehicle.params import load_vehicle
from plant_sim.sim import MeasurementLog, simulate


def first_crossing(t, y, level):
    """First time y rises through ``level`` (sign of level picks the direction),
    linearly interpolated; NaN if never."""
    s = np.sign(level)
    k = np.nonzero(s * y >= s * level)[0]
    if not len(k) or k[0] == 0:
        return np.nan
    i = k[0]
    return t[i - 1] + (t[i] - t[i - 1]) * (level - y[i - 1]) / (y[i] - y[i - 1])


def evaluate(cal, man, seed):
    rec = MeasurementLog(GatedLaw(Controller("FF_PID", cal), TorqueLimits()))
    r = simulate(load_vehicle("pals"), man, controller=rec, seed=seed)
    t = np.array([s[0] for s in rec.samples])
    n = len(t)
    truth = np.column_stack([r["ax"][:n], r["ay"][:n]])
    kf, drv = from_calibration(cal), cal.inputs.fresh()
    est = {"Kalman": [], "IMU": [], "driver model": []}
    nis, cost = [], []
    for tt, m in rec.samples:
        t0 = time.perf_counter()
        est["Kalman"].append(kf.update(m, tt))
        cost.append(time.perf_counter() - t0)
        nis.append(kf.nis)
        est["IMU"].append(kinematic_accelerations(m))
        est["driver model"].append(drv.update(m, tt))
    est = {k: np.array(v) for k, v in est.items()}
    upright = np.cumsum(np.abs(r["roll"][:n]) > 0.3) == 0      # a rolled-over car is no test of an estimator
    mask = (t > 0.5) & upright
    t0 = getattr(man, "t_start", 1.0)
    ay = truth[:, 1]
    window = (t > t0) & (t < t0 + 0.8)
    peak = ay[window][np.argmax(np.abs(ay[window]))]
    t_imu = first_crossing(t, est["IMU"][:, 1], 0.5 * peak)
    out = {}
    for name, e in est.items():
        rmse = np.sqrt(np.mean((e[mask] - truth[mask]) ** 2, axis=0))
        lead = 1000 * (t_imu - first_crossing(t, e[:, 1], 0.5 * peak))
        out[name] = (rmse[1], rmse[0], lead)
    return out, max(nis[int(0.5 / (t[1] - t[0])):]), np.median(cost) * 1e6


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, default=3)
    args = ap.parse_args()
    cal = load_calibration(default_calibration_path(), "pals-suv")
    cases = (StepSteer(), make_fishhook(35), make_fishhook(50), BrakeInTurn(),
             Sinusoid(frequency=1.0, amplitude=0.35), AccelerationBraking())
    print(f"{'manoeuvre':<20} {'estimator':<13} {'ay RMSE':>8} {'ax RMSE':>8} {'lead [ms]':>10}   (median of "
          f"{args.seeds} seeds; m/s^2)")
    for man in cases:
        runs = [evaluate(cal, man, seed) for seed in range(1, args.seeds + 1)]
        label = man.name + (f" {man.mes_mph:.0f}mph" if hasattr(man, "mes_mph") else "")
        for name in runs[0][0]:
            ay, ax, lead = np.median([r[0][name] for r in runs], axis=0)
            lead_s = f"{lead:+10.1f}" if man.name in ("step-steer", "fishhook", "sinusoid") else f"{'-':>10}"
            print(f"{label:<20} {name:<13} {ay:8.3f} {ax:8.3f} {lead_s}")
        print(f"{'':<20} Kalman peak smoothed NIS {max(r[1] for r in runs):.1f}, "
              f"update median {np.median([r[2] for r in runs]):.0f} us")


if __name__ == "__main__":
    main()
