"""``Controller.update(inputs, dt) -> ControllerOutput``: the PID and
feedforward laws (the ``Law`` protocol), pure.

No I/O, no clock, no limits: the caller passes the period ``dt`` [s] and the
gate (``control.gate``) saturates and slews the intent. The same object runs
in the daemon and in the batch simulator. Modes (the DBC's value table):

* ``OFF``       -- zero torque;
* ``PID``       -- PALS-PID: the attitude PID alone;
* ``FF_PID``    -- FF-PID-non: fitted compensation model + the PID;
* ``FF_SS_PID`` -- steady-state model (eqs. 1-5) + the PID.

Gains per mode come from ``gains`` (``palsctl.control.gains.DEFAULT``, the tuned
set, unless given; ``TABLE_II`` is the paper's).

Accelerations for the feedforward come from ``accel_source`` (see
``palsctl.estimation``: ``"kalman"`` by default, ``"driver"`` or ``"imu"``); an
``estimator`` (any object with ``update(inputs, t) -> (ax, ay)`` and ``reset()``) overrides it,
and ``inputs.accel`` overrides both.

Non-finite or implausible inputs never reach the output: the controller's
intent is zero for that cycle (the gate ramps down to it at the rate limit),
its integrators freeze, and it reports ``valid = False``.

The arithmetic is ``law_kernel.feedforward_pid`` over the law's preallocated
arrays (compiled: no allocation, no Python objects); this class builds them
once and the ``ControllerOutput`` each cycle. The control step packs its laws
into rows of its bank (``arrays``) and runs them through ``law_kernel.step``,
not through ``update`` (its output a view built when read).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple, Protocol

from ..contract import contract
from ..estimation import SOURCES, make_estimator
from . import law_kernel
from .feedforward import Calibration, CalibrationError, actuator_ratings
from .gains import DEFAULT, AttitudeGains
from .inputs import FIELDS, all_finite
from .modes import TABLE as MODE_TABLE
from .pid import AttitudePID

MODES = contract().requestable_modes     # the DBC's RequestedMode table: OFF, PID, FF_PID, FF_SS_PID (the ladder's VIRTUAL_ARB rung is not a Controller mode)
PEAK_TORQUE = actuator_ratings().peak    # [N m] per corner: the actuators' LSS peak (the calibration's); no limit may exceed it


@dataclass(frozen=True)
class TorqueLimits:
    """Per-corner saturation [N m] (FL, FR, RL, RR) and slew rate [N m/s].

    The default is the actuators' peak: measured on the plant (results/report.md,
    "Torque limit"), the continuous rating leaves the step steer's mitigation at
    6 % and the 50 mph fishhook worse than passive, while the peak's transients
    keep the windings below the temperature where the actuator's own thermal
    limit starts derating it towards continuous."""

    torque: tuple[float, float, float, float] = PEAK_TORQUE
    rate: float = 10000.0
    peak: tuple[float, float, float, float] = PEAK_TORQUE   # the ratings no limit may exceed

    def __post_init__(self):
        if len(self.torque) != 4 or not all(0.0 <= t <= peak for t, peak in zip(self.torque, self.peak)):
            raise ValueError(f"limits.torque: each corner in [0, its peak {self.peak}] N m, got {self.torque}")
        if not 0.0 < self.rate < math.inf:
            raise ValueError(f"limits.rate: must be positive and finite, got {self.rate}")


class LawInputs(NamedTuple):
    """What a law reads each cycle (the ``Law`` protocol's ``inputs``)."""

    m: object                       # ControllerInputs (SI)
    accel: tuple | None = None      # (ax, ay) [m/s^2] from the step's shared estimator; None: the law's own
    saturated: tuple = (0, 0, 0, 0)  # the gate's saturation flags of the previous cycle (+1/-1/0 per corner)


class ControllerOutput(NamedTuple):
    """A law's intent: ``total`` unclamped (the gate saturates and slews it)."""

    total: tuple[float, float, float, float]   # intended LSS torque [N m], before the gate
    ff: tuple[float, float, float, float]      # feedforward part
    pid: tuple[float, float, float, float]     # PID part
    ax: float                                  # acceleration used by the feedforward [m/s^2]
    ay: float
    valid: bool                                # inputs were usable this cycle
    arb: tuple = (0.0, 0.0, 0.0, 0.0)          # virtual anti-roll bar part (its own rung) [N m]


class Law(Protocol):
    """A control law of the ladder: the PID, the feedforward PID, the virtual
    anti-roll bar. Pure: no clock, no limits. (The control step runs the same
    arithmetic on its bank rows in ``law_kernel.step``: its handover resets the
    row's state as ``handover`` does.)"""

    def update(self, inputs: LawInputs, dt: float) -> ControllerOutput:
        """One cycle ``dt`` [s] after the previous one (the step computes it once
        for every law): the unclamped intent."""

    def handover(self) -> None:
        """Entered from another rung: forget the dynamic state (integrators); the
        step crossfades from the last command and the gate slews from it."""

    def reset(self) -> None:
        """Back to the state at construction."""


ZERO4 = (0.0, 0.0, 0.0, 0.0)
OFF_OUTPUT = ControllerOutput(ZERO4, ZERO4, ZERO4, 0.0, 0.0, True)
INVALID_OUTPUT = ControllerOutput(ZERO4, ZERO4, ZERO4, math.nan, math.nan, False)
# where the laws' kernels find what they read in the inputs tuple (law_kernel.BoundLaw)
LAW_FIELDS = (FIELDS.index("pitch"), FIELDS.index("roll"), FIELDS.index("pitch_rate"), FIELDS.index("roll_rate"),
              FIELDS.index("height_fl"), FIELDS.index("vehicle_speed"), len(FIELDS))
if FIELDS[LAW_FIELDS[4]:LAW_FIELDS[4] + 4] != ("height_fl", "height_fr", "height_rl", "height_rr"):
    raise ImportError(f"inputs: the ride heights must follow each other FL, FR, RL, RR, got {FIELDS}")


def bind_law(p):
    """A law's kernel binding over parameters ``p`` and fresh state and io arrays."""
    return law_kernel.BoundLaw(p, law_kernel.state(), law_kernel.inputs_outputs(), LAW_FIELDS)


class Controller:
    """PALS-PID and the feedforward PIDs (``mode``). ``dt`` [s]: the nominal
    period its own estimator is built for (None: the configuration's)."""

    def __init__(self, mode: str = "PID", calibration: Calibration | None = None, dt: float | None = None,
                 gains: dict[str, AttitudeGains] | None = None, estimator=None, accel_source: str = "kalman",
                 arrays: tuple | None = None):
        """``arrays``: the law's parameter and state arrays (``law_kernel``'s
        layout, as ``params()`` and ``state()`` give them) to pack and run on --
        the control step's bank rows, which its kernel runs -- or None: its own."""
        if mode not in MODES:
            raise ValueError(f"mode: {mode!r} not one of {', '.join(MODES)}")
        if MODE_TABLE[mode].calibration and calibration is None:
            raise CalibrationError(f"mode {mode} needs a valid calibration file (PID and OFF do not)")
        self.mode = mode
        self.calibration = calibration
        if dt is None:                      # the configuration's period (imported late: config imports this module)
            from ..config import default_period
            dt = default_period()
        self.dt = dt
        gains = DEFAULT if gains is None else gains
        if mode != "OFF" and mode not in gains:
            raise ValueError(f"gains: no gains for mode {mode} (given for {', '.join(gains) or 'none'})")
        p, x = arrays if arrays is not None else (law_kernel.params(), law_kernel.state())
        self.params = p          # the law's parameters (law_kernel's layout), packed once
        self.pid = AttitudePID(gains[mode] if mode != "OFF" else DEFAULT["PID"], p, x)   # OFF never runs it
        if accel_source not in SOURCES:
            raise ValueError(f"accel_source: {accel_source!r} not one of {', '.join(SOURCES)}")
        if estimator is None and calibration is not None:
            estimator = make_estimator(accel_source, calibration, dt)
        self.estimator = estimator
        if mode == "FF_PID":
            self.model = calibration.fitted
        elif mode == "FF_SS_PID":
            self.model = calibration.steady_state
        else:
            self.model = None
        if self.model is not None:
            self.model.pack(p)
        self._kernel = law_kernel.BoundLaw(p, x, law_kernel.inputs_outputs(), LAW_FIELDS)
        self.reset()

    def reset(self) -> None:
        self.pid.reset()
        if self.estimator is not None:
            self.estimator.reset()
        self._clock = 0.0        # [s] the sum of the dt given: its own estimator's time

    def handover(self) -> None:
        """Take over from another law: the PID starts afresh (the step
        crossfades from the last command, so a mode change never steps it)."""
        self.pid.reset()

    def update(self, inputs: LawInputs, dt: float) -> ControllerOutput:
        """One cycle, ``dt`` [s] after the last. ``inputs.accel`` = (ax, ay)
        [m/s^2] computed by the caller (the daemon runs its Kalman filter every
        cycle, whichever mode is active) overrides this controller's own
        acceleration source; ``inputs.saturated``, the gate's saturation flags
        of the previous cycle, drive the PID's anti-windup."""
        m = inputs.m
        self._clock += dt
        if self.mode == "OFF":
            return OFF_OUTPUT
        ax = ay = 0.0
        if self.model is not None:
            accel = inputs.accel
            if accel is None:           # its own estimator (the offline tools); not on inputs it cannot use
                accel = self.estimator.update(m, self._clock) if all_finite(m) else (math.nan, math.nan)
            ax, ay = accel
        if not self._kernel.controller(m, ax, ay, dt, inputs.saturated):
            return INVALID_OUTPUT
        total, ff, pid = self._kernel.parts()
        return ControllerOutput(total, ff, pid, ax, ay, True)
