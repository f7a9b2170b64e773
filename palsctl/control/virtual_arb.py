"""The virtual anti-roll bar: the ladder's rung for a lost IMU or attitude.

PALS replaces the car's anti-roll bars, so when the attitude feedback is gone
the actuators can still be the bars they replaced, from the ride heights alone.
A bar of roll stiffness ``K`` [N m/rad] on an axle of track ``t`` [m] pushes
the body up at the left corner with ``F = K (s_L - s_R) / t^2`` and down at the
right corner by as much (s = suspension compression; body roll ``phi`` gives
``s_L - s_R = -t sin(phi)``, so the couple ``F t = -K sin(phi)`` is the bar's).
The PALS force at a wheel is ``beta(s) T``, so the rocker torque per corner is

    T_L = K (s_L - s_R) / (t^2 beta(s_L)),   T_R = -K (s_L - s_R) / (t^2 beta(s_R)).

``K`` per axle is the passive car's bar (from the calibration file that
``plant-sim fit`` writes from the vehicle parameters) times ``gain`` >= 1, so
the bar-less PALS car gets back at least the passive car's roll stiffness (its
springs are the same). The gate saturates it per corner as every law and slews
it at the rung's own rate limit (``control.virtual_arb_rate_nm_per_s``, the
step's mode table): the ride heights carry wheel-hop content a real bar passes
on but a 2 ms torque loop need not chase.

Pure: no clock, no I/O, no limits. It is a ``Law`` (``control.controller``:
``update(inputs, dt)``, ``handover``, ``reset``) so the control step runs it as
one more rung. The arithmetic is ``law_kernel.bar`` over preallocated arrays.
"""

from __future__ import annotations

import math

from . import law_kernel
from .controller import ControllerOutput, LawInputs, bind_law
from .feedforward import VehicleFacts

ZERO4 = (0.0, 0.0, 0.0, 0.0)
HEIGHTS_ONLY = (0, 0, 0, 0, 0, 0, 4)     # BoundLaw's field positions for inputs that are the four heights alone


def _params(facts: VehicleFacts, stiffness: tuple[float, float], p=None):
    """The bar's parameters packed into ``p`` (None: a new ``law_kernel.params()``)."""
    p = law_kernel.params() if p is None else p
    law_kernel.pack_facts(p, facts)
    law_kernel.pack_bar(p, *stiffness)
    return p


def bar_torques(facts: VehicleFacts, stiffness: tuple[float, float], heights) -> tuple:
    """Rocker torques [N m] (FL, FR, RL, RR) of bars of roll ``stiffness``
    (front, rear) [N m/rad] at the suspension compressions ``heights`` [m]
    (zero where any height is not finite)."""
    k = law_kernel.BoundLaw(_params(facts, stiffness), law_kernel.state(), law_kernel.inputs_outputs(),
                            HEIGHTS_ONLY)
    k.bar(tuple(heights))
    return k.total()


class VirtualAntiRollBar:
    """Bars of ``gain`` times the passive car's roll stiffness, through beta."""

    def __init__(self, facts: VehicleFacts, gain: float = 1.0, params=None):
        """``params``: the parameter array (``law_kernel``'s layout) to pack
        into -- the control step's bank row, which its kernel runs -- or None."""
        if not gain >= 1.0 or not math.isfinite(gain):
            raise ValueError(f"virtual anti-roll bar gain: {gain} must be >= 1 (at least the passive car's bars)")
        self.facts = facts
        self.stiffness = (gain * facts.anti_roll_bar_front, gain * facts.anti_roll_bar_rear)
        self.params = _params(facts, self.stiffness, params)
        self._kernel = bind_law(self.params)

    def reset(self) -> None:
        """Stateless: nothing to forget."""

    def handover(self) -> None:
        """Entered from another rung: the control step crossfades from that rung's
        last command to this law over its ramp time, under the gate's slew."""

    def update(self, inputs: LawInputs, dt: float) -> ControllerOutput:
        """One cycle from the ride heights alone (IMU and attitude may be stale;
        ``dt`` unused: a bar has no dynamics). Non-finite heights: zero intent."""
        k = self._kernel
        valid = k.bar(inputs.m)
        out = k.total()
        return ControllerOutput(out, ZERO4, ZERO4, math.nan, math.nan, valid, arb=out)
