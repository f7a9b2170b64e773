"""``ControlStep``: the controller's loop body, pure (the ros2_control read ->
update -> write shape without the read and the write).

receive states -> SI inputs -> estimator -> supervisor -> controller -> gate.

The supervisor picks the degradation ladder's rung (``palsctl.safety``); the
step runs that rung's law -- the mode's ``Controller`` or the virtual anti-roll
bar -- on the inputs it needs, and crossfades every rung change linearly over
``safety.ramp_time_s`` from the last command to the new law (the previous law's
share, e.g. the PID and feedforward after a lost IMU, is zero at the end), under
the gate's rate limit.

Every law (``control.controller.Law``) returns its unclamped intent for the
``dt`` the step computes once (the time since that law last ran, the nominal
period after a handover, at most five periods); the gate (``control.gate``)
alone saturates and slews, and its saturation flags go back to the PID's
anti-windup on the next cycle. The gate's rate limit is per frame: at most
``limits.rate_nm_per_s`` (on the virtual bar's rung its own
``control.virtual_arb_rate_nm_per_s``) times the nominal period from the last
command, whatever time passed (a stall of the loop never buys a bigger step).
After a gap longer than the actuators' command timeout
(``safety.command_timeout_s``) the actuators have fallen to their fail-safe and
apply zero (the DBC's Rocker_Torque_Cmd comment), so the gate starts from zero
and the torque ramps up from there.

``step(inputs)`` is pure in its signature: one ``StepInputs`` value carries the
cycle's time, its period, the decoded inputs and their health, the CAN
controller's state, the overruns and the mode requests; ``InputReader`` builds
it from the receive states that the I/O side feeds (frames on the daemon,
quantised values in the batch). Nothing here does I/O or reads a clock. The
daemon's loop (through ``node.ControlNode``) and the batch simulator (through
``batch.BatchController``) call the same step with the same configuration, so
a study's figure is the shipped daemon's figure.

Both call it as ``step.cycle(reader, t, dt, ...)``: a cycle is then the mode
requests handed to the supervisor (Python: they come before it) and one call
of the cycle kernel (``runtime.cycle_kernel``: the receive states' health and
input vector, the estimator, the supervisor, the law and the gate over the
same arrays; a lost or derated corner's re-allocation after it, in Python).
``read`` + ``step(inputs)`` -- the Python path -- runs where the kernel cannot
(an estimator or a supervisor it does not know: the tests' stand-ins) and is
the reference tests/test_cycle_kernel.py holds the kernel to, bit for bit; the
two share every array.

Everything after the supervisor -- the crossfade's start and progress, the
handover, the law's ``dt``, the running law over the input vector, the fade,
the gate and its saturation flags back to the PID -- is one call of
``control.law_kernel.step`` over the step's preallocated arrays (the laws'
parameters and state are a bank with a row per rung, which the ``Controller``
and ``VirtualAntiRollBar`` objects pack into). Python stays at its edge: a
lost or derated corner's re-allocation (``control.allocation``) runs between
the kernel's intent and its gate.

It returns the gated torque command, the supervisor's decision and the running
law's intent and parts (a ``LawView``: built from the kernel's arrays when read);
``records.StepRecords`` turns them into Controller_Status and telemetry.
"""

from __future__ import annotations

import math
from collections import deque
from functools import partial
from types import SimpleNamespace
from typing import NamedTuple

import numpy as np

from ..bus import rx_kernel
from ..bus.receive import Health, Receiver, RxLimits
from ..config import Config
from ..contract import Contract, contract as default_contract
from ..control import law_kernel
from ..control.allocation import allocate
from ..control.controller import Controller, ControllerOutput, TorqueLimits
from ..control.feedforward import (Calibration, CalibrationError, actuator_ratings, default_calibration_path,
                                   load_calibration)
from ..control.inputs import FIELDS, ControllerInputs, all_finite
from ..control.virtual_arb import VirtualAntiRollBar
from ..errors import ConfigError
from ..control.input_model import DriverInputModel
from ..estimation import ImuAccelerations, make_estimator
from ..estimation.kalman import AccelerationKF
from .cycle_kernel import Cycle, codes
from ..control.modes import ATTITUDE, FEEDFORWARD_MODES, TABLE as MODE_TABLE
from ..safety import CAN_FLAGS, REQUIRED, Decision, State, Supervisor

ZERO4 = (0.0, 0.0, 0.0, 0.0)
FRAMES = rx_kernel.STATE_COLUMNS.index("frames")     # a receive state's frames counter
RUNNING = (State.ACTIVE, State.DEGRADED)
GRID_EPS = 1e-6          # [s] float slack when comparing loop time with a schedule
NAN2 = (math.nan, math.nan)
GATED_OK, REALLOCATE, RAN = law_kernel.step_bits()
LAW_KINDS = law_kernel.law_kinds()
CK = SimpleNamespace(**codes())     # the cycle kernel's estimator kinds and answer fields
_SHIFT, _CONTINUE, _LAW = CK.SHIFT, CK.CONTINUE, CK.LAW
_LOW = (1 << CK.SHIFT) - 1          # the supervisor's part of the answer
if ATTITUDE != {"pitch", "roll", "pitch_rate", "roll_rate"} or MODE_TABLE["PID"].reads != ATTITUDE:
    raise ImportError(f"modes: the PID rung reads {sorted(MODE_TABLE['PID'].reads)}, law_kernel's LAW_PID "
                      "pitch, roll and their rates")


def load_calibration_for(config: Config, log=None) -> Calibration | None:
    """The calibration the configured mode needs: FF modes refuse to start without
    a valid one; PID and OFF run without (and say so through ``log``)."""
    path = config.control.calibration or default_calibration_path()
    try:
        return load_calibration(path, config.vehicle_id)
    except CalibrationError as exc:
        if MODE_TABLE[config.control.mode].calibration:
            raise ConfigError(f"control.calibration: mode {config.control.mode} needs a valid calibration: {exc}") \
                from None
        if log is not None:
            log.warning("no feedforward available (%s); PID and OFF only", exc)
        return None


def configured_limits(config: Config, calibration: Calibration | None) -> TorqueLimits:
    """The configured torque limits (``limits``), bounded by the ratings of the
    calibration the daemon runs with (the configured one, ``control.calibration``;
    without a valid one, the packaged calibration's): a limit above the actuators'
    peak is refused at start-up, never clipped."""
    peak = calibration.facts.torque_peak if calibration is not None else actuator_ratings().peak
    try:
        return TorqueLimits(tuple(config.limits.torque_nm), config.limits.rate_nm_per_s, peak)
    except ValueError as exc:
        raise ConfigError(f"limits.torque_nm: {tuple(config.limits.torque_nm)} N m beyond the calibration's "
                          f"actuator peak {peak} N m ({exc})") from None


class StepInputs(NamedTuple):
    """Everything one cycle reads: the step's only input (``InputReader.read``
    builds it from the receive states and what the loop measured)."""

    t: float                    # the loop's time [s]
    dt: float                   # since the previous cycle [s] (a late command beyond the deadline)
    health: Health              # the receive states' health at t
    m: ControllerInputs         # the decoded inputs, SI (a never-received optional message: zeros)
    corner_faults: tuple | None  # Actuator_Health's fault bits per corner (None: the report is not valid)
    measured_new: bool          # an Actuator_Status frame arrived since the last cycle
    can_state: str = "error-active"   # the CAN controller's fault confinement (bus.canerror)
    foreign_frames: int = 0     # frames of our IDs we did not send, so far (BusPort.foreign)
    overruns: int = 0           # periods the loop skipped just before this cycle
    mode_requests: tuple = ()   # ((mode, source), ...) in arrival order

    @property
    def range_errors(self) -> int:
        """Frames refused for a value out of range or moved too far, so far (every message)."""
        return self.health.range_errors


class LawView:
    """The running law's ``ControllerOutput`` (total, ff, pid, ax, ay, valid,
    arb) of the step's last cycle, built from the step kernel's arrays when
    first read: records and telemetry read it every few cycles, the step
    itself never. A view: read it before the next cycle."""

    __slots__ = ("_output", "built")

    def __init__(self, output):
        self._output = output       # the kernel binding's ``output()``
        self.built = None           # the ControllerOutput once read this cycle (the step clears it)

    def __getattr__(self, name):
        built = self.built
        if built is None:
            built = self.built = ControllerOutput._make(self._output())
        return getattr(built, name)


class StepOutput(NamedTuple):
    torque: tuple               # gated Rocker_Torque_Cmd [N m], the contract's corner order
    decision: Decision
    law: LawView | None         # the running law's intent and parts (None: no law ran)


# the cycle's NamedTuples built from one tuple (``tuple.__new__``: the generated ``__new__`` with its
# keyword handling costs ~0.3 us a build)
_step_output = partial(tuple.__new__, StepOutput)


def _measured(m, health) -> tuple | None:
    """The measured torques [N m] x4 of ``m`` if its Actuator_Status is valid in ``health``, else None."""
    if not health.is_valid("Actuator_Status"):
        return None
    return m.meas_torque_fl, m.meas_torque_fr, m.meas_torque_rl, m.meas_torque_rr


def _or(bits) -> int:
    """The OR of the ints ``bits``."""
    out = 0
    for b in bits:
        out |= b
    return out


class LiveInputs:
    """A cycle's inputs as the cycle kernel left them in the receive states
    (``ControlStep.cycle``): ``t``, ``dt``, and built when first read, the
    decoded inputs ``m`` and their ``health`` (records read them on the
    telemetry grid). A view of the receive states: read it within its cycle."""

    __slots__ = ("rx", "vector", "t", "dt", "_m", "_health")

    def __init__(self, rx: Receiver, vector: np.ndarray):
        self.rx, self.vector = rx, vector
        self.t = self.dt = 0.0
        self._m = self._health = None

    def at(self, t: float, dt: float) -> "LiveInputs":
        self.t, self.dt, self._m, self._health = t, dt, None, None
        return self

    @property
    def m(self) -> ControllerInputs:
        if self._m is None:
            self._m = ControllerInputs._make(self.vector.tolist())
        return self._m

    @property
    def health(self) -> Health:
        if self._health is None:
            self._health = self.rx.snapshot(self.t)
        return self._health

    @property
    def range_errors(self) -> int:
        """Frames refused for a value out of range or moved too far, so far (every message)."""
        return self.rx.range_errors


class InputReader:
    """The step's input edge: the receive states (``rx``, one per expected
    message; the I/O side feeds frames or decoded values into them) read into
    one ``StepInputs`` a cycle. A Controller_Mode_Request frame (or a refused
    one: out of range) becomes a mode request after those the loop passes."""

    def __init__(self, config: Config, contract: Contract | None = None):
        self.contract = c = contract or default_contract()
        s = config.safety
        self.rx = rx = Receiver.for_node(c.codec, "PALSCTL", RxLimits(s.stale_periods, s.max_counter_delta),
                                         c.ranges, c.steps)
        self._inputs = c.bind_inputs(rx, set(c.input_messages) - set(REQUIRED))
        self._make = ControllerInputs._make
        self._mode_names = {v: k for k, v in c.mode_values.items()}
        self._ah = rx.states["Actuator_Health"]
        self._ah_faults = tuple(f"Fault{corner}" for corner in c.corners)
        self._corner_faults: tuple = ()
        self._corner_faults_at = 0            # Actuator_Health frames accepted when _corner_faults was read
        self._req = rx.states["Controller_Mode_Request"]
        self._req_seen = (0, 0)               # (accepted, refused) Controller_Mode_Request frames handled
        self._req_row = rx.st[rx.index("Controller_Mode_Request")]     # a view of its receive state
        self._req_frames = 0                  # its frames when last looked at
        # Actuator_Status frames already handed on (shared with the cycle kernel: either path may run a cycle)
        self.seen = np.zeros(1, np.int64)
        self.live = LiveInputs(rx, self._inputs)

    def read(self, t: float, dt: float, can_state: str = "error-active", foreign_frames: int = 0,
             overruns: int = 0, requests: tuple = ()) -> StepInputs:
        """The cycle's inputs at ``t`` [s], ``dt`` [s] after the previous one;
        ``requests``: ((mode, source), ...) from the loop's other channels."""
        rx = self.rx
        health = rx.health(t)
        rx.inputs()
        corner_faults = None
        if health.is_valid("Actuator_Health"):
            n = health.accepted("Actuator_Health")
            if n != self._corner_faults_at:
                ah = self._ah.values
                self._corner_faults, self._corner_faults_at = tuple(int(ah[name]) for name in self._ah_faults), n
            corner_faults = self._corner_faults
        n = health.accepted("Actuator_Status")
        measured_new = n != self.seen[0]
        self.seen[0] = n
        return StepInputs(t, dt, health, self._make(self._inputs.tolist()), corner_faults, measured_new,
                          can_state, foreign_frames, overruns, self.requests(requests))

    def requests(self, requests: tuple = ()) -> tuple:
        """``requests`` (the loop's: ((mode, source), ...)) and after them those
        of the Controller_Mode_Request frames since the last look: an accepted
        frame's mode, a refused one (out of range) as "<out of range>"."""
        frames = self._req_row.item(FRAMES)
        if frames == self._req_frames:      # no frame of it since the last look (one array read a cycle)
            return requests
        self._req_frames = frames
        req = self._req
        accepted, refused = req.accepted, req.range_errors
        if accepted == self._req_seen[0] and refused == self._req_seen[1]:
            return requests
        out = list(requests)
        if refused != self._req_seen[1]:
            out.append(("<out of range>", "CAN Controller_Mode_Request"))
        if accepted != self._req_seen[0]:
            v = int(req.values["RequestedMode"])
            out.append((self._mode_names.get(v, f"value {v}"), "CAN Controller_Mode_Request"))
        self._req_seen = (accepted, refused)
        return tuple(out)


class ControlStep:
    def __init__(self, config: Config, calibration: Calibration | None, contract: Contract | None = None,
                 compiled: bool = False, gains: dict | None = None):
        """``compiled``: the estimator's and the supervisor's numeric kernels
        through numba when it is installed and the wheel's Cython extensions are
        not built (the batch simulator; the daemon runs the extensions).
        ``gains``: a gain set (``palsctl.control.gains``) replacing the
        configuration's -- the study's comparisons of gain sets, e.g. the paper's
        Table II or per-axis D filters that the configuration file cannot name."""
        self.config = config
        self.contract = c = contract or default_contract()
        s = config.safety
        self.limits = configured_limits(config, calibration)
        self.period = 1.0 / config.loop.rate_hz
        gains = gains if gains is not None else config.gains.attitude_gains()
        # the laws' parameters and state: a row per rung (the contract's modes), which the step kernel runs
        self._rungs = {mode: r for r, mode in enumerate(c.modes)}
        bank_p, bank_x = law_kernel.bank(len(c.modes))

        def rows(mode):
            return bank_p[self._rungs[mode]], bank_x[self._rungs[mode]]
        self.laws = {"PID": Controller("PID", None, self.period, gains, arrays=rows("PID"))}
        self.estimator = None        # runs every cycle whichever mode is active; shared by the FF modes
        if calibration is not None:
            self.estimator = make_estimator(config.control.accel_source, calibration, self.period, compiled)
            for mode in FEEDFORWARD_MODES:
                self.laws[mode] = Controller(mode, calibration, self.period, gains, estimator=self.estimator,
                                             arrays=rows(mode))
            self.laws["VIRTUAL_ARB"] = VirtualAntiRollBar(calibration.facts, config.control.virtual_arb_gain,
                                                          rows("VIRTUAL_ARB")[0])
        # the gate's slew per frame, whatever the time since the last one (a stall never buys a bigger
        # step): the rate limit, the virtual bar's own on its rung
        max_step = {rung: self.limits.rate * self.period for rung in c.modes}
        max_step["VIRTUAL_ARB"] = config.control.virtual_arb_rate_nm_per_s * self.period
        self.supervisor = Supervisor.from_config(s, self.period, calibrated=calibration is not None,
                                                 compiled=compiled)
        self.facts = calibration.facts if calibration is not None else None
        self.supervisor.request_mode(config.control.mode, 0.0, "configuration")
        self._overrun_times: deque = deque()
        # the step kernel (law_kernel.step): the running rung and its crossfade, the laws' clock, the gate
        # (its proposal, last command and saturation flags: the PID's anti-windup on the next cycle); while a
        # crossfade runs the gate slews at the full rate limit (it leaves the previous law within
        # ``safety.ramp_time_s`` whichever rung it enters)
        state = law_kernel.step_state(self.period, s.ramp_time_s, s.command_timeout_s, max_step["PID"],
                                      [self._kind(self.laws.get(mode)) for mode in c.modes],
                                      [max_step[mode] for mode in c.modes], self._rungs["OFF"])
        self._kernel = k = law_kernel.BoundStep(state, bank_p, bank_x, law_kernel.inputs_outputs(),
                                                law_kernel.gate_array(self.limits.torque), np.zeros(len(FIELDS)))
        self._law = LawView(k.output)
        self._torque_valid = True
        self._corner_faults: tuple | None = None   # the last corner fault report seen, and the OR of its bits
        self._act_faults = 0
        self.torque = ZERO4
        self.decision: Decision | None = None
        self.output = None
        self.inputs = None             # the last cycle's (a StepInputs, or the reader's LiveInputs view)
        self.t = 0.0
        self.cycles = 0
        self.overruns = 0
        self._cycle = self._cycle_reader = self._cycle_est = None   # the cycle kernel, bound on its first cycle

    # --- the cycle ----------------------------------------------------------------
    def __call__(self, inputs: StepInputs) -> StepOutput:
        t, dt, health, m, corner_faults, measured_new, can_state, foreign_frames, overruns, requests = inputs
        sup = self.supervisor
        for mode, source in requests:
            sup.request_mode(mode, t, source)
        if overruns:
            self._note_overruns(t, overruns)
        finite = all_finite(m)
        valid = finite or sup.inputs_valid(m, health)     # NaN only from messages the ladder skips
        act_faults = 0
        if corner_faults is not None:
            if corner_faults is not self._corner_faults:     # the reader hands on the same tuple until it changes
                self._corner_faults, self._act_faults = corner_faults, _or(corner_faults)
            act_faults = self._act_faults
        measured = _measured(m, health)
        overruns_last_s = self._overruns_last_s(t)
        estimator = self.estimator
        accel = None
        if estimator is not None and finite:
            accel = estimator.update(m, t)
        d = sup.step(t, dt, health, valid, act_faults, overruns_last_s, estimator is None or estimator.healthy,
                     self._torque_valid, can_state, foreign_frames, corner_faults, measured, measured_new)
        ax, ay = accel if accel is not None else NAN2
        return self._act(t, dt, d, m, finite, ax, ay, measured, inputs)

    def _act(self, t: float, dt: float, d: Decision, m, finite: bool, ax: float, ay: float, measured,
             inputs) -> StepOutput:
        """The cycle after the supervisor's Decision ``d``: the running rung's law,
        the crossfade, the gate (a lost or derated corner: the law's intent
        re-allocated between the kernel's two calls); not running: the proposal
        held, the falling scale ramps it out."""
        corners = self.supervisor.corners
        k = self._kernel
        code = k.cycle(m, t, dt, d.state in RUNNING, self._rungs[d.mode], corners.mask, finite, ax, ay,
                       corners.lost or corners.derated, d.scale)
        if code & REALLOCATE:
            k.propose(self._reallocate(k.intent(), m, corners.lost, measured))
            code |= k.finish(dt, d.scale)
        torque = k.torque()
        corners.note_command(torque)
        return self._done(t, d, code, torque, inputs)

    def _done(self, t: float, d: Decision, code: int, torque: tuple, inputs) -> StepOutput:
        self._torque_valid = code & GATED_OK
        law = None
        if code & RAN:
            law = self._law
            law.built = None
        self.torque, self.decision, self.output, self.inputs, self.t = torque, d, law, inputs, t
        self.cycles += 1
        return _step_output((torque, d, law))

    @property
    def health(self) -> Health | None:
        """The last cycle's input health (None before the first)."""
        return self.inputs.health if self.inputs is not None else None

    def cycle(self, reader: InputReader, t: float, dt: float, can_state: str = "error-active",
              foreign_frames: int = 0, overruns: int = 0, requests: tuple = ()) -> StepOutput:
        """One cycle on ``reader``'s receive states at ``t`` [s], ``dt`` [s] after
        the previous one (the other arguments as ``InputReader.read``'s): the
        cycle kernel (``cycle_kernel``) where nothing needs Python before the
        supervisor, the mode requests (the loop's, then the CAN frames') handed to
        the supervisor first; ``self(reader.read(...))`` where there is no
        kernel. The cycle's inputs are then ``inputs`` (a ``StepInputs``, or the
        reader's ``LiveInputs`` view)."""
        kernel = self._cycle if self._cycle_reader is reader and self._cycle_est is self.estimator \
            else self._bind(reader)
        if overruns:
            self._note_overruns(t, overruns)
        if kernel is None:
            return self(reader.read(t, dt, can_state, foreign_frames, 0, requests))
        sup = self.supervisor
        for mode, source in reader.requests(requests):      # before the supervisor, as the Python path
            sup.request_mode(mode, t, source)
        sup.plan(reader.rx.expected)
        answer = kernel.run(t, dt, CAN_FLAGS.get(can_state, 0) | sup.rejected_flag(), foreign_frames,
                            self._overruns_last_s(t), self._torque_valid)
        top = answer >> _SHIFT
        live = reader.live.at(t, dt)
        d = sup.decide(answer & _LOW, t, kernel.valid, foreign_frames)
        if top & _CONTINUE:
            m = live.m
            return self._act(t, dt, d, m, kernel.finite, kernel.ax, kernel.ay, _measured(m, live.health), live)
        return self._done(t, d, top // _LAW, self._kernel.torque(), live)

    def _bind(self, reader: InputReader):
        """The cycle kernel over ``reader``'s receive states and this step's arrays
        (None where the estimator or the supervisor is not one the kernel knows)."""
        est = self.estimator
        kf = dm = None
        if type(self.supervisor) is not Supervisor:     # a stand-in (the tests' and benchmarks' oracles)
            kind = None
        elif est is None:
            kind = CK.EST_NONE
        elif isinstance(est, AccelerationKF):
            kind, kf = CK.EST_KALMAN, est._kernel
        elif isinstance(est, DriverInputModel):
            kind, dm = CK.EST_DRIVER, est._kernel
        elif isinstance(est, ImuAccelerations):
            kind = CK.EST_IMU
        else:
            kind = None
        rx = reader.rx
        ah = rx.states["Actuator_Health"]
        rows = tuple(ah.rows.start + ah.spec.signals.index(f"Fault{c}") for c in self.contract.corners)
        self._cycle = None if kind is None else Cycle(
            rx.kernel, self.supervisor._k, self._kernel, kf, dm, kind, rx.index("Actuator_Health"), rows,
            rx.index("Actuator_Status"), FIELDS.index("meas_torque_fl"), reader.seen)
        self._cycle_reader, self._cycle_est = reader, est
        return self._cycle

    @staticmethod
    def _kind(law) -> float:
        """The step kernel's kind of ``law`` (law_kernel.LAW_*; None: no law, the OFF rung)."""
        if law is None:
            return LAW_KINDS["none"]
        if isinstance(law, VirtualAntiRollBar):
            return LAW_KINDS["bar"]
        return LAW_KINDS["pid" if law.model is None else "ff"]

    def _overruns_last_s(self, t: float) -> int:
        """The periods skipped within the second before ``t`` (older ones dropped)."""
        times = self._overrun_times
        while times and times[0] < t - 1.0:
            times.popleft()
        return len(times)

    def _note_overruns(self, t: float, skipped: int) -> None:
        """The loop missed ``skipped`` periods before ``t``: counted; more than
        ``safety.overrun_limit_per_s`` of them within 1 s make the state DEGRADED
        (the torque stays: only a late command, seen through ``dt``, drops it)."""
        self.overruns += skipped
        for _ in range(min(skipped, 1000)):
            self._overrun_times.append(t)

    def _reallocate(self, law, m, lost: dict, measured) -> tuple:
        """The running law's roll and pitch moments on the healthy corners
        (``control.allocation``), a derated one within what it still gives; a
        lost corner's command is zero and its torque the measured one (a silent
        corner's: unknown, zero)."""
        heights = tuple(h if math.isfinite(h) else 0.0 for h in (m.height_fl, m.height_fr, m.height_rl, m.height_rr))
        corners = self.supervisor.corners
        return allocate(self.facts, heights, law, set(lost), corners.lost_torques(measured),
                        corners.limits(self.limits.torque))

