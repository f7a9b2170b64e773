"""The paper's PID gains (Table II), same front and rear ("F&R").

The table gives no units. We read them as acting on angles in degrees (torque at
the low-speed shaft in N m per deg, per deg s, per deg/s): in radians the D terms
(4 and 2) would be negligible (4 N m at 57 deg/s of roll rate), and the PALS-PID
response would be far too slow to give the paper's 42 % step-steer roll
mitigation. ``PID`` holds SI gains (per rad); the tables are converted once here.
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


PALS_PID = AttitudeGains(pitch=PID.per_degree(1000.0, 20000.0, 4.0), roll=PID.per_degree(500.0, 5000.0, 4.0))
FF_PID_NON = AttitudeGains(pitch=PID.per_degree(100.0, 2500.0, 2.0), roll=PID.per_degree(50.0, 1500.0, 2.0))
