"""Estimator quality (issue 5): RMSE of ax/ay against the plant's truth and the
lead on the steering-driven ay rise, Kalman vs the raw IMU (gravity removed) vs
the driver-input model alone, in the step steer and the 35 mph fishhook.

  .venv/bin/python benchmarks/estimator_quality.py
"""

from __future__ import annotations

import numpy as np

from palsctl.control.feedforward import default_calibration_path, load_calibration
from palsctl.control.inputs import kinematic_accelerations
from palsctl.estimation.kalman import from_calibration
from plant_sim.manoeuvres import StepSteer, make_fishhook
from plant_sim.params import load_vehicle
from plant_sim.sim import simulate


class Probe:
    """Runs the estimators on the measurements; commands zero torque (passive-like)."""

    def __init__(self, cal):
        self.kf = from_calibration(cal)
        self.inputs = cal.inputs
        self.rows = []

    def update(self, m, t):
        kx, ky = self.kf.update(m, t)
        ix, iy = kinematic_accelerations(m)
        dy = self.inputs.lateral(m.steering_wheel_angle, m.vehicle_speed)
        self.rows.append((t, kx, ky, ix, iy, dy))
        return (0.0, 0.0, 0.0, 0.0)


def rise_time(t, y, level):
    k = np.nonzero(y >= level)[0]
    return t[k[0]] if len(k) else np.nan


def main() -> None:
    cal = load_calibration(default_calibration_path(), "pals-suv")
    for man in (StepSteer(), make_fishhook(35)):
        probe = Probe(cal)
        r = simulate(load_vehicle("pals"), man, controller=probe, seed=3)
        est = np.array(probe.rows)
        t = est[:, 0]
        n = len(t)
        ay_true, ax_true = r["ay"][:n], r["ax"][:n]
        m = t > man.t_start - 0.5
        rm = lambda a, b: float(np.sqrt(np.mean((a[m] - b[m]) ** 2)))  # noqa: E731
        level = 0.5 * np.max(ay_true[t < man.t_start + 0.6])
        lead_kf = rise_time(t, ay_true, level) - rise_time(t, est[:, 2], level)
        lead_imu = rise_time(t, ay_true, level) - rise_time(t, est[:, 4], level)
        print(f"{man.name:<11} ay RMSE: Kalman {rm(est[:, 2], ay_true):.3f}, IMU {rm(est[:, 4], ay_true):.3f}, "
              f"driver model {rm(est[:, 5], ay_true):.3f} m/s^2 | ax RMSE: Kalman {rm(est[:, 1], ax_true):.3f}, "
              f"IMU {rm(est[:, 3], ax_true):.3f} | 50 % ay rise: Kalman leads truth by {1000 * lead_kf:.0f} ms, "
              f"IMU by {1000 * lead_imu:.0f} ms")


if __name__ == "__main__":
    main()
