"""Safety supervisor, degradation ladder and torque gate (opendbc's safety idea:
the controller proposes, the gate decides; control is not allowed by default).

PALS replaces the anti-roll bars, so zero torque is a car *worse* than the
passive one: zero is the ladder's last rung, not its first. Per lost input the
best law still possible runs (the rung, ``Decision.mode``):

    requested FF_PID / FF_SS_PID   needs IMU (accel, rate), attitude, ride heights,
                                    steering, pedals and a healthy estimator
    -> PID (PALS-PID)              needs IMU rate and attitude (estimator fault,
                                    steering/pedals/IMU accel or ride heights lost)
    -> VIRTUAL_ARB                 needs ride heights (IMU rate or attitude lost):
                                    the passive car's anti-roll bars rebuilt from
                                    the ride heights (``control.virtual_arb``)
    -> zero (SAFE)                 nothing left, or a command would be late: the
                                    torque ramps to zero; with the daemon dead the
                                    actuators' own command timeout engages their
                                    hardware fail-safe (active short circuit)

Going down a rung is immediate; going up needs the better rung's inputs healthy
for ``recovery_cycles`` cycles. The control step crossfades every rung change
over ``ramp_time`` and the gate rate-limits every command, so no transition
steps the torque by more than the rate limit times the period.

A trip is a running rung lost (its causes: the messages it needed, the
estimator, or a late command). ``latch_trips`` trips of one cause within
``latch_window`` seconds latch that cause out (fault LATCHED, an event): the
ladder then stays on the best rung that does not need it -- never zero for that
reason alone; a latched late-command cause leaves the virtual bar, a static law
that no loop delay destabilises. A mode request re-arms every latch.

Loop timing: an overrun (a period skipped) never drops the torque -- the
actuators hold a command for ``command_timeout`` (20 ms). A cycle more than
``command_timeout`` minus one period after the previous one is a late command
(LATE_COMMAND: the actuators may have timed out in between): SAFE, a trip.
More than ``overrun_limit_per_s`` overruns in a second: OVERRUN, DEGRADED, the
torque kept.

States (the DBC's ``ControllerState`` table):
* INIT: no torque until a rung's inputs have been valid for ``recovery_cycles``.
* ACTIVE: the requested mode runs.
* DEGRADED: a lower rung runs, or the requested one runs with a warning: the
  actuators report derating or a command timeout, their health report is stale
  (their faults would go unseen), the loop overran often, or the CAN controller
  is error-passive, or a foreign sender of our IDs was on the bus within the
  last second (FOREIGN_SENDER: the actuators may be following two senders; the
  torque is kept, as zero would leave them to the other one alone).
* SAFE: no rung left, the gate had to zero a non-finite torque, an input it
  believes is non-finite, a late command, or the CAN controller is bus-off (until
  it is back): torque ramps to zero (linearly, in ``ramp_time`` <= 50 ms).
* FAULT: fewer than ``MIN_CORNERS`` corners left (see corner health below), or
  a corner lost with no calibration to re-allocate through (unless every lost
  corner awaits its drive's restart: SAFE until they are back): torque ramps to
  zero and stays there until the mode is requested OFF and then on again.

Corner health (``CornerMonitor``): a corner is lost when its Actuator_Health
reports OVERCURRENT or SENSOR (the drive has shut itself down), when it stops
answering (its measured torque frozen, to the DBC's 0.1 N m, in
``SILENT_FRAMES`` Actuator_Status frames in a row while another corner's
moved: a live current-based estimate always carries noise; a reading pinned at
the DBC's full scale is saturated, not frozen), or when its
measured torque lies more than ``DISAGREE_NM`` outside the envelope of the
commands of the last ``ENVELOPE_FRAMES`` frames (the measurement's latency)
for ``DISAGREE_S``, or sooner once its excess beyond ``DISAGREE_NM``
integrates to ``DISAGREE_IMPULSE`` (a stuck or open actuator, an inverter in
its fail-safe, none reported: a corner stuck against a reversed command is
up to ~500 N m off and found 80 ms after the first frame beyond the bound in
the 45 mph fishhook instead of 100 ms). Measured torque beyond the command in its own
direction (overshoot, bounded by the drive's current limit) is not
disagreement; all four disagreeing at once is a suspect measurement, not four
lost corners. Short of the envelope in the command's direction while still
giving at least ``DISAGREE_NM`` (or any shortfall while the drive reports
OVERTEMP) for ``DISAGREE_S`` is a derated corner, not a lost one: it stays in
with its limit at the most it gave meanwhile (``CornerMonitor.derated``, an
event, DEGRADED) and the allocation gives the others the rest; it is judged
against that limit from then on. A lost corner's command
goes to zero and the running law's roll and pitch moments are re-allocated to
the others (``control.allocation``): DEGRADED, ACTUATOR_FAULT, the corner on
Controller_Status.LostCorners and an event. It stays lost (or derated) until a
mode request re-arms it (a fault still there loses it again at once), except a
corner lost by its own OVERCURRENT/SENSOR report: a drive that tripped and
restarted clears its report, and once clear for ``REARM_CLEAR_S`` the corner is
back (an event), up to the ``latch_trips``-th such loss within ``latch_window``,
after which it stays lost (never flap). Were more corners lost than
``MIN_CORNERS`` allows, all by such reports, the state is SAFE (zero torque,
"awaiting their drives' restart") rather than FAULT, and the ladder comes back
through its recovery window when they return.
* STOPPING: the daemon's shutdown ramp-out (``runtime.daemon``), on the bus.

Deny by default: a watched message missing from the health report counts as
invalid. A received frame with a value outside its accept range (counted by the
receive state) raises INPUT_RANGE for that cycle; its values are never used, and
if such frames persist the message goes stale like a silent one. Every
transition, rung change, latch and refused mode request is an event with a
reason. Pure: time and health are passed in.

Numerics: the cycle's arithmetic (the health report read for the watched
messages -- validity, new range errors, the error totals --, rung choice,
streaks, trips, latches, state, ramp, the corners' plausibility; the
inputs-valid check) is ``safety_kernel``, over flat arrays that the classes
here allocate once, reading the health report in the receiver kernel's layout;
the wheel compiles it with Cython (the daemon's path). The classes plan where
the watched messages sit in a report once per report's names, hand a cycle's
inputs in with one call, and build events, their reasons and the dict/set
views (``CornerMonitor.lost``...) only when the kernel says something changed;
a cycle that changed nothing in its ``Decision`` returns the previous one.

``control.gate.gate`` is the last word on every torque command: non-finite ->
zero (and a fault), the supervisor's ramp scale, the per-corner limits and the
rate limit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum, IntFlag
from functools import cache
from typing import NamedTuple

import numpy as np

from . import safety_kernel as K, safety_layout as L
from .bus.receive import Health
from .compiled import compiled as compile_kernel
from .contract import contract
from .control.inputs import FIELDS
from .control.modes import ESTIMATOR, TABLE as MODE_TABLE
from .safety_layout import (DISAGREE_IMPULSE, DISAGREE_NM, DISAGREE_S, ENVELOPE_FRAMES,  # noqa: F401 (the rules'
                            FOREIGN_HOLD, MIN_CORNERS, REARM_CLEAR_S, SILENT_FRAMES)    # numbers, for callers)

_C = contract()
State = IntEnum("State", {name: value for value, name in enumerate(_C.states)})
State.__doc__ = "Supervisor states: the DBC's Controller_Status.State value table."
Fault = IntFlag("Fault", _C.fault_bits)
Fault.__doc__ = "Supervisor faults: the DBC's Controller_Status.Faults bits (``Decision.faults``)."
NO_FAULT = Fault(0)

# message -> fault name (the DBC's Faults table). A watched message that is
# invalid, or missing from the health report, raises its fault.
REQUIRED = {"IMU_Accel": "IMU_STALE", "IMU_Rate": "IMU_STALE", "IMU_Attitude": "ATTITUDE_STALE",
            "Ride_Height": "RIDE_HEIGHT_STALE"}
FEEDFORWARD_ONLY = {"Steering": "STEERING_STALE", "Driver_Pedals": "PEDALS_STALE"}
ACTUATOR_REPORTS = {"Actuator_Health": "ACTUATOR_HEALTH_STALE"}     # stale: the actuators' faults are unseen
ADVISORY = {"Actuator_Status": "ACTUATOR_STALE"}                     # measured torque: telemetry only
WATCHED = {**REQUIRED, **FEEDFORWARD_ONLY, **ACTUATOR_REPORTS, **ADVISORY}
ACTUATOR_FATAL = _C.actuator_mask("OVERCURRENT", "SENSOR")          # the corner is lost
ACTUATOR_DEGRADE = _C.actuator_mask("OVERTEMP", "CMD_TIMEOUT")       # derating, command timeout
DERATING = _C.actuator_mask("OVERTEMP")
TIMED_OUT = _C.actuator_mask("CMD_TIMEOUT")
CORNERS = _C.corners
MEAS_FULL_SCALE = _C.ranges["Actuator_Status"][f"MeasTorque{CORNERS[0]}"][1]   # [N m] a reading pinned here is
                          # saturated, not frozen (the plant's overshoot beyond its peak reads 300 N m)
DEGRADE_FAULTS = int(Fault.ACTUATOR_HEALTH_STALE | Fault.OVERRUN | Fault.CAN_ERROR_PASSIVE
                     | Fault.FOREIGN_SENDER)     # the mode is kept (a plain int: IntFlag arithmetic is slow)
MODES = _C.modes
REQUESTABLE = _C.requestable_modes       # the ladder's own rungs (VIRTUAL_ARB) are not requested, entered

NEEDS = {m.name: m.needs for m in MODE_TABLE.values()}      # what each rung needs (control.modes)
LADDER = {m.name: m.ladder for m in MODE_TABLE.values() if m.ladder}
LATE = "LATE_COMMAND"                    # the loop-timing trip cause (and its fault's name)
TIMING_SAFE_RUNGS = ("VIRTUAL_ARB",)     # what a latched late-command cause leaves
CAN_PASSIVE, CAN_BUS_OFF = "error-passive", "bus-off"     # palsctl.bus.canerror states
# the kernel's cause bits: the watched messages in order, the estimator, a late command
CAUSES = (*WATCHED, ESTIMATOR, LATE)
INPUT_MESSAGES = tuple(s.message for s in _C.inputs)     # each input's message, the input vector's order
if (len(CAUSES) != L.N_CAUSES or CAUSES.index(ESTIMATOR) != L.B_ESTIMATOR or CAUSES.index(LATE) != L.B_LATE
        or len(WATCHED) != L.N_WATCHED or len(MODES) != L.N_RUNGS or max(_C.fault_bits.values()) >= 1 << 32
        or tuple(s.field for s in _C.inputs) != FIELDS or len(FIELDS) != L.N_INPUTS):
    raise ImportError("palsctl.safety_kernel's layout does not match the contract's messages, modes, faults "
                      "or inputs")
CAN_FLAGS = {CAN_PASSIVE: L.IN_CAN_PASSIVE, CAN_BUS_OFF: L.IN_CAN_BUS_OFF}   # the kernel's IN_* bits


def fault_names(faults: int) -> list[str]:
    """The names of the bits of ``faults``, sorted (events, the status record)."""
    return sorted(_C.fault_names(faults))


def _causes(mask: int) -> set:
    """The cause names of the kernel's cause bits ``mask``."""
    return {c for k, c in enumerate(CAUSES) if mask >> k & 1}


def _mask(causes) -> int:
    """The kernel's cause bits of the names ``causes`` (needs that are no cause, never lost, left out)."""
    return sum(1 << CAUSES.index(c) for c in causes if c in CAUSES)


@dataclass(frozen=True)
class Event:
    t: float
    level: str          # "info", "warning", "error"
    message: str
    kind: str = "transition"     # what the journal rate-limits by: "transition", "mode", "mode_rejected", "latch"


class Decision(NamedTuple):           # the cycle's (the previous one itself when nothing in it changed)
    state: State
    mode: str           # the rung that runs this cycle (the requested mode or a lower one)
    scale: float        # 0..1 applied to the controller's torques
    faults: Fault       # this cycle's faults (the DBC's bits)
    events: tuple


class _Slot:
    """An attribute kept in one of the kernel's arrays (the object's ``array``
    attribute, at ``index``), read as ``kind``."""

    def __init__(self, array: str, index: int, kind=float):
        self.array, self.index, self.kind = array, index, kind

    def __get__(self, obj, owner=None):
        return self if obj is None else self.kind(getattr(obj, self.array)[self.index])

    def __set__(self, obj, value) -> None:
        getattr(obj, self.array)[self.index] = value


@cache
def numba_kernel():
    """safety_kernel's functions compiled by numba, with a ``Bound`` over them:
    what the batch simulator runs where the Cython extension is not built
    (``compiled=True``); None where it is built or numba is not installed."""
    cycle = compile_kernel(K.cycle, (K.recent, K.corners, K.report, K.supervise))
    if cycle is K.cycle:
        return None
    corners, note = compile_kernel(K.corners, (K.recent,)), compile_kernel(K.note_command)
    valid = compile_kernel(K.inputs_valid)

    class Bound(K.Bound):
        def cycle(self, t, dt, foreign, overruns, act, flags):
            return cycle(self.si, self.sf, self.ci, self.cf, self.hv, t, dt, foreign, overruns, act, flags)

        def check_inputs(self):
            return valid(self.si, self.iv, self.hv)

        def corners(self, t, reports, measured_new):
            return corners(self.ci, self.cf, t, reports, measured_new)

        def note_command(self, t0, t1, t2, t3):
            note(self.ci, self.cf, t0, t1, t2, t3)

    return type("numba_safety_kernel", (), {"Bound": Bound})


class CornerMonitor:
    """Which corners are lost and why (the module doc's corner health). Pure:
    the control step passes the per-corner reports and notes every command.
    ``lost`` (corner index -> reason), ``derated`` (corner index -> the torque
    [N m] it still gives), ``kept`` (lost for good: no return without a mode
    request), ``silent`` (lost corners that stopped answering: torque unknown)
    and ``mask`` are views of the kernel's arrays, rebuilt when it reports a
    change; change them through ``lose`` and ``rearm`` only."""

    rearm_losses = _Slot("_ci", L.C_REARM_LOSSES, int)    # a corner's report losses within rearm_window keeping
    rearm_window = _Slot("_cf", L.G_REARM_WINDOW)         # [s] it lost (the supervisor's latch_trips, window)

    def __init__(self, rearm_losses: int = 3, rearm_window: float = 10.0):
        self._ci, self._cf = K.corner_arrays()
        ci, cf = self._ci, self._cf
        ci[L.C_FATAL], ci[L.C_TIMED_OUT], ci[L.C_DERATING] = ACTUATOR_FATAL, TIMED_OUT, DERATING
        cf[L.G_FULL_SCALE] = MEAS_FULL_SCALE
        self.rearm_losses, self.rearm_window = rearm_losses, rearm_window
        self.lost: dict = {}
        self.derated: dict = {}
        self.kept: set = set()
        self.silent: set = set()
        self.mask = 0                    # LostCorners bit field: bit i for corner i of the contract's order
        self.bind(K)

    def bind(self, kernel) -> None:
        """Run on ``kernel``'s Bound (a module like safety_kernel: the tests' interpreted one)."""
        self._k = kernel.Bound(None, None, self._ci, self._cf, None, None)
        self._note = self._k.note_command

    @property
    def returnable(self) -> bool:
        """Every lost corner was lost by its own report and may come back when its drive restarts."""
        ci = self._ci
        return not ci[L.C_LOST] & ~ci[L.C_BY_REPORT] & 15 and not ci[L.C_LOST] & ci[L.C_KEPT]

    def disagreeing(self, i: int) -> bool:
        """Corner i's measured torque lies beyond DISAGREE_NM outside its command envelope (timed)."""
        return not math.isnan(self._cf[L.G_SINCE + i])

    def note_command(self, torque) -> None:
        t0, t1, t2, t3 = torque
        self._note(t0, t1, t2, t3)

    def lose(self, i: int, reason: str) -> None:
        """Corner i lost for ``reason`` from outside the monitor (the study's oracles)."""
        self._ci[L.C_LOST] |= 1 << i
        self.lost[i] = reason
        self.mask |= 1 << i

    def rearm(self) -> None:
        K.rearm_corners(self._ci, self._cf)
        self.lost = {}
        self.derated = {}
        self.kept = set()
        self.silent = set()
        self.mask = 0

    def lost_torques(self, measured) -> list:
        """What the lost corners give whatever we command [N m] x4 (zero elsewhere):
        their measured torque (a stuck one's frozen torque, a short circuit's
        braking), zero for a silent one (unknown) or without a valid measurement."""
        have = [0.0] * 4
        if measured is not None:
            for i in self.lost:
                if i not in self.silent and math.isfinite(measured[i]):
                    have[i] = measured[i]
        return have

    def limits(self, limits) -> tuple:
        """The per-corner torque limits [N m] with each derated corner's at what it still gives."""
        return tuple(min(lim, self.derated.get(i, lim)) for i, lim in enumerate(limits))

    def inputs(self, faults, measured) -> None:
        """A cycle's per-corner reports (Actuator_Health bits; None: not valid) and
        measured torques [N m] (None: not valid) into the kernel's arrays."""
        f0, f1, f2, f3 = faults if faults is not None else (0, 0, 0, 0)
        m0, m1, m2, m3 = measured if measured is not None else (0.0, 0.0, 0.0, 0.0)
        self._k.inputs(f0, f1, f2, f3, m0, m1, m2, m3)

    def update(self, t: float, faults, measured, measured_new: bool) -> list:
        """``faults``: the four corners' Actuator_Health bits (None: report not
        valid); ``measured``: the four measured torques [N m] (None: not valid);
        ``measured_new``: a new Actuator_Status frame arrived. Returns events."""
        new = measured is not None and measured_new
        if faults is not None or new:
            self.inputs(faults, measured)
        return self.events(t) if self._k.corners(t, faults is not None, new) else []

    def events(self, t: float) -> list:
        """The events of the kernel's last cycle (``ci[C_EV:]``), in the order
        the checks ran (reports, then silence, then disagreement, corner by
        corner), the views updated."""
        ci, cf = self._ci, self._cf
        codes = [int(ci[L.C_EV + i]) for i in range(4)]
        events = []
        for phase in ((L.CE_REPORTED, L.CE_KEPT, L.CE_BACK), (L.CE_SILENT,), (L.CE_DERATED, L.CE_DISAGREE)):
            for i in range(4):
                code = codes[i]
                if code not in phase:
                    continue
                if code == L.CE_BACK:
                    self.lost.pop(i, None)
                    self.silent.discard(i)
                    events.append(Event(t, "info", f"corner {CORNERS[i]} back: its report clear for "
                                                   f"{1000 * float(cf[L.G_EV_FOR + i]):.0f} ms (the drive "
                                                   "restarted); the four-corner law again", "corner"))
                    continue
                if code in (L.CE_REPORTED, L.CE_KEPT):
                    bits = int(ci[L.C_FAULTS + i])
                    names = "/".join(n for n, b in _C.actuator_fault_bits.items() if bits & b & ACTUATOR_FATAL)
                    n = int(ci[L.C_LOSSES + i])
                    if code == L.CE_KEPT:
                        self.kept.add(i)
                        reason = (f"{names} reported, {n} times in {self.rearm_window:g} s: "
                                  "kept out until a mode request")
                    else:
                        reason = (f"{names} reported (loss {n} of {self.rearm_losses} in "
                                  f"{self.rearm_window:g} s before it is kept out)")
                elif code == L.CE_SILENT:
                    self.silent.add(i)
                    reason = (f"stopped answering: measured torque frozen at {float(cf[L.G_MEAS + i]):.1f} N m "
                              f"for {int(ci[L.C_FROZEN + i])} frames")
                else:
                    reason = (f"measured {float(cf[L.G_MEAS + i]):.0f} N m against commands "
                              f"{float(cf[L.G_EV_LO + i]):.0f}..{float(cf[L.G_EV_HI + i]):.0f} N m for "
                              f"{1000 * float(cf[L.G_EV_FOR + i]):.0f} ms ({float(cf[L.G_EV_EXCESS + i]):.1f} "
                              f"N m s beyond {DISAGREE_NM:g} N m)")
                    if code == L.CE_DERATED:
                        self.derated[i] = float(cf[L.G_DERATED + i])
                        events.append(Event(t, "warning", f"corner {CORNERS[i]} derated to {self.derated[i]:.0f} "
                                                          f"N m: {reason}; the others take the rest", "corner"))
                        continue
                self.lost[i] = reason
                events.append(Event(t, "error", f"corner {CORNERS[i]} lost: {reason}; the others run the "
                                                "re-allocated law", "corner"))
        self.mask = sum(1 << i for i in self.lost)
        return events


class Supervisor:
    """Built from the configuration (``from_config``: one set of defaults, the
    configuration's); the attributes say what each number is."""

    ramp_time = _Slot("_sf", L.F_RAMP)                   # [s] full torque to zero (safety.ramp_time_s)
    recovery_cycles = _Slot("_si", L.I_RECOVERY, int)    # healthy cycles before a rung returns
    overrun_limit_per_s = _Slot("_si", L.I_OVERRUN_LIMIT, int)
    command_deadline = _Slot("_sf", L.F_DEADLINE)        # [s] a cycle this long after the previous one is late
    latch_window = _Slot("_sf", L.F_LATCH_WINDOW)        # [s]
    calibrated = _Slot("_si", L.I_CALIBRATED, bool)      # a valid calibration: the feedforward modes, the
                                                         # virtual bar's facts and a lost corner's re-allocation

    def __init__(self, ramp_time: float, recovery_cycles: int, overrun_limit_per_s: int, command_deadline: float,
                 latch_trips: int, latch_window: float, requested: str = "OFF", calibrated: bool = True,
                 corners: CornerMonitor | None = None, compiled: bool = False):
        """``compiled``: the batch simulator's request for speed: numba's
        compilation of the kernel where its Cython extension is not built (the
        extension, where built, runs always)."""
        self._si, self._sf = K.supervisor_arrays()
        self._sv = memoryview(self._sf)          # its scalars as Python floats, cheaply
        si = self._si
        self.ramp_time, self.recovery_cycles, self.overrun_limit_per_s = ramp_time, recovery_cycles, overrun_limit_per_s
        self.command_deadline, self.latch_trips, self.latch_window = command_deadline, latch_trips, latch_window
        self.calibrated = calibrated
        si[L.I_REQUESTED] = MODES.index(requested)
        si[[L.I_ST_INIT, L.I_ST_ACTIVE, L.I_ST_DEGRADED, L.I_ST_SAFE, L.I_ST_FAULT]] = (
            State.INIT, State.ACTIVE, State.DEGRADED, State.SAFE, State.FAULT)
        si[L.I_STATE], si[L.I_OFF] = State.INIT, MODES.index("OFF")
        for k, name in enumerate(("INPUT_RANGE", "CRC_ERROR", "COUNTER_ERROR", "FOREIGN_SENDER", "OVERRUN",
                                  "ESTIMATOR", "ACTUATOR_FAULT", "TORQUE_INVALID", "CALIBRATION_INVALID",
                                  "CAN_BUS_OFF", "CAN_ERROR_PASSIVE", "LATE_COMMAND", "LATCHED", None,
                                  "MODE_REJECTED")):
            if name is None:             # K_DEGRADE: below
                continue
            si[L.I_F + k] = Fault[name]
        si[L.I_F + L.K_DEGRADE] = DEGRADE_FAULTS
        si[L.I_ACT_FATAL], si[L.I_ACT_DEGRADE] = ACTUATOR_FATAL, ACTUATOR_DEGRADE
        for r, mode in enumerate(MODES):
            si[L.I_NEEDS + r] = _mask(NEEDS[mode])
            si[L.I_RUNG_CAL + r] = MODE_TABLE[mode].calibration
            si[L.I_TIMING_SAFE + r] = mode in TIMING_SAFE_RUNGS
            ladder = [MODES.index(x) for x in LADDER.get(mode, ())]
            si[L.I_LADDER + L.N_RUNGS * r:L.I_LADDER + L.N_RUNGS * (r + 1)] = ladder + [-1] * (L.N_RUNGS - len(ladder))
        self.corners = corners if corners is not None else CornerMonitor()
        self.corners.rearm_losses, self.corners.rearm_window = latch_trips, latch_window
        self._watch_names: tuple | None = None           # the report's names that watch planned for
        self._plans: dict = {}                           # names -> the kernel's plan of their report
        self._hv = np.zeros(L.H_FLAGS + L.HM_N * len(WATCHED), np.int64)   # the kernel's copy of the report
        self._iv = np.zeros(L.N_INPUTS)                  # the inputs ``inputs_valid`` checks
        self._rejected = False                           # a mode request was refused since the last step
        self._pending: list = []
        self._faults: dict = {}                       # faults -> Fault (IntFlag construction is slow)
        self._decision: Decision | None = None        # the last cycle's, when it had no event (reused unchanged)
        self.bind(numba_kernel() or K if compiled else K)
        self._refresh()

    def bind(self, kernel) -> None:
        """Run on ``kernel``'s Bound (a module like safety_kernel: the tests' interpreted one)."""
        self.corners.bind(kernel)
        self._kernel = kernel
        self._k = kernel.Bound(self._si, self._sf, self.corners._ci, self.corners._cf, self._hv, self._iv)
        self._step, self._valid_inputs = self._k.step, self._k.valid_inputs

    @classmethod
    def from_config(cls, safety, period: float, calibrated: bool, requested: str = "OFF",
                    compiled: bool = False) -> Supervisor:
        """From ``safety`` (``palsctl.config.SafetyConfig``) and the loop's
        ``period`` [s]: the late-command deadline is the actuators' command
        timeout less one period."""
        return cls(ramp_time=safety.ramp_time_s, recovery_cycles=safety.recovery_cycles,
                   overrun_limit_per_s=safety.overrun_limit_per_s,
                   command_deadline=safety.command_timeout_s - period, latch_trips=safety.latch_trips,
                   latch_window=safety.latch_window_s, requested=requested, calibrated=calibrated,
                   compiled=compiled)

    # --- views of the kernel's state ------------------------------------------------
    @property
    def latch_trips(self) -> int:
        """Trips of one cause within ``latch_window`` that latch it out."""
        return int(self._si[L.I_LATCH_TRIPS])

    @latch_trips.setter
    def latch_trips(self, n: int) -> None:
        if not 1 <= n <= L.TIMES:
            raise ValueError(f"latch_trips {n} outside 1..{L.TIMES}")
        self._si[L.I_LATCH_TRIPS] = n

    @property
    def state(self) -> State:
        return self._state

    @property
    def rung(self) -> str | None:
        """The rung running (None: none, zero torque)."""
        return self._rung

    @property
    def requested(self) -> str:
        return MODES[self._si[L.I_REQUESTED]]

    @property
    def scale(self) -> float:
        return self._sv[L.F_SCALE]

    @property
    def latched(self) -> dict:
        """cause -> time [s] it latched."""
        mask = int(self._si[L.I_LATCHED])
        return {c: float(self._sf[L.F_LATCH_T + k]) for k, c in enumerate(CAUSES) if mask >> k & 1}

    def _refresh(self) -> None:
        """The cached state, rung and mode after the kernel (or a mode request) changed them."""
        si = self._si
        self._state = State(int(si[L.I_STATE]))
        self._rung = None if si[L.I_RUNG] < 0 else MODES[int(si[L.I_RUNG])]
        running = self._state in (State.ACTIVE, State.DEGRADED)
        self._mode = self._rung if running else ("OFF" if self._state == State.FAULT else self.requested)
        self._decision = None

    # --- mode requests ------------------------------------------------------------
    def request_mode(self, mode: str, t: float, source: str = "config") -> bool:
        """Check a mode request against the allowed transitions. An accepted one
        re-arms every latch."""
        if mode not in REQUESTABLE:
            return self._reject(t, f"mode request {mode!r} from {source} rejected: unknown mode "
                                   f"(known: {', '.join(REQUESTABLE)})")
        if MODE_TABLE[mode].calibration and not self.calibrated:
            return self._reject(t, f"mode request {mode} from {source} rejected: "
                                   "no valid calibration (PID and OFF are available)")
        if self._state == State.FAULT and mode != "OFF":
            return self._reject(t, f"mode request {mode} from {source} rejected: in FAULT, request OFF first")
        if self._si[L.I_LATCHED]:
            self._pending.append(Event(t, "info", f"latch re-armed by a mode request from {source}: "
                                                  + ", ".join(sorted(self.latched)), "latch"))
            self._si[L.I_LATCHED] = 0
            self._si[L.I_TRIPS:L.I_TRIPS + L.N_CAUSES] = 0
        if self.corners.lost or self.corners.derated:
            self._pending.append(Event(t, "info", f"lost and derated corners re-armed by a mode request from "
                                                  f"{source}: " + ", ".join(
                                                      CORNERS[i] for i in sorted({*self.corners.lost,
                                                                                  *self.corners.derated})),
                                       "corner"))
            self.corners.rearm()
        if mode == self.requested and self._state != State.FAULT:
            return True
        self._pending.append(Event(t, "info", f"mode {self.requested} -> {mode} (requested by {source})", "mode"))
        if self._state == State.FAULT and mode == "OFF":
            self._to(State.INIT, t, "fault acknowledged by an OFF request")
            self._si[L.I_RUNG] = -1
        self._si[L.I_REQUESTED] = MODES.index(mode)
        self._refresh()
        return True

    def _reject(self, t: float, message: str) -> bool:
        self._pending.append(Event(t, "warning", message, "mode_rejected"))
        self._rejected = True
        return False

    # --- the cycle --------------------------------------------------------------
    def watch(self, names: tuple) -> None:
        """Plan the kernel's reading of a health report of ``names`` (the
        receiver's names, the same tuple every cycle: planned once; a plan kept
        per names for hand-built reports): each watched message's row in it,
        its fault bit, the fault and cause bits of those missing from it, and
        each input's message row. ``step`` plans for its Health's names; a
        caller that runs ``safety_kernel.cycle`` on the receiver's own arrays
        plans for the receiver's ``expected`` once."""
        plan = self._plans.get(names)
        if plan is None:
            index = {n: i for i, n in enumerate(names)}
            rows = [index.get(name, -1) for name in WATCHED]
            bits = [int(Fault[fault]) for fault in WATCHED.values()]
            missing = lost = 0
            for k, (i, bit) in enumerate(zip(rows, bits)):
                if i < 0:
                    missing |= bit
                    lost |= 1 << k
            plan = self._plans[names] = np.array(
                [*rows, *bits, missing, lost, *(index.get(m, -1) for m in INPUT_MESSAGES)], np.int64)
            if L.H_FLAGS + L.HM_N * len(names) > len(self._hv):
                self._hv = np.zeros(L.H_FLAGS + L.HM_N * len(names), np.int64)
                self.bind(self._kernel)
        self._si[L.I_PLAN:L.I_PLAN_END] = plan
        self._si[L.I_FRESH] = 1
        self._watch_names = names

    def inputs_valid(self, m, health: Health) -> bool:
        """Every input in ``m`` (the cycle's ControllerInputs, or any sequence in
        FIELDS' order) of a message valid in ``health`` is finite (the kernel's
        ``inputs_valid``; the fused cycle runs it on the receiver's arrays)."""
        if health.names is not self._watch_names:
            self.watch(health.names)
        return bool(self._valid_inputs(health._summary, m))

    def step(self, t: float, dt: float, health: Health, inputs_valid: bool,
             actuator_faults: int = 0, overruns_last_s: int = 0, estimator_ok: bool = True,
             torque_valid: bool = True, can_state: str = "error-active", foreign_frames: int = 0,
             corner_faults=None, measured=None, measured_new: bool = False) -> Decision:
        """One cycle. ``dt``: time since the previous cycle [s] (a late command if
        beyond ``command_deadline``); ``inputs_valid``: every input of a valid
        message was finite; ``torque_valid``: the gate passed the last proposal
        without zeroing a non-finite value; ``can_state``: the CAN controller's
        fault confinement (``palsctl.bus.canerror``); ``foreign_frames``: frames
        with our own IDs that we did not send, so far (``BusPort.foreign``);
        ``corner_faults``, ``measured``, ``measured_new``: the corner health
        inputs (``CornerMonitor.update``; ``actuator_faults`` is their OR).
        The kernel reads the report (``safety_kernel.cycle``): the watched
        messages' validity and range errors, the error totals. Returns the last
        cycle's Decision itself when nothing in it changed."""
        self.plan(health.names)
        flags = CAN_FLAGS.get(can_state, 0) | self.rejected_flag()
        r = self._step(health._summary, t, dt, foreign_frames, overruns_last_s, actuator_faults, inputs_valid,
                       estimator_ok, torque_valid, flags, corner_faults, measured if measured_new else None)
        return self.decide(r, t, inputs_valid, foreign_frames)

    def rejected_flag(self) -> int:
        """The kernel's IN_REJECTED bit if a mode request was refused since the
        last cycle (taken: the next cycle's is 0 again)."""
        if not self._rejected:
            return 0
        self._rejected = False
        return L.IN_REJECTED

    def plan(self, names: tuple) -> None:
        """Plan the kernel's reading of health reports of ``names`` (a receiver's
        ``expected``: the same tuple every cycle), unless planned already."""
        if names is not self._watch_names:
            self.watch(names)

    def decide(self, r: int, t: float, inputs_valid: bool, foreign_frames: int) -> Decision:
        """The Decision of a kernel cycle's answer ``r`` (``safety_kernel.cycle``:
        fault bits, EV_* bits above bit 32): the events built in Python when it
        says so; the last Decision itself when nothing in it changed."""
        ev = r >> 32
        if not ev and self._decision is not None and not self._pending:
            return self._decision
        faults = int(r & L.LOW32)
        events = self._events(ev, t, faults, inputs_valid, foreign_frames) if ev & L.EV_EVENTS or self._pending \
            else ()
        fault = self._faults.get(faults)
        if fault is None:
            fault = self._faults[faults] = Fault(faults)
        d = Decision(self._state, self._mode, self._sv[L.F_SCALE], fault, events)
        self._decision = None if events else d
        return d

    def _events(self, ev: int, t: float, faults: int, inputs_valid: bool, foreign_frames: int) -> tuple:
        """The cycle's events, in the order the old checks ran, from what the kernel changed (``ev``)."""
        si, pending = self._si, self._pending
        if ev & L.EV_FOREIGN:
            pending.append(Event(t, "error", f"foreign sender of our IDs: {foreign_frames} frames so far "
                                             "that this controller did not send", "foreign_sender"))
        if ev & L.EV_CORNER:
            pending.extend(self.corners.events(t))
        if ev & L.EV_LATCH:
            new = int(si[L.I_NEW_LATCHED])
            for cause in sorted(_causes(new)):
                n = int(si[L.I_TRIPS + CAUSES.index(cause)])
                pending.append(Event(t, "warning", f"latched out: {cause} tripped {n} times in "
                                                   f"{self.latch_window:g} s; a mode request re-arms it", "latch"))
        if ev & L.EV_CHANGED:
            self._refresh()
        if ev & L.EV_RUNG:
            old, best = MODES[si[L.I_PREV_RUNG]], self._rung
            if si[L.I_WORSE]:
                why = f": {', '.join(sorted(NEEDS[old] & _causes(int(si[L.I_OUT]))))} lost"
            else:
                why = f": {int(si[L.I_STREAK + MODES.index(best)])} healthy cycles"
            pending.append(Event(t, "warning" if si[L.I_WORSE] else "info", f"rung {old} -> {best}{why}",
                                 "transition"))
        if ev & L.EV_STATE:
            state = self._state
            if state == State.FAULT:
                reason = ("corners lost: " + "; ".join(f"{CORNERS[i]} {r}" for i, r in sorted(self.corners.lost.items()))
                          + ("" if self.calibrated else " (no calibration to re-allocate through)"))
            elif state == State.SAFE:
                why = (fault_names(faults & ~Fault.LATCHED) + ([] if inputs_valid else ["non-finite input"])
                       + ([f"corners {', '.join(CORNERS[i] for i in sorted(self.corners.lost))} awaiting "
                           "their drives' restart"] if si[L.I_AWAITING] else []))
                reason = "no rung left: " + ", ".join(why)
            else:
                reason = self._why(faults, state)
            self._event_to(State(si[L.I_PREV_STATE]), state, t, reason)
        events, self._pending = tuple(pending), []
        return events

    def _why(self, faults: int, target: State) -> str:
        if target == State.ACTIVE:
            return f"{self.rung} running"
        if self.rung != self.requested:
            return f"{self.rung} instead of {self.requested}: " + ", ".join(fault_names(faults)) if faults else self.rung
        if self.corners.lost:
            return f"{self.rung} on corners " + ", ".join(CORNERS[i] for i in range(4) if i not in self.corners.lost)
        return ", ".join(fault_names(faults & DEGRADE_FAULTS)) or "actuator derating/timeout"

    def _event_to(self, old: State, state: State, t: float, reason: str) -> None:
        level = "error" if state in (State.SAFE, State.FAULT) else "info"
        self._pending.append(Event(t, level, f"state {old.name} -> {state.name}: {reason}"))

    def _to(self, state: State, t: float, reason: str) -> None:
        """A state change from Python (a mode request), with its event."""
        if state != self._state:
            self._event_to(self._state, state, t, reason)
            self._si[L.I_STATE] = state
            self._refresh()
