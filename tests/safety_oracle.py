"""The safety supervisor as it was before its arithmetic became a kernel
(palsctl.safety_kernel): the object code of palsctl/safety.py at commit f03e0ce,
kept in the tests as the oracle that tests/test_safety_kernel.py holds the
kernel-backed palsctl.safety to (decisions, events and corner views, cycle by
cycle). Not used by palsctl. The module doc there says what each rule means."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import IntEnum, IntFlag
from typing import NamedTuple

from palsctl.bus.receive import Health
from palsctl.contract import contract
from palsctl.control.modes import ESTIMATOR, TABLE as MODE_TABLE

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
# Corner health (see the module doc). Healthy tracking on the plant (PMSM, sensors on): the measured
# torque within 1.3 N m of the 20 ms command envelope in the 45 mph fishhook and the ISO step steer;
# in the 55 mph fishhook, with wheel lift, up to 72 N m against the command's direction for < 50 ms
# (and overshoot to 455 N m, the plant's unbounded-torque defect of the physical-actuator issue).
DISAGREE_NM = 50.0        # [N m] outside the command envelope: far above noise (0.3 N m) and lag
DISAGREE_S = 0.1          # [s] for this long: ten Actuator_Status frames, twice the wheel-lift transients
DISAGREE_IMPULSE = 25.0   # [N m s] or sooner, once the excess beyond DISAGREE_NM integrates to this (a corner
                          # stuck against a reversing command: 80 ms after the first frame beyond the bound in the
                          # 45 mph fishhook, the excess growing as the command leaves). Measured (the fault table's
                          # fishhooks): the healthy car's largest 1.7 N m s; a healthy drive beside a stuck one, the
                          # rocker driven past what it can follow, up to 16.8 N m s (measured with DISAGREE_IMPULSE off)
ENVELOPE_FRAMES = 10      # the commands of the last 20 ms: Actuator_Status's 10 ms period and the drive's lag
SILENT_FRAMES = 10        # Actuator_Status frames (100 ms) with a corner's value frozen: it stopped answering
MEAS_FULL_SCALE = _C.ranges["Actuator_Status"][f"MeasTorque{CORNERS[0]}"][1]   # [N m] a reading pinned here is
                          # saturated, not frozen (the plant's overshoot beyond its peak reads 300 N m)
MIN_CORNERS = 2           # fewer healthy corners than this: FAULT (one corner alone mostly heaves the body)
REARM_CLEAR_S = 0.3       # [s] a corner lost by its own OVERCURRENT/SENSOR report is back once its Actuator_Health
                          # has been clear this long: three 100 ms frames after the drive restarted (the DBC's
                          # FaultFL comment: the bit clears on the first frame after a restart with no new trip;
                          # the plant's drive restarts ~40 ms after a trip)
DEGRADE_FAULTS = int(Fault.ACTUATOR_HEALTH_STALE | Fault.OVERRUN | Fault.CAN_ERROR_PASSIVE
                     | Fault.FOREIGN_SENDER)     # the mode is kept (a plain int: IntFlag arithmetic is slow)
FOREIGN_HOLD = 1.0                       # [s] FOREIGN_SENDER stays this long after the last foreign frame
MODES = _C.modes
REQUESTABLE = _C.requestable_modes       # the ladder's own rungs (VIRTUAL_ARB) are not requested, entered

NEEDS = {m.name: m.needs for m in MODE_TABLE.values()}      # what each rung needs (control.modes)
LADDER = {m.name: m.ladder for m in MODE_TABLE.values() if m.ladder}
LATE = "LATE_COMMAND"                    # the loop-timing trip cause (and its fault's name)
_WATCHED_BITS = tuple((message, int(Fault[name])) for message, name in WATCHED.items())


def fault_names(faults: int) -> list[str]:
    """The names of the bits of ``faults``, sorted (events, the status record)."""
    return sorted(_C.fault_names(faults))
TIMING_SAFE_RUNGS = ("VIRTUAL_ARB",)     # what a latched late-command cause leaves
CAN_PASSIVE, CAN_BUS_OFF = "error-passive", "bus-off"     # palsctl.bus.canerror states


@dataclass(frozen=True)
class Event:
    t: float
    level: str          # "info", "warning", "error"
    message: str
    kind: str = "transition"     # what the journal rate-limits by: "transition", "mode", "mode_rejected", "latch"


class Decision(NamedTuple):           # one per cycle: a tuple is cheap to build
    state: State
    mode: str           # the rung that runs this cycle (the requested mode or a lower one)
    scale: float        # 0..1 applied to the controller's torques
    faults: Fault       # this cycle's faults (the DBC's bits)
    events: tuple


@dataclass
class CornerMonitor:
    """Which corners are lost and why (the module doc's corner health). Pure:
    the control step passes the per-corner reports and notes every command."""

    lost: dict = field(default_factory=dict)             # corner index -> reason
    derated: dict = field(default_factory=dict)          # corner index -> the torque [N m] it still gives
    _commands: list = field(default_factory=list)        # the last ENVELOPE_FRAMES gated commands
    _since: list = field(default_factory=lambda: [None] * 4)     # disagreement start per corner [s]
    _excess: list = field(default_factory=lambda: [0.0] * 4)     # its excess beyond DISAGREE_NM, integrated [N m s]
    _short: list = field(default_factory=lambda: [0.0] * 4)      # the most a short corner gave meanwhile [N m]
    _last_t: float | None = None                                 # time of the last judged Actuator_Status [s]
    _frozen: list = field(default_factory=lambda: [0] * 4)       # frames in a row with the value unchanged
    _last_meas: tuple | None = None
    rearm_losses: int = 3                # a corner's report losses within rearm_window keeping it lost (the
    rearm_window: float = 10.0           # [s] supervisor's latch_trips / latch_window_s, set by the Supervisor)
    kept: set = field(default_factory=set)               # corners lost for good: no return without a mode request
    silent: set = field(default_factory=set)             # lost corners that stopped answering: torque unknown
    _by_report: dict = field(default_factory=dict)       # corner -> time [s] its report went clear (None: not yet)
    _losses: dict = field(default_factory=dict)          # corner -> times [s] it was lost by its report

    @property
    def returnable(self) -> bool:
        """Every lost corner was lost by its own report and may come back when its drive restarts."""
        return all(i in self._by_report and i not in self.kept for i in self.lost)

    @property
    def mask(self) -> int:
        """LostCorners bit field: bit i for corner i of the contract's order."""
        return sum(1 << i for i in self.lost)

    def note_command(self, torque) -> None:
        self._commands.append(tuple(torque))
        del self._commands[:-ENVELOPE_FRAMES]

    def rearm(self) -> None:
        self.lost = {}
        self.derated = {}
        self.kept = set()
        self.silent = set()
        self._by_report = {}
        self._losses = {}
        self._since = [None] * 4
        self._excess = [0.0] * 4
        self._short = [0.0] * 4
        self._frozen = [0] * 4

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

    def update(self, t: float, faults, measured, measured_new: bool) -> list:
        """``faults``: the four corners' Actuator_Health bits (None: report not
        valid); ``measured``: the four measured torques [N m] (None: not valid);
        ``measured_new``: a new Actuator_Status frame arrived. Returns events."""
        events = []
        if faults is not None:
            for i, bits in enumerate(faults):
                if bits & ACTUATOR_FATAL:
                    if i not in self.lost:
                        events.append(self._lose_reported(t, i, bits))
                    elif i in self._by_report:
                        self._by_report[i] = None
                elif i in self._by_report and i not in self.kept:
                    events.extend(self._clear(t, i))
        if measured is None or not measured_new or not self._commands:
            return events
        prev, self._last_meas = self._last_meas, tuple(measured)
        if prev is not None:
            self._frozen = [f + 1 if m == p and abs(m) < MEAS_FULL_SCALE - 0.05 else 0
                            for f, m, p in zip(self._frozen, measured, prev)]
            if min(self._frozen) < SILENT_FRAMES:
                for i in range(4):
                    if self._frozen[i] >= SILENT_FRAMES and i not in self.lost:
                        self.silent.add(i)
                        events.append(self._lose(t, i, f"stopped answering: measured torque frozen at "
                                                       f"{measured[i]:.1f} N m for {self._frozen[i]} frames"))
        frame, self._last_t = (t - self._last_t if self._last_t is not None else 0.0), t
        judged = [self._outside(i, measured[i], faults[i] if faults is not None else 0) for i in range(4)]
        if all(d > DISAGREE_NM for d, _ in judged):     # a suspect measurement, not four lost corners
            self._since = [None] * 4
            self._excess = [0.0] * 4
            return events
        for i, (d, short) in enumerate(judged):
            if d <= DISAGREE_NM:
                self._since[i], self._excess[i] = None, 0.0
                continue
            if self._since[i] is None:
                self._since[i], self._excess[i], self._short[i] = t, 0.0, 0.0
            else:
                self._excess[i] += (d - DISAGREE_NM) * frame
            if short:
                self._short[i] = max(self._short[i], abs(measured[i]))
            long_enough = t - self._since[i] >= DISAGREE_S
            if i in self.lost or not (long_enough or (self._excess[i] >= DISAGREE_IMPULSE and not short)):
                continue
            lo, hi = min(c[i] for c in self._commands), max(c[i] for c in self._commands)
            what = (f"measured {measured[i]:.0f} N m against commands {lo:.0f}..{hi:.0f} N m for "
                    f"{1000 * (t - self._since[i]):.0f} ms ({self._excess[i]:.1f} N m s beyond {DISAGREE_NM:g} N m)")
            if short:        # it still pushes our way, only less: it keeps its share at what it gives
                self.derated[i] = min(self.derated.get(i, math.inf), self._short[i])
                self._since[i], self._excess[i] = None, 0.0
                events.append(Event(t, "warning", f"corner {CORNERS[i]} derated to {self.derated[i]:.0f} N m: "
                                                  f"{what}; the others take the rest", "corner"))
            else:
                events.append(self._lose(t, i, what))
        return events

    def _outside(self, i: int, meas: float, bits: int) -> tuple[float, bool]:
        """(how far [N m] corner i's measured torque lies outside its command
        envelope, overshoot in the command's direction not counted; whether it
        is a derated corner's shortfall: short of the envelope in the command's
        direction by at least ``DISAGREE_NM`` of torque given, or any shortfall
        while the drive reports OVERTEMP)."""
        if bits & TIMED_OUT:
            return 0.0, False
        cap = self.derated.get(i, math.inf)             # a derated corner is judged against what it gives
        cmds = [min(cap, max(-cap, c[i])) for c in self._commands]
        lo, hi = min(cmds), max(cmds)
        if lo <= meas <= hi:
            return 0.0, False
        if (lo >= 0.0 and meas > hi) or (hi <= 0.0 and meas < lo):
            return 0.0, False                            # overshoot in the command's direction
        given = meas if lo > 0.0 else -meas if hi < 0.0 else -1.0     # torque our way, short of the envelope
        short = given >= DISAGREE_NM or (given >= 0.0 and bool(bits & DERATING))
        return max(meas - hi, lo - meas), short

    def _lose_reported(self, t: float, i: int, bits: int) -> Event:
        """Corner i lost by its own OVERCURRENT/SENSOR report: back when the report
        has been clear for REARM_CLEAR_S, unless this is its ``rearm_losses``-th
        such loss within ``rearm_window`` (never flap: then it stays lost)."""
        names = "/".join(n for n, b in _C.actuator_fault_bits.items() if bits & b & ACTUATOR_FATAL)
        times = [x for x in self._losses.get(i, ()) if x > t - self.rearm_window] + [t]
        self._losses[i] = times
        self._by_report[i] = None
        if len(times) >= self.rearm_losses:
            self.kept.add(i)
            return self._lose(t, i, f"{names} reported, {len(times)} times in {self.rearm_window:g} s: "
                                    "kept out until a mode request")
        return self._lose(t, i, f"{names} reported (loss {len(times)} of {self.rearm_losses} in "
                                f"{self.rearm_window:g} s before it is kept out)")

    def _clear(self, t: float, i: int) -> list:
        """Corner i's report is clear at ``t``: back in once clear for REARM_CLEAR_S."""
        since = self._by_report[i]
        if since is None:
            self._by_report[i] = t
            return []
        if t - since < REARM_CLEAR_S:
            return []
        del self._by_report[i]
        self.lost.pop(i, None)
        self.silent.discard(i)
        self._since[i], self._excess[i], self._frozen[i] = None, 0.0, 0
        return [Event(t, "info", f"corner {CORNERS[i]} back: its report clear for {1000 * (t - since):.0f} ms "
                                 "(the drive restarted); the four-corner law again", "corner")]

    def _lose(self, t: float, i: int, reason: str) -> Event:
        self.lost[i] = reason
        return Event(t, "error", f"corner {CORNERS[i]} lost: {reason}; the others run the re-allocated law",
                     "corner")


@dataclass
class Supervisor:
    """Built from the configuration (``from_config``: one set of defaults, the
    configuration's); the fields say what each number is."""

    ramp_time: float                     # [s] full torque to zero (safety.ramp_time_s)
    recovery_cycles: int                 # healthy cycles before a rung returns
    overrun_limit_per_s: int
    command_deadline: float              # [s] a cycle this long after the previous one is a late command
    latch_trips: int
    latch_window: float                  # [s]
    requested: str = "OFF"
    calibrated: bool = True              # a valid calibration: the feedforward modes, the virtual bar's
                                         # facts and a lost corner's re-allocation
    corners: CornerMonitor = field(default_factory=CornerMonitor)
    state: State = State.INIT
    scale: float = 0.0
    rung: str | None = None              # the rung running (None: none, zero torque)
    latched: dict = field(default_factory=dict)          # cause -> time it latched
    _streak: dict = field(default_factory=dict)          # rung -> consecutive cycles it was available
    _trips: dict = field(default_factory=dict)           # cause -> recent trip times
    _last_crc: int = 0
    _last_counter: int = 0
    _last_range: dict = field(default_factory=dict)
    _last_foreign: int = 0
    _foreign_t: float = -math.inf        # time of the last foreign frame seen
    _rejected: bool = False              # a mode request was refused since the last step
    _pending: list = field(default_factory=list)

    def __post_init__(self):
        self.corners.rearm_losses, self.corners.rearm_window = self.latch_trips, self.latch_window

    @classmethod
    def from_config(cls, safety, period: float, calibrated: bool, requested: str = "OFF") -> Supervisor:
        """From ``safety`` (``palsctl.config.SafetyConfig``) and the loop's
        ``period`` [s]: the late-command deadline is the actuators' command
        timeout less one period."""
        return cls(ramp_time=safety.ramp_time_s, recovery_cycles=safety.recovery_cycles,
                   overrun_limit_per_s=safety.overrun_limit_per_s,
                   command_deadline=safety.command_timeout_s - period, latch_trips=safety.latch_trips,
                   latch_window=safety.latch_window_s, requested=requested, calibrated=calibrated)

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
        if self.state == State.FAULT and mode != "OFF":
            return self._reject(t, f"mode request {mode} from {source} rejected: in FAULT, request OFF first")
        if self.latched:
            self._pending.append(Event(t, "info", f"latch re-armed by a mode request from {source}: "
                                                  + ", ".join(sorted(self.latched)), "latch"))
            self.latched = {}
            self._trips = {}
        if self.corners.lost or self.corners.derated:
            self._pending.append(Event(t, "info", f"lost and derated corners re-armed by a mode request from "
                                                  f"{source}: " + ", ".join(
                                                      CORNERS[i] for i in sorted({*self.corners.lost,
                                                                                  *self.corners.derated})),
                                       "corner"))
            self.corners.rearm()
        if mode == self.requested and self.state != State.FAULT:
            return True
        self._pending.append(Event(t, "info", f"mode {self.requested} -> {mode} (requested by {source})", "mode"))
        if self.state == State.FAULT and mode == "OFF":
            self._to(State.INIT, t, "fault acknowledged by an OFF request")
            self.rung = None
        self.requested = mode
        return True

    def _reject(self, t: float, message: str) -> bool:
        self._pending.append(Event(t, "warning", message, "mode_rejected"))
        self._rejected = True
        return False

    # --- the cycle --------------------------------------------------------------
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
        inputs (``CornerMonitor.update``; ``actuator_faults`` is their OR)."""
        faults = 0                                # Fault bits (an int inside the cycle; a Fault out)
        lost = set()                              # rung needs that are not met this cycle
        messages = health.messages
        for name, fault in _WATCHED_BITS:
            m = messages.get(name)
            if m is None or not m.valid:
                faults |= fault
                lost.add(name)
            if m is not None:
                if m.range_errors > self._last_range.get(name, 0):
                    faults |= Fault.INPUT_RANGE
                self._last_range[name] = m.range_errors
        crc, counter = health.crc_errors, health.counter_errors
        if crc > self._last_crc:
            faults |= Fault.CRC_ERROR
        if counter > self._last_counter:
            faults |= Fault.COUNTER_ERROR
        self._last_crc, self._last_counter = crc, counter
        if foreign_frames > self._last_foreign:
            if t - self._foreign_t > FOREIGN_HOLD:
                self._pending.append(Event(t, "error", f"foreign sender of our IDs: {foreign_frames} frames so far "
                                                       "that this controller did not send", "foreign_sender"))
            self._foreign_t = t
        self._last_foreign = foreign_frames
        if t - self._foreign_t <= FOREIGN_HOLD:
            faults |= Fault.FOREIGN_SENDER
        if overruns_last_s > self.overrun_limit_per_s:
            faults |= Fault.OVERRUN
        if not estimator_ok:
            faults |= Fault.ESTIMATOR
            lost.add(ESTIMATOR)
        if corner_faults is None and actuator_faults & ACTUATOR_FATAL:
            corner_faults = (actuator_faults,) * 4        # no per-corner report: every corner has it
        self._pending.extend(self.corners.update(t, corner_faults, measured, measured_new))
        n_lost = len(self.corners.lost)
        if n_lost:
            faults |= Fault.ACTUATOR_FAULT
        fatal = n_lost > 4 - MIN_CORNERS or (n_lost and not self.calibrated)
        awaiting = fatal and self.corners.returnable      # zero torque until their drives restart, not FAULT
        fatal = fatal and not awaiting
        if not torque_valid:
            faults |= Fault.TORQUE_INVALID
        if not self.calibrated:
            faults |= Fault.CALIBRATION_INVALID
        if self._rejected:
            faults |= Fault.MODE_REJECTED
            self._rejected = False
        if not inputs_valid:
            faults |= Fault.INPUT_RANGE
        if can_state == CAN_BUS_OFF:
            faults |= Fault.CAN_BUS_OFF
        elif can_state == CAN_PASSIVE:
            faults |= Fault.CAN_ERROR_PASSIVE
        late = dt > self.command_deadline
        if late:
            faults |= Fault.LATE_COMMAND
            lost.add(LATE)
        # nothing runs: a torque the gate had to zero, a believed input non-finite, a bus we are not on
        nothing = not torque_valid or not inputs_valid or can_state == CAN_BUS_OFF or awaiting
        self._choose_rung(t, lost, nothing)
        if self.latched:
            faults |= Fault.LATCHED
        degrade = (bool(actuator_faults & ACTUATOR_DEGRADE) or bool(faults & DEGRADE_FAULTS) or n_lost
                   or bool(self.corners.derated))

        if fatal and self.state != State.FAULT:
            self._to(State.FAULT, t, "corners lost: " + "; ".join(f"{CORNERS[i]} {r}"
                                                                   for i, r in sorted(self.corners.lost.items()))
                     + ("" if self.calibrated else " (no calibration to re-allocate through)"))
        elif self.state == State.FAULT:
            pass
        elif self.rung is None:
            if self.state in (State.ACTIVE, State.DEGRADED):
                why = (fault_names(faults & ~Fault.LATCHED) + ([] if inputs_valid else ["non-finite input"])
                       + ([f"corners {', '.join(CORNERS[i] for i in sorted(self.corners.lost))} awaiting "
                           "their drives' restart"] if awaiting else []))
                self._to(State.SAFE, t, "no rung left: " + ", ".join(why))
        else:
            target = State.ACTIVE if self.rung == self.requested and not degrade else State.DEGRADED
            if self.state != target:
                self._to(target, t, self._why(faults, target))

        running = self.state in (State.ACTIVE, State.DEGRADED)
        mode = self.rung if running else ("OFF" if self.state == State.FAULT else self.requested)
        target_scale = 1.0 if running and mode != "OFF" else 0.0
        step = dt / self.ramp_time
        if self.scale < target_scale:
            self.scale = min(target_scale, self.scale + step)
        else:
            self.scale = max(target_scale, self.scale - step)
        events, self._pending = tuple(self._pending), []
        return Decision(self.state, mode, self.scale, Fault(faults), events)

    def _choose_rung(self, t: float, lost: set, nothing: bool) -> None:
        """The ladder: the best rung of the requested mode's whose needs are met
        (and not latched out); up only after ``recovery_cycles`` of health."""
        chain = LADDER[self.requested]
        if not self.calibrated:               # the rungs that need a calibration's facts (the virtual bar)
            chain = tuple(r for r in chain if not MODE_TABLE[r].calibration)
        if LATE in self.latched:              # late commands no longer drop it: the chain is what copes
            chain = tuple(r for r in chain if r in TIMING_SAFE_RUNGS or r == "OFF")
            lost.discard(LATE)
        out = lost | (set(self.latched) - {LATE})
        usable = {r for r in NEEDS if not nothing and LATE not in out and out.isdisjoint(NEEDS[r])}
        for r in NEEDS:                          # every rung's health, so a mode request finds it
            self._streak[r] = self._streak.get(r, 0) + 1 if r in usable else 0
        available = [r for r in chain if r in usable]
        cur = self.rung
        if cur is not None and cur not in chain:     # the requested mode changed: no trip
            cur = None
        elif cur is not None and cur not in available:
            causes = sorted((NEEDS[cur] | {LATE}) & out) if not nothing else []
            self._trip(t, causes)
            cur = None
        best = next((r for r in chain if r in available
                     and (r == cur or self._streak[r] >= self.recovery_cycles)), None)
        if best != self.rung and self.rung in chain and best is not None:
            level = "warning" if chain.index(best) > chain.index(self.rung) else "info"
            self._pending.append(Event(t, level, f"rung {self.rung} -> {best}"
                                       + (f": {', '.join(sorted(NEEDS[self.rung] & out))} lost" if level == "warning"
                                          else f": {self._streak[best]} healthy cycles"), "transition"))
        self.rung = best

    def _trip(self, t: float, causes) -> None:
        for cause in causes:
            times = [x for x in self._trips.get(cause, ()) if x > t - self.latch_window] + [t]
            self._trips[cause] = times
            if len(times) >= self.latch_trips and cause not in self.latched:
                self.latched[cause] = t
                self._pending.append(Event(t, "warning", f"latched out: {cause} tripped {len(times)} times in "
                                                         f"{self.latch_window:g} s; a mode request re-arms it",
                                           "latch"))

    def _why(self, faults: int, target: State) -> str:
        if target == State.ACTIVE:
            return f"{self.rung} running"
        if self.rung != self.requested:
            return f"{self.rung} instead of {self.requested}: " + ", ".join(fault_names(faults)) if faults else self.rung
        if self.corners.lost:
            return f"{self.rung} on corners " + ", ".join(CORNERS[i] for i in range(4) if i not in self.corners.lost)
        return ", ".join(fault_names(faults & DEGRADE_FAULTS)) or "actuator derating/timeout"

    def _to(self, state: State, t: float, reason: str) -> None:
        if state != self.state:
            level = "error" if state in (State.SAFE, State.FAULT) else "info"
            self._pending.append(Event(t, level, f"state {self.state.name} -> {state.name}: {reason}"))
            self.state = state

