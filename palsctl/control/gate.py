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
beyond it. The arithmetic (and the step's crossfade into the proposal) is
``law_kernel.gate`` over one preallocated array, compiled with the laws; the
control step runs it inside ``law_kernel.step`` on its own array, ``Gate`` and
``GatedLaw`` are the offline tools' and the tests' way to it.
"""

from __future__ import annotations

from . import law_kernel
from .controller import LawInputs, TorqueLimits

NO_SATURATION = (0, 0, 0, 0)


class Gate:
    """The gate over one preallocated array (``law_kernel``'s ``gate``):
    ``limits`` [N m] x4 fixed, the last command held. ``propose(w, new, old)``
    sets the proposal (a rung change's crossfade: weight ``w`` of ``new``, the
    rest of ``old``; ``w`` >= 1: ``new``), ``run(scale, max_step)`` gates the
    proposal held -> (torques, ok, saturated), ``clear()`` zeroes the last
    command."""

    def __init__(self, limits, last=(0.0, 0.0, 0.0, 0.0)):
        self._g = law_kernel.gate_array(limits, last)
        k = law_kernel.BoundGate(self._g)
        self.propose, self.run, self.clear = k.propose, k.run, k.clear


def gate(proposed, scale: float, limits, last, max_step: float) -> tuple[tuple, bool, tuple]:
    """One gating: ``proposed`` [N m] x4, ``scale`` 0..1, ``limits`` [N m] x4,
    ``last`` the previous gated command [N m] x4, ``max_step`` [N m]. Returns
    (torques, ok, saturated): ``ok`` False when a non-finite value (or scale)
    was zeroed."""
    g = Gate(limits, last)
    g.propose(1.0, proposed, proposed)
    return g.run(scale, max_step)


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
        self._gate = Gate(self.limits.torque)
        self.last = (0.0, 0.0, 0.0, 0.0)
        self.saturated = NO_SATURATION
        self._t = None

    def update(self, m, t: float, accel=None):
        dt = self.period if self._t is None else min(max(t - self._t, 0.0), 5.0 * self.period)
        self._t = t
        out = self.law.update(LawInputs(m, accel, self.saturated), dt)
        self._gate.propose(1.0, out.total, out.total)
        self.last, _, self.saturated = self._gate.run(1.0, self.max_step)
        return out._replace(total=self.last)
