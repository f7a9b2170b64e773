"""Events from a run's time series and the run's outcome: two-wheel lift, NHTSA
tip-up, rollover, spin-out.

* Two-wheel lift: both tyres of one side carry no load (Fz = 0) at once.
* Tip-up (NHTSA): both wheels of one side at least 50.8 mm (2 in) off the ground.
* Rollover: the roll angle reaches the static tip angle ``atan(t / (2 h))`` of the
  whole car (its CG over the outer tyres' contact line; h the total CG height), or
  the roll energy alone can carry it there: 0.5 I phi_dot^2 >= m g dH, with dH the
  CG rise still needed about the outer contact line (energy criterion after
  Johansson & Gafvert 2004). Either ends the run.
* Indeterminate (solver): the integrator left the states a car can reach
  (``vehicle.model.physical``) before the end; the run up to then is kept, but
  its outcome is neither survival nor rollover (``Outcome.INDETERMINATE``).
* Spin-out: the body slip angle beta = atan2(vy, vx) of the yaw-frame velocity
  beyond ``SPIN_SLIP`` while the car moves faster than ``SPIN_MIN_SPEED``, or the
  car travelling backwards (vx <= -``BACKWARDS_SPEED``) before the run ends.

``classify`` is the one place a run's outcome is decided: the worst thing the
wheels did (``Outcome``, worst first) and, beside it, whether and when the car
spun out -- a car that tips up and spins is both. ``plant-sim run``'s summary,
the study's tables, the bench table and the campaign rows all call it.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from .params import Vehicle

TIP_UP_HEIGHT = 0.0508  # [m] NHTSA two-inch criterion
G = 9.81
# Spin-out bound on the body slip angle [rad]. FMVSS 126's lateral-stability
# criteria (yaw rate 1.0 s / 1.75 s after the steer below 35 % / 20 % of its
# peak) are defined for the sine-with-dwell only, so a bound on the slip angle
# stands in for them on every manoeuvre: assumed 20 deg, well beyond the few
# degrees a car holds at its steady-state cornering limit on a dry road (this
# plant: 3 deg in the ISO 4138 ramp, 2 deg braking in a turn) and short of the 90 deg of a car sliding
# sideways, the point past which no driver recovers it.
SPIN_SLIP = math.radians(20.0)
SPIN_MIN_SPEED = 3.0    # [m/s] below it the slip angle of a near-standstill car says nothing (assumed)
BACKWARDS_SPEED = 0.5   # [m/s] travelling backwards: vx below -0.5 m/s (1.8 km/h), beyond a standstill's creep


@dataclass(frozen=True)
class Interval:
    kind: str        # "two-wheel-lift" or "tip-up"
    side: str        # "left" or "right"
    start: float     # [s]
    end: float       # [s] (end of the run if still lifted)

    @property
    def duration(self) -> float:
        return self.end - self.start


def intervals(t: np.ndarray, flag: np.ndarray, kind: str, side: str) -> list[Interval]:
    """Intervals where the boolean ``flag`` is true."""
    out = []
    f = np.concatenate([[False], flag.astype(bool), [False]])
    d = np.diff(f.astype(int))
    starts, ends = np.nonzero(d == 1)[0], np.nonzero(d == -1)[0]
    for s, e in zip(starts, ends):
        out.append(Interval(kind, side, float(t[s]), float(t[min(e, len(t) - 1)])))
    return out


def lift_events(t: np.ndarray, fz: np.ndarray, lift_height: np.ndarray) -> list[Interval]:
    """Two-wheel lift and tip-up intervals from tyre loads fz[n,4] [N] and wheel
    lift heights lift_height[n,4] [m] (wheel-centre height above the unloaded radius)."""
    ev = []
    for side, (a, b) in (("left", (0, 2)), ("right", (1, 3))):
        ev += intervals(t, (fz[:, a] <= 0.0) & (fz[:, b] <= 0.0), "two-wheel-lift", side)
        ev += intervals(t, (lift_height[:, a] >= TIP_UP_HEIGHT) & (lift_height[:, b] >= TIP_UP_HEIGHT),
                        "tip-up", side)
    return sorted(ev, key=lambda e: e.start)


# RolloverDetector.limits: its constants, packed for ``rolls_over``
TIP_ANGLE, LEVER, INERTIA, MASS = 0, 1, 2, 3


@njit(cache=True, error_model="numpy")
def rolls_over(limits, roll, roll_rate, two_wheel_lift):
    """The rollover criterion (see module doc) for roll [rad], roll rate [rad/s]
    and whether one side's two wheels are off the ground; ``limits`` is a
    ``RolloverDetector``'s (tip angle [rad], lever [m], roll inertia about the
    contact line [kg m^2], mass [kg]). Compiled: the batch loop's period kernel
    calls it between plant steps."""
    tip_angle = limits[TIP_ANGLE]
    if abs(roll) >= tip_angle:
        return True
    if not two_wheel_lift or roll * roll_rate <= 0.0:
        return False
    # CG rise from now to the tip point about the outer contact line
    rise = limits[LEVER] * (1.0 - math.cos(tip_angle - abs(roll)))
    return 0.5 * limits[INERTIA] * roll_rate**2 >= limits[MASS] * G * rise


class RolloverDetector:
    """Per-sample rollover check (see module doc)."""

    def __init__(self, vehicle: Vehicle):
        c = vehicle.chassis
        m = vehicle.total_mass
        unsprung = 2 * (vehicle.front.unsprung_mass + vehicle.rear.unsprung_mass)
        self.h = (vehicle.sprung_mass * c.cg_height + unsprung * vehicle.front.wheel_radius) / m
        self.half_track = 0.25 * (vehicle.front.track + vehicle.rear.track)
        self.tip_angle = math.atan2(self.half_track, self.h)
        self.lever = math.hypot(self.half_track, self.h)
        # roll inertia of the whole car about the contact line
        self.inertia = c.roll_inertia + m * self.lever**2
        self.m = m
        self.limits = np.array([self.tip_angle, self.lever, self.inertia, self.m])

    def check(self, roll: float, roll_rate: float, two_wheel_lift: bool) -> bool:
        return bool(rolls_over(self.limits, float(roll), float(roll_rate), bool(two_wheel_lift)))


class Outcome(enum.Enum):
    """What the wheels did, worst first. ``value`` is the campaign rows'
    vocabulary, ``label`` the tables' words."""

    INDETERMINATE = "indeterminate"   # the solver failed, not the car: never survival, never rollover
    ROLLOVER = "rollover"
    TIP_UP = "tip-up"
    TWO_WHEEL_LIFT = "two-wheel-lift"
    WHEELS_DOWN = "ok"

    @property
    def label(self) -> str:
        return {"indeterminate": "indeterminate (solver)", "rollover": "rollover", "tip-up": "tip-up",
                "two-wheel-lift": "two-wheel lift", "ok": "wheels down"}[self.value]


@dataclass(frozen=True)
class RunOutcome:
    """A run's outcome: the worst thing the wheels did (``wheels``, first at
    ``at`` [s], None for wheels down) and the spin-out beside it (``spin_out``
    [s], None: the car kept its heading; ``spin_reason`` what tripped it)."""

    wheels: Outcome
    at: float | None
    spin_out: float | None = None
    spin_reason: str | None = None

    @property
    def upright(self) -> bool:
        """No tip-up, no rollover, no solver failure (a spin-out may be beside it)."""
        return self.wheels in (Outcome.TWO_WHEEL_LIFT, Outcome.WHEELS_DOWN)

    @property
    def spun(self) -> bool:
        return self.spin_out is not None

    def text(self) -> str:
        """e.g. "tip-up at 2.32 s + spin-out at 3.10 s (travelling backwards)"."""
        out = self.wheels.label + (f" at {self.at:.2f} s" if self.at is not None else "")
        if self.spun:
            out += f" + spin-out at {self.spin_out:.2f} s ({self.spin_reason})"
        return out


def spin_out(t: np.ndarray, vx: np.ndarray, vy: np.ndarray) -> tuple[float | None, str | None]:
    """(time [s], reason) of the first sample where the car spun out (see the
    module doc), or (None, None)."""
    vx, vy = np.asarray(vx, float), np.asarray(vy, float)
    slip = np.abs(np.arctan2(vy, vx))
    fast = np.hypot(vx, vy) >= SPIN_MIN_SPEED
    over = np.nonzero(fast & (slip >= SPIN_SLIP))[0]
    back = np.nonzero(vx <= -BACKWARDS_SPEED)[0]
    k_slip = int(over[0]) if len(over) else None
    k_back = int(back[0]) if len(back) else None
    if k_slip is None and k_back is None:
        return None, None
    if k_back is None or (k_slip is not None and k_slip <= k_back):
        return float(t[k_slip]), f"body slip up to {math.degrees(np.max(slip[fast])):.0f} deg"
    return float(t[k_back]), f"backwards at up to {-np.min(vx) * 3.6:.1f} km/h"


def classify(t: np.ndarray, vx: np.ndarray, vy: np.ndarray, events, rolled_over: bool,
             rollover_time: float | None) -> RunOutcome:
    """The run's outcome from its time series (``t`` [s], yaw-frame ``vx``, ``vy``
    [m/s]), its lift ``events`` (``Interval``s) and the rollover check."""
    when = {k: min((e.start for e in events if e.kind == k), default=None) for k in ("tip-up", "two-wheel-lift")}
    if rolled_over:
        wheels, at = Outcome.ROLLOVER, rollover_time
    elif when["tip-up"] is not None:
        wheels, at = Outcome.TIP_UP, when["tip-up"]
    elif when["two-wheel-lift"] is not None:
        wheels, at = Outcome.TWO_WHEEL_LIFT, when["two-wheel-lift"]
    else:
        wheels, at = Outcome.WHEELS_DOWN, None
    return RunOutcome(wheels, at, *spin_out(t, vx, vy))


def classify_result(r) -> RunOutcome:
    """``classify`` of a ``plant_sim.sim.Result``; a run the solver could not
    finish (its ``meta["diverged_at"]``, the partial result a DivergenceError
    carries) is indeterminate, whatever its wheels did before."""
    if r.meta.get("diverged_at") is not None:
        return indeterminate(r.meta["diverged_at"])
    return classify(r.t, r["vx"], r["vy"], r.events, r.rolled_over, r.rollover_time)


def indeterminate(t: float) -> RunOutcome:
    """The outcome of a run the solver could not finish (diverged at ``t`` [s])."""
    return RunOutcome(Outcome.INDETERMINATE, t)
