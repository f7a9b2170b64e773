"""The paper's PID gains (Table II), same front and rear ("F&R").

The table gives no units; we read them in SI (N m of low-speed-shaft torque per
rad, per rad s, per rad/s). The other reading, per degree, was tried on this
plant and rejected: with the sensors' and actuators' delays it limit-cycles
(a 2.5 Hz, +-273 N m roll oscillation in steady-state cornering). In SI the D
terms are small (4 N m per rad/s). ``PID.per_degree`` keeps the other reading
one call away for studies.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

PER_DEG = 180.0 / math.pi     # N m/deg -> N m/rad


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

    @classmethod
    def per_degree(cls, kp: float, ki: float, kd: float) -> "PID":
        return cls(kp * PER_DEG, ki * PER_DEG, kd * PER_DEG)


@dataclass(frozen=True)
class AttitudeGains:
    pitch: PID
    roll: PID


PALS_PID = AttitudeGains(pitch=PID(1000.0, 20000.0, 4.0), roll=PID(500.0, 5000.0, 4.0))
FF_PID_NON = AttitudeGains(pitch=PID(100.0, 2500.0, 2.0), roll=PID(50.0, 1500.0, 2.0))
