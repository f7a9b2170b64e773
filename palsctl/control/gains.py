"""The paper's PID gains (Table II). Angles in rad, rates in rad/s, torque at the
low-speed shaft in N m; the same gains front and rear ("F&R")."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class PID:
    kp: float     # [N m / rad]
    ki: float     # [N m / (rad s)]
    kd: float     # [N m s / rad]

    def __post_init__(self):
        for name in ("kp", "ki", "kd"):
            v = getattr(self, name)
            if not (v >= 0.0 and v < float("inf")):
                raise ValueError(f"{name}: gains must be finite and non-negative, got {v}")


@dataclass(frozen=True)
class AttitudeGains:
    pitch: PID
    roll: PID


PALS_PID = AttitudeGains(pitch=PID(1000.0, 20000.0, 4.0), roll=PID(500.0, 5000.0, 4.0))
FF_PID_NON = AttitudeGains(pitch=PID(100.0, 2500.0, 2.0), roll=PID(50.0, 1500.0, 2.0))
