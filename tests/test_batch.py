"""The batch simulator's controller is the daemon's step: what its bus-less
inputs give is what frames through the E2E receive checks give."""

import math

import pytest

from palsctl.bus.receive import Transmitter
from palsctl.control.feedforward import default_calibration_path, load_calibration
from palsctl.runtime.batch import BatchController
from palsctl.runtime.step import GRID_EPS, ControlStep, InputReader
from helpers import measurements

CAL = load_calibration(default_calibration_path(), "pals-suv")
MEASURED = ("meas_torque_fl", "meas_torque_fr", "meas_torque_rl", "meas_torque_rr")


@pytest.mark.slow
def test_quantised_inputs_give_the_torques_of_e2e_checked_frames():
    batch = BatchController(mode="FF_PID", calibration=CAL)
    framed = ControlStep(batch.config, CAL, compiled=True)
    reader = InputReader(batch.config, framed.contract)
    tx = Transmitter(framed.contract.codec)
    due = {spec.name: 0.0 for spec in batch._send}
    torques = []
    for k in range(1500):                                 # 3 s: INIT window, then FF_PID in a weaving turn
        t = k * 0.002
        s = math.sin(2.0 * math.pi * 0.7 * t)
        m = measurements(roll=0.03 * s, pitch=-0.01 * s, roll_rate=0.13 * math.cos(4.4 * t), accel_y=4.0 * s,
                         yaw_rate=0.16 * s, steering_wheel_angle=math.radians(40.0) * s, vehicle_speed=25.0,
                         height_fl=0.01 * s, height_rr=-0.01 * s, throttle=0.1,
                             **dict.fromkeys(MEASURED, 20.0 * s))   # one value on all four: suspect, no corner lost
        values = framed.contract.to_bus(m)
        values["Actuator_Health"] = batch._health
        for spec in batch._send:                          # each message at its DBC cycle time, as bytes
            if t + GRID_EPS >= due[spec.name]:
                while due[spec.name] <= t + GRID_EPS:
                    due[spec.name] += spec.period
                reader.rx.on_frame(spec.frame_id, tx.payload(spec.name, values[spec.name]), t)
        got = batch.update(m, t)
        ref = framed(reader.read(t, t - (k - 1) * 0.002 if k else 0.002)).torque   # the period as the batch takes it
        assert got == ref, k
        assert {n: s.values for n, s in batch.reader.rx.states.items()} == \
               {n: s.values for n, s in reader.rx.states.items()}, k
        torques.append(got)
    assert batch.step.decision.mode == "FF_PID" and max(abs(x[0]) for x in torques) > 10.0
