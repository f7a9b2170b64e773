"""The multi-objective attitude PID of the paper, eqs. (17)-(19).

Four loops -- pitch front, pitch rear, roll front, roll rear -- each
    u = -(Kp x + Ki int(x) + Kd x_dot)
on the measured angle x (target zero) and the gyro's rate (first-order filtered
at each axis' ``d_filter_hz``: the "filtered derivative"). Corners take (FL, FR, RL, RR):
    pitch:  T1 = T2 = u_pf,   T3 = T4 = -u_pr      (eq. 17)
    roll:   T1 = -T2 = u_rf,  T3 = -T4 = u_rr      (eq. 18)
and the corner torque is their sum (eq. 19). Anti-windup: a loop's integrator
stops whenever integrating would push a corner it drives further into its
torque limit (conditional integration), so it recovers without overshoot. The
limit is the gate's: its saturation flags of the previous cycle come in with
each update (the gate alone saturates, one cycle later is what it knows).

The arithmetic is ``law_kernel.pid`` (compiled: flat arrays, no allocation);
``AttitudePID`` is its gains and state as the laws hold them.
"""

from __future__ import annotations

from . import law_kernel
from .gains import AttitudeGains


class AttitudePID:
    """The PID's ``gains`` packed into the law's parameter array ``p`` and its
    state array ``x`` (``law_kernel``'s layout), which the law's kernel updates."""

    def __init__(self, gains: AttitudeGains, p, x):
        self.gains = gains
        self.x = x
        law_kernel.pack_gains(p, gains.pitch, gains.roll)
        self.reset()

    @property
    def integral(self) -> list[float]:
        """The four loops' integrals of the angle [rad s] (pitch front, pitch rear, roll front, roll rear)."""
        return law_kernel.integrals(self.x)

    def reset(self) -> None:
        """Integrals zero; the rate filters start from the next update's rates."""
        law_kernel.reset(self.x)
