"""``gate``: the last word on every torque command (opendbc's safety idea: the
laws propose, the gate decides), and the only place a torque is saturated or
slew limited.

Per corner: a non-finite proposal is taken as zero (and reported), clamped to
the configured limits [N m] (which never exceed the actuators' rated peak),
scaled by the supervisor's ramp (0..1), moved at most ``max_step`` [N m] from
the last gated command (the running rung's rate limit times the nominal period,
never more after a stall: the caller passes the per-frame step) and clamped
again (the limits hold even against a last command beyond them: a
reconfiguration). The saturation flags say which corners' proposal lay beyond
its limit (+1 above, -1 below, 0 inside), before the ramp's scale (a ramp is
not saturation): the PID's anti-windup reads them on the next cycle
(``control.pid``).

The order (clamp, scale, slew) is the one the laws' own clamps and the gate
gave before issue 19 moved them here, so a law's intent gated here gives the
same torques: the ramp scales what the actuators could give, not an intent
beyond it.
"""

from __future__ import annotations

import math

from .controller import LawInputs, TorqueLimits

NO_SATURATION = (0, 0, 0, 0)


def gate(proposed, scale: float, limits, last, max_step: float) -> tuple[tuple, bool, tuple]:
    """``proposed`` [N m] x4, ``scale`` 0..1, ``limits`` [N m] x4, ``last`` the
    previous gated command [N m] x4, ``max_step`` [N m]. Returns (torques, ok,
    saturated): ``ok`` False when a non-finite value (or scale) was zeroed."""
    ok = True
    if not 0.0 <= scale <= 1.0:          # NaN included
        scale, ok = 0.0, False
    out = []
    sat = []
    for i in range(4):
        v = proposed[i]
        if not math.isfinite(v):
            v, ok = 0.0, False
        lim = limits[i]
        if v > lim:
            v, s = lim, 1
        elif v < -lim:
            v, s = -lim, -1
        else:
            s = 0
        sat.append(s)
        v *= scale
        p = last[i]
        v = p + max_step if v > p + max_step else p - max_step if v < p - max_step else v
        out.append(lim if v > lim else -lim if v < -lim else v)
    return tuple(out), ok, tuple(sat)


class GatedLaw:
    """A law behind the gate alone (full scale), keeping its own clock: the
    offline tools' controller for ``plant_sim.sim.simulate`` -- the calibration
    fit's PALS-PID, the loop identification, estimator replays -- and the laws'
    own tests. ``update(m, t) -> ControllerOutput`` with ``total`` gated.

    ``dt`` to the law: the time since the last update, the nominal ``period``
    on the first, at most five periods (as the control step)."""

    def __init__(self, law, limits: TorqueLimits = TorqueLimits(), period: float | None = None,
                 rate: float | None = None):
        """``rate`` [N m/s]: the slew limit (None: ``limits.rate``; the virtual
        bar's rung runs at its own, ``control.virtual_arb_rate_nm_per_s``)."""
        self.law = law
        self.limits = limits
        self.period = law.dt if period is None else period
        self.max_step = (limits.rate if rate is None else rate) * self.period
        self.reset()

    def reset(self) -> None:
        self.law.reset()
        self.last = (0.0, 0.0, 0.0, 0.0)
        self.saturated = NO_SATURATION
        self._t = None

    def update(self, m, t: float, accel=None):
        dt = self.period if self._t is None else min(max(t - self._t, 0.0), 5.0 * self.period)
        self._t = t
        out = self.law.update(LawInputs(m, accel, self.saturated), dt)
        self.last, _, self.saturated = gate(out.total, 1.0, self.limits.torque, self.last, self.max_step)
        return out._replace(total=self.last)
