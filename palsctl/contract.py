"""The bus contract as one object, derived from the DBC when it is loaded.

Everything that names a part of the contract reads it here instead of spelling
it again: the corner order, the modes, the supervisor states, the fault bits of
``Controller_Status`` and of ``Actuator_Health``, the frame-clock trigger
message, the map from the controller's SI inputs to (message, signal) with the
factor from each signal's DBC unit, and the range each received signal must lie
in to be believed (its DBC minimum/maximum, narrowed by the physical
plausibility limits below), and the largest change per frame a real signal can
make (``steps``: the physical rate bounds below times the message's period).

``contract()`` returns the shipped contract (loaded once); ``Contract(codec)``
derives one from any ``BusCodec``.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

from .bus.codec import BusCodec
from .control.inputs import ControllerInputs
from .errors import BusContractError

D2R = math.pi / 180.0

# DBC unit -> (factor to SI, SI unit). A signal whose unit is not here cannot
# feed the controller (the contract refuses to load).
UNITS_TO_SI = {
    "m/s^2": (1.0, "m/s^2"),
    "deg": (D2R, "rad"),
    "deg/s": (D2R, "rad/s"),
    "mm": (1e-3, "m"),
    "%": (0.01, "1"),
    "km/h": (1.0 / 3.6, "m/s"),
    "Nm": (1.0, "N m"),
}

# ControllerInputs field -> (message, signal). The order is ControllerInputs'.
INPUT_SIGNALS = (
    ("accel_x", "IMU_Accel", "AccelX"),
    ("accel_y", "IMU_Accel", "AccelY"),
    ("accel_z", "IMU_Accel", "AccelZ"),
    ("roll_rate", "IMU_Rate", "RollRate"),
    ("pitch_rate", "IMU_Rate", "PitchRate"),
    ("yaw_rate", "IMU_Rate", "YawRate"),
    ("roll", "IMU_Attitude", "Roll"),
    ("pitch", "IMU_Attitude", "Pitch"),
    ("height_fl", "Ride_Height", "HeightFL"),
    ("height_fr", "Ride_Height", "HeightFR"),
    ("height_rl", "Ride_Height", "HeightRL"),
    ("height_rr", "Ride_Height", "HeightRR"),
    ("steering_wheel_angle", "Steering", "SteeringWheelAngle"),
    ("steering_wheel_rate", "Steering", "SteeringWheelRate"),
    ("throttle", "Driver_Pedals", "Throttle"),
    ("brake", "Driver_Pedals", "Brake"),
    ("vehicle_speed", "Driver_Pedals", "VehicleSpeed"),
    ("meas_torque_fl", "Actuator_Status", "MeasTorqueFL"),
    ("meas_torque_fr", "Actuator_Status", "MeasTorqueFR"),
    ("meas_torque_rl", "Actuator_Status", "MeasTorqueRL"),
    ("meas_torque_rr", "Actuator_Status", "MeasTorqueRR"),
)

# Physical plausibility, in DBC units: a value beyond these is a broken sensor or
# a forged frame, never the car. |a| <= 30 m/s^2 (3 g: tyre grip caps the planar
# accelerations near 1.2 g, and the body's vertical acceleration on a rough road
# stays well inside 3 g); |roll|, |pitch| <= 45 deg (an SUV tips over near
# 35-40 deg of roll; no drivable pitch comes close). Other signals: the DBC range.
PLAUSIBLE = {
    ("IMU_Accel", "AccelX"): (-30.0, 30.0),
    ("IMU_Accel", "AccelY"): (-30.0, 30.0),
    ("IMU_Accel", "AccelZ"): (-30.0, 30.0),
    ("IMU_Attitude", "Roll"): (-45.0, 45.0),
    ("IMU_Attitude", "Pitch"): (-45.0, 45.0),
}

# Physical plausibility in time, in DBC units per second: the largest rate of
# change a real signal can have. A frame whose value moved further from the last
# accepted one than this times the frames between them (the message's DBC
# period each) is a broken sensor or a forged frame and is rejected like an
# out-of-range one (``bus.receive``). Measured on the plant for comparison
# (largest change per frame, PALS and passive car, fishhook at 45 and 55 mph and
# ISO step steer, sensors on): roll 0.136 deg, accelerations 0.61 m/s^2, body
# rates 2.1 deg/s per 2 ms frame, steering-wheel angle 7.4 deg per 10 ms frame.
# * Roll, pitch: 300 deg/s, the largest body rate the IMU measures (IMU_Rate's
#   DBC range, the gyro's full scale; assumed: a tripped SUV's roll rate stays
#   below it until it is on its side, and the controller's work is over long
#   before): 0.6 deg per 2 ms frame, 4x the plant's fishhook at 55 mph.
# * Planar accelerations: a jerk of 500 m/s^3 (assumed: tyre force builds up over
#   the tyre's relaxation length, 0.58 m for the study's road tyre, so full grip
#   ~8.5 m/s^2 takes >= 0.58 m / v: ~360 m/s^3 at 25 m/s, ~500 m/s^3 at 80 mph):
#   1 m/s^2 per 2 ms frame, 1.9x the plant's fishhook peak (0.53 m/s^2, AccelY).
#   Vertical: 1000 m/s^3 (assumed: wheel-hop input reaches the IMU through its
#   output filter, 40 Hz in plant_sim/data/suv.toml sensors.imu_filter_cutoff):
#   2 m/s^2 per frame, 3x the plant's fishhook peak (0.61 m/s^2, AccelZ).
# * Body rates (roll, pitch, yaw): an angular acceleration of 100 rad/s^2 (assumed:
#   the largest roll moment the tyres or a curb put on the body, ~2 g at the wheels
#   x the 0.7 m mass-centre height x 2500 kg = 35 kN m, over the ~900 kg m^2 roll
#   inertia is ~40 rad/s^2; pitch and yaw inertias are larger): 11.5 deg/s per
#   2 ms frame, 5x the plant's fishhook at 55 mph (2.1 deg/s, RollRate). The D
#   term (1200 N m s/rad through its 100 Hz filter) still turns one frame at the
#   bound into ~2 rate steps of command (tests/test_plausibility.py).
# * Steering-wheel angle: 2000 deg/s, the hand-wheel rate sensor's full scale
#   (Steering.SteeringWheelRate's DBC range; assumed: above a driver's ~1000-1500
#   deg/s emergency rate and the 720 deg/s of the NHTSA fishhook's robot): 20 deg
#   per 10 ms frame.
MAX_RATE = {
    ("IMU_Attitude", "Roll"): 300.0,
    ("IMU_Attitude", "Pitch"): 300.0,
    ("IMU_Accel", "AccelX"): 500.0,
    ("IMU_Accel", "AccelY"): 500.0,
    ("IMU_Accel", "AccelZ"): 1000.0,
    ("IMU_Rate", "RollRate"): 100.0 * 180.0 / math.pi,
    ("IMU_Rate", "PitchRate"): 100.0 * 180.0 / math.pi,
    ("IMU_Rate", "YawRate"): 100.0 * 180.0 / math.pi,
    ("Steering", "SteeringWheelAngle"): 2000.0,
}


@dataclass(frozen=True)
class InputSignal:
    """One controller input: where it is on the bus and how it becomes SI."""

    field: str          # ControllerInputs field
    message: str
    signal: str
    factor: float       # DBC value * factor = SI value
    unit: str           # DBC unit
    si_unit: str


def _choices(spec, signal: str) -> dict[int, str]:
    sig = spec.message.get_signal_by_name(signal)
    if not sig.choices:
        raise BusContractError(f"{spec.name}.{signal}: value table missing")
    return {int(k): str(v) for k, v in sig.choices.items()}


class Contract:
    """Names, value tables, unit factors and accept ranges of the bus contract."""

    def __init__(self, codec: BusCodec):
        self.codec = codec
        cmd = codec.spec("Rocker_Torque_Cmd")
        self.corners: tuple[str, ...] = tuple(s.removeprefix("Torque") for s in cmd.signals)
        self.torque_signals: tuple[str, ...] = cmd.signals
        modes = _choices(codec.spec("Controller_Status"), "Mode")
        self.modes: tuple[str, ...] = tuple(modes[k] for k in sorted(modes))
        self.mode_values: dict[str, int] = {v: k for k, v in modes.items()}
        requestable = _choices(codec.spec("Controller_Mode_Request"), "RequestedMode")
        self.requestable_modes: tuple[str, ...] = tuple(requestable[k] for k in sorted(requestable))
        if any(self.mode_values.get(v) != k for k, v in requestable.items()):
            raise BusContractError("Controller_Mode_Request.RequestedMode must use Controller_Status.Mode's values")
        states = _choices(codec.spec("Controller_Status"), "State")
        self.states: tuple[str, ...] = tuple(states[k] for k in sorted(states))
        faults = _choices(codec.spec("Controller_Status"), "Faults")
        self.fault_bits: dict[str, int] = {v: k for k, v in faults.items() if k}
        act = _choices(codec.spec("Actuator_Health"), f"Fault{self.corners[0]}")
        self.actuator_fault_bits: dict[str, int] = {v: k for k, v in act.items() if k}
        attrs = codec.db.dbc.attributes if codec.db.dbc else {}
        if "FrameTrigger" not in attrs:
            raise BusContractError("FrameTrigger attribute missing (the frame clock's trigger message)")
        self.trigger: str = str(attrs["FrameTrigger"].value)
        if "PALSCTL" not in codec.spec(self.trigger).receivers:
            raise BusContractError(f"FrameTrigger {self.trigger!r} is not received by PALSCTL")
        self.inputs: tuple[InputSignal, ...] = tuple(self._input(*row) for row in INPUT_SIGNALS)
        if tuple(s.field for s in self.inputs) != ControllerInputs._fields:
            raise BusContractError("INPUT_SIGNALS must list ControllerInputs' fields in order")
        self.ranges: dict[str, dict[str, tuple[float, float]]] = {}
        for spec in codec.messages:
            r = dict(spec.limits)
            for sig in spec.signals:
                if (spec.name, sig) in PLAUSIBLE:
                    lo, hi = PLAUSIBLE[spec.name, sig]
                    r[sig] = (max(lo, r[sig][0]), min(hi, r[sig][1]))
            self.ranges[spec.name] = r
        self.steps: dict[str, dict[str, float]] = {}     # message -> signal -> largest change per frame
        for (message, sig), rate in MAX_RATE.items():
            spec = codec.spec(message)
            if sig not in spec.signals:
                raise BusContractError(f"{message}.{sig}: not in the DBC (plausibility in time)")
            self.steps.setdefault(message, {})[sig] = rate * spec.period
        # message -> ((signal, ControllerInputs field, SI per DBC unit), ...): to_bus's plan
        self._bus_fields: dict[str, tuple[tuple[str, str, float], ...]] = {}
        for m in self.input_messages:
            self._bus_fields[m] = tuple((s.signal, s.field, s.factor) for s in self.inputs if s.message == m)

    def _input(self, field: str, message: str, signal: str) -> InputSignal:
        spec = self.codec.spec(message)
        if signal not in spec.signals:
            raise BusContractError(f"{message}.{signal}: not in the DBC (controller input {field})")
        unit = spec.message.get_signal_by_name(signal).unit or ""
        if unit not in UNITS_TO_SI:
            raise BusContractError(f"{message}.{signal}: unit {unit!r} has no SI factor")
        k, si = UNITS_TO_SI[unit]
        return InputSignal(field, message, signal, k, unit, si)

    # --- lookups --------------------------------------------------------------------
    def fault_names(self, bits: int) -> tuple[str, ...]:
        return tuple(n for n, b in self.fault_bits.items() if bits & b)

    def actuator_mask(self, *names: str) -> int:
        return sum(self.actuator_fault_bits[n] for n in names)

    @property
    def input_messages(self) -> tuple[str, ...]:
        return tuple(dict.fromkeys(s.message for s in self.inputs))

    def bind_inputs(self, rx, optional=()):
        """The controller's inputs bound to the receive states ``rx``
        (``bus.receive.Receiver``): returns the float64 array that
        ``rx.inputs()`` fills with the ControllerInputs fields in SI (each
        signal's last accepted value times its factor). A message without
        values gives NaN for its fields, or 0 if it is in ``optional`` (a
        never-received optional message; the supervisor tracks its health)."""
        rows, messages, factors, fills = [], [], [], []
        for s in self.inputs:
            state = rx.states[s.message]
            rows.append(state.rows.start + state.spec.signals.index(s.signal))
            messages.append(state.index)
            factors.append(s.factor)
            fills.append(0.0 if s.message in optional else math.nan)
        return rx.bind_inputs(rows, messages, factors, fills)

    def to_bus(self, m) -> dict[str, dict[str, float]]:
        """SI inputs (any object with the ControllerInputs fields) -> {message:
        {signal: value in DBC units}}, for the senders of the sensor set."""
        return {message: self.message_to_bus(message, m) for message in self._bus_fields}

    def bus_fields(self, message: str) -> tuple[tuple[str, str, float], ...]:
        """``message``'s (signal, ControllerInputs field, SI per DBC unit), in
        the contract's input order; () for a message that carries no input."""
        return self._bus_fields.get(message, ())

    def message_to_bus(self, message: str, m) -> dict[str, float]:
        """``to_bus(m)[message]`` alone (the batch simulator builds only the
        messages due in a period)."""
        return {signal: getattr(m, field) / factor for signal, field, factor in self._bus_fields[message]}

    def torque_values(self, torque) -> dict[str, float]:
        """Four corner torques [N m] -> Rocker_Torque_Cmd's signal values."""
        return dict(zip(self.torque_signals, torque))


@functools.cache
def contract() -> Contract:
    """The shipped contract (the packaged dbc/pals.dbc), loaded once."""
    return Contract(BusCodec())

