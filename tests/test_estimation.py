"""The Kalman acceleration estimator: steady state, plumbing into the controller."""

import math

import pytest

from palsctl.config import parse
from palsctl.control.feedforward import default_calibration_path, load_calibration
from palsctl.estimation.kalman import from_calibration
from helpers import measurements

CAL = load_calibration(default_calibration_path(), "pals-suv")


def test_converges_to_the_measured_steady_state():
    kf = from_calibration(CAL)
    m = measurements(accel_y=4.0, yaw_rate=4.0 / 27.0, vehicle_speed=27.0,
                     steering_wheel_angle=math.radians(20.0))
    for k in range(2000):
        ax, ay = kf.update(m, k * 0.002)
    assert ay == pytest.approx(4.0, abs=0.3)
    assert math.isfinite(ax)


def test_kalman_source_is_wired_into_the_feedforward():
    from palsctl.bus.codec import BusCodec
    from palsctl.runtime.node import ControlNode
    from palsctl.telemetry.sink import NullSink
    import can
    cfg = parse({"control": {"mode": "FF_PID", "accel_source": "kalman"}, "bus": {"channel": "kf"}})
    bus = can.Bus(interface="virtual", channel="kf")
    node = ControlNode(cfg, BusCodec(), bus, NullSink(), CAL)
    assert type(node.controllers["FF_PID"].estimator).__name__ == "AccelerationKF"
    bus.shutdown()
