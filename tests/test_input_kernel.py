"""The driver-input model's kernel (palsctl.control.input_kernel) compiled
against the same source interpreted, its layout pinned to the input vector
and the facts, and its Python side (``DriverInputModel``) over the vector and
over ControllerInputs alike.

The compiled kernel is the wheel's Cython extension (present after ``pip
install`` or ``setup.py build_ext --inplace``); a stale one (the .py edited,
not rebuilt) fails here. The arithmetic is the same IEEE operations in the
same order, so compiled and interpreted agree bit for bit."""

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from palsctl.control import input_kernel, input_layout as L
from palsctl.control.feedforward import default_calibration_path, load_calibration
from palsctl.control.input_model import DriverInputModel, InputModelFacts
from palsctl.control.inputs import FIELDS
from helpers import measurements
from source_first import interpreted

CAL = load_calibration(default_calibration_path(), "pals-suv")
P = CAL.inputs.f.array()
INTERPRETED = interpreted(input_kernel)
BUILT = not input_kernel.__spec__.origin.endswith(".py")
needs_extension = pytest.mark.skipif(not BUILT, reason="the extension is not built")
finite = st.floats(-1e3, 1e3)


def test_the_layout_is_the_input_vector_and_the_facts():
    """The V_* indices are the FIELDS positions (the rx kernel's vector), the
    parameter order the facts' fields."""
    assert all(FIELDS[i] == name for name, i in L.VECTOR.items())
    assert set(L.PARAMS) == {f.name for f in dataclasses.fields(InputModelFacts)}
    assert [getattr(L, "P_" + n.upper(), None) for n in ("steering_ratio", "wheelbase", "lateral_lag")] == \
        [L.PARAMS.index(n) for n in ("steering_ratio", "wheelbase", "lateral_lag")]


@needs_extension
@settings(max_examples=200, deadline=None)
@given(angle=st.floats(-12.0, 12.0), speed=st.floats(-60.0, 60.0), throttle=st.floats(0.0, 1.0),
       brake=st.floats(0.0, 1.0), a=finite, roll=st.floats(-1.5, 1.5), pitch=st.floats(-1.5, 1.5))
def test_the_compiled_scalar_kernels_are_the_source_bit_for_bit(angle, speed, throttle, brake, a, roll, pitch):
    assert input_kernel.lateral(angle, speed, P) == INTERPRETED.lateral(angle, speed, P)
    assert input_kernel.longitudinal(throttle, brake, speed, P) == INTERPRETED.longitudinal(throttle, brake, speed, P)
    assert input_kernel.imu_ax(a, pitch) == INTERPRETED.imu_ax(a, pitch)
    assert input_kernel.imu_ay(a, roll, pitch) == INTERPRETED.imu_ay(a, roll, pitch)


def _run(kernel, rows, lag):
    p = P.copy()
    p[L.P_LATERAL_LAG] = lag
    s, out, v = np.zeros(L.NS), np.zeros(L.NO), np.zeros(len(FIELDS))
    trace = []
    for t, angle, speed, throttle, brake in rows:
        v[L.V_STEER], v[L.V_SPEED], v[L.V_THROTTLE], v[L.V_BRAKE] = angle, speed, throttle, brake
        kernel.update(t, v, p, s, out)
        trace.append((*out, *s))
    return trace


@needs_extension
@settings(max_examples=60, deadline=None)
@given(rows=st.lists(st.tuples(st.floats(-1.0, 5.0), st.floats(-12.0, 12.0), st.floats(0.0, 60.0),
                               st.floats(0.0, 1.0), st.floats(0.0, 1.0)), min_size=1, max_size=30),
       lag=st.sampled_from([0.0, 0.05, 0.3]))
def test_the_compiled_update_over_the_input_vector_is_the_source_bit_for_bit(rows, lag):
    """Time running backwards, gaps beyond the lag's 0.1 s step, no lag: the
    same lag state and outputs, cycle by cycle."""
    rows = sorted(rows) if lag == 0.05 else rows
    assert _run(input_kernel, rows, lag) == _run(INTERPRETED, rows, lag)


def test_the_model_over_controller_inputs_is_the_model_over_the_vector():
    """``update(m, t)`` reads the fields ``update_inputs(v, t)`` reads: the same
    (ax, ay) cycle by cycle, and the lag starts at the curve's value."""
    a, b = CAL.inputs.fresh(), CAL.inputs.fresh()
    for k in range(50):
        m = measurements(steering_wheel_angle=0.02 * k, vehicle_speed=25.0 + 0.1 * k, throttle=0.3, brake=0.0)
        got = a.update(m, k * 0.002)
        assert got == b.update_inputs(np.array(m, dtype=float), k * 0.002)
        if k == 0:
            assert got == (a.longitudinal(0.3, 0.0, 25.0), a.lateral(0.0, 25.0))
    assert isinstance(got[0], float) and isinstance(got[1], float)


def test_the_lag_follows_the_curve_and_a_reset_starts_it_again():
    model = DriverInputModel(CAL.inputs.f)
    m = measurements(steering_wheel_angle=math.radians(60.0), vehicle_speed=25.0)
    target = model.lateral(m.steering_wheel_angle, m.vehicle_speed)
    ay = [model.update(m, k * 0.002)[1] for k in range(1000)]
    lag = CAL.inputs.f.lateral_lag
    assert ay[0] == target                                           # the first update starts at the curve
    model.reset()
    assert model.update(m._replace(steering_wheel_angle=0.0), 5.0)[1] == 0.0
    m0 = measurements(vehicle_speed=25.0)
    model = DriverInputModel(CAL.inputs.f)
    model.update(m0, 0.0)
    ay = model.update(m, lag)[1]                                     # one step of one time constant
    assert ay == pytest.approx((1.0 - math.exp(-0.1 / lag)) * target if lag > 0.1 else
                               (1.0 - math.exp(-1.0)) * target, rel=1e-12)


def test_the_imu_source_over_the_vector_is_the_imu_source_over_controller_inputs():
    from palsctl.estimation import ImuAccelerations
    m = measurements(accel_x=1.5, accel_y=-3.0, roll=0.05, pitch=-0.02)
    imu = ImuAccelerations()
    assert imu.update_inputs(np.array(m, dtype=float), 0.0) == imu.update(m, 0.0)


@pytest.mark.parametrize("bad", [np.zeros(L.N_VECTOR - 1), np.zeros(len(FIELDS), np.float32), np.zeros((2, 21))])
def test_a_vector_the_kernels_would_read_beyond_is_refused(bad):
    """The compiled kernels check no bounds: a short, narrow or 2-D vector is refused on binding."""
    from palsctl.estimation.kalman import from_calibration
    for estimator in (CAL.inputs.fresh(), from_calibration(CAL)):
        with pytest.raises(ValueError, match="input vector"):
            estimator.update_inputs(bad, 0.0)
