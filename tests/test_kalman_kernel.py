"""The Kalman estimator's kernels (palsctl.estimation.kalman_kernel) compiled
against the same source interpreted -- the predict/update, the model and its
discretisation, and the whole cycle over the input vector (``update``: time
step, start, re-discretisation, inputs, reset, health) -- and the estimator's
steady cycle without allocation.

The compiled kernels are the ones the wheel builds (Cython, from the .py and its
.pxd; present after ``pip install`` or ``setup.py build_ext --inplace``) or,
where it is not built, numba's compilation of the same source (the batch's
fallback); each is held to
the interpreted source to 1e-9 over random states, covariances, speeds, inputs
and measurements, chained over cycles. A stale extension (the .py edited, not
rebuilt) fails here too."""

import math
import tracemalloc

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from palsctl.control.feedforward import default_calibration_path, load_calibration
from palsctl.control.inputs import FIELDS
from palsctl.estimation import kalman_kernel
from palsctl.estimation.kalman import from_calibration
from palsctl.estimation.kalman_layout import MIN_SPEED, N
from helpers import measurements
from source_first import interpreted

CAL = load_calibration(default_calibration_path(), "pals-suv")


INTERPRETED = interpreted(kalman_kernel)


def compiled_kernels():
    """(name, cycle, discretise) of each compilation available here."""
    out = []
    if not kalman_kernel.__spec__.origin.endswith(".py"):
        out.append(("cython", kalman_kernel.cycle, kalman_kernel.discretise))
    try:
        import numba  # noqa: F401
    except ImportError:
        pass
    else:
        # numba's compilation as the batch gets it (the module's own functions; a second module
        # from the same file would share numba's disk cache under another name)
        if kalman_kernel.__spec__.origin.endswith(".py"):
            from palsctl.compiled import compiled
            out.append(("numba", compiled(kalman_kernel.cycle, (kalman_kernel.spd_inverse, kalman_kernel.nonzeros)),
                        compiled(kalman_kernel.discretise)))
    return out


KERNELS = compiled_kernels()
KF = from_calibration(CAL)


def _arrays(rng, v, dt):
    """One cycle's inputs: the model at speed v, a random SPD covariance and
    state, inputs and measurements near the filter's scales."""
    A, B = np.zeros((N, N)), np.zeros((N, 2))
    INTERPRETED.continuous(max(v, MIN_SPEED), KF._p, A, B)
    L = rng.normal(0.0, 0.1, (N, N))
    P = L @ L.T + 1e-4 * np.eye(N)
    x = rng.normal(0.0, 1.0, N)
    u = np.array([rng.normal(0.0, 0.05), rng.normal(0.0, 3.0)])
    z = np.array([rng.normal(0.0, 0.3), rng.normal(0.0, 4.0), rng.normal(0.0, 3.0), v])
    return A, B, x, P, u, z


def _run(cycle, discretise, A, B, x, P, u, z, v, dt, cycles):
    n, nz = N, 4
    F, G = np.zeros((n, n)), np.zeros((n, 2))
    work = (np.zeros(n), np.zeros((n, n)), np.zeros((n, n)), np.zeros((n, nz)), np.zeros((nz, nz)),
            np.zeros((nz, nz)), np.zeros((nz, nz)), np.zeros((n, nz)), np.zeros(nz), np.zeros((n, n + 1), np.int64),
            np.zeros((nz, n + 1), np.int64))
    discretise(dt, A, B, F, G, np.zeros((n, n)), np.zeros((n, n)))
    x, P = x.copy(), P.copy()
    f = KF.f
    d2 = [cycle(v, dt, f.cornering_stiffness_front, f.cornering_stiffness_rear, f.mass, x, P, F, G, u, KF._q,
                KF.meas_cov, KF.H, z, *work) for _ in range(cycles)]
    return np.concatenate((F.ravel(), G.ravel(), x, P.ravel(), d2))


@pytest.mark.skipif(not KERNELS, reason="no compiled kernel here (no extension built, no numba)")
@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**32 - 1), v=st.floats(0.0, 45.0), dt=st.sampled_from([0.001, 0.002, 0.004]),
       cycles=st.integers(1, 5))
def test_compiled_kernels_match_the_interpreted_source(seed, v, dt, cycles):
    args = _arrays(np.random.default_rng(seed), v, dt)
    ref = _run(INTERPRETED.cycle, INTERPRETED.discretise, *args, v, dt, cycles)
    assert np.isfinite(ref).all()
    scale = np.abs(ref) + 1.0
    for name, cycle, discretise in KERNELS:
        got = _run(cycle, discretise, *args, v, dt, cycles)
        assert (np.abs(got - ref) / scale).max() < 1e-9, name


@pytest.mark.skipif(not KERNELS, reason="no compiled kernel here (no extension built, no numba)")
def test_a_covariance_that_is_not_positive_definite_gives_nan_in_every_kernel():
    A, B, x, P, u, z = _arrays(np.random.default_rng(1), 20.0, 0.002)
    P[:] = -np.eye(N)                                   # S = H P H' + R is negative definite
    for name, cycle, discretise in [("interpreted", INTERPRETED.cycle, INTERPRETED.discretise), *KERNELS]:
        out = _run(cycle, discretise, A, B, x, P, u, z, 20.0, 0.002, 1)
        assert math.isnan(out[-1]) and np.isnan(out[-1 - N * N - N:-1 - N * N]).all(), name    # d2 and x


@pytest.mark.skipif(not KERNELS, reason="no compiled kernel here (no extension built, no numba)")
@pytest.mark.parametrize("entry", ["update", "update_inputs"])
def test_the_steady_cycle_allocates_nothing_that_stays(entry):
    """After warm-up the estimator's cycle, compiled (the extension the daemon
    runs where built, else numba's), over ControllerInputs or over the input
    vector, leaves no new memory blocks behind: the block count after 3000
    more cycles equals that after 300. (Interpreted, the loops allocate a
    float per operation: tracing them would take minutes.)"""
    kf = from_calibration(CAL, compiled=True)
    m = measurements(accel_y=4.0, yaw_rate=4.0 / 27.0, vehicle_speed=27.0, steering_wheel_angle=math.radians(20.0))
    if entry == "update_inputs":
        m = np.array(m, dtype=float)
    update = getattr(kf, entry)
    t = 0.0
    for _ in range(200):
        t += 0.002
        update(m, t)
    tracemalloc.start(25)           # deep enough to see palsctl below numpy's frames
    try:
        counts = []
        for n in (300, 3000):
            for _ in range(n):
                t += 0.002
                update(m, t)
            # blocks still held that were allocated anywhere under palsctl's code
            snap = tracemalloc.take_snapshot().filter_traces([tracemalloc.Filter(True, "*/palsctl/*",
                                                                                 all_frames=True)])
            counts.append(len(snap.traces))
            del snap
    finally:
        tracemalloc.stop()
    assert kf.healthy
    assert counts[1] <= counts[0], counts


@pytest.mark.skipif(kalman_kernel.__spec__.origin.endswith(".py"), reason="the extension is not built")
@settings(max_examples=40, deadline=None)
@given(v=st.floats(MIN_SPEED, 60.0))
def test_the_compiled_model_is_the_interpreted_one_bit_for_bit(v):
    """The continuous model (the same divisions and products in C) equals the source's exactly."""
    got, ref = (np.zeros((N, N)), np.zeros((N, 2))), (np.zeros((N, N)), np.zeros((N, 2)))
    kalman_kernel.continuous(v, KF._p, *got)
    INTERPRETED.continuous(v, KF._p, *ref)
    assert np.array_equal(got[0], ref[0]) and np.array_equal(got[1], ref[1])


@settings(max_examples=300, deadline=None)
@given(dt=st.one_of(st.floats(1e-4, 0.05), st.sampled_from([0.001, 0.002, 0.004]).flatmap(
    lambda p: st.integers(-64, 64).map(lambda k: p + k * 2.0**-60))))
def test_the_period_key_rounds_as_python_round(dt):
    """``round5``, the discretised model's key, is Python's ``round(dt, 5)``
    (interpreted and compiled), at random periods and at the loop's nominal
    ones a few ulps off."""
    assert INTERPRETED.round5(dt) == round(dt, 5)
    assert kalman_kernel.round5(dt) == round(dt, 5)


def _vectors(rng, cycles):
    """(t, input vector) per cycle: a drive with the speed crossing the model's
    re-discretisation step and MIN_SPEED, the period jittering, a stall, pedals,
    steering, attitude and IMU noise, and now and then a non-finite input (the
    filter's reset)."""
    out, t = [], 0.0
    speed = rng.uniform(0.0, 40.0)
    for k in range(cycles):
        t += 0.002 * (1.0 + rng.normal(0.0, 0.05)) if rng.random() > 0.02 else rng.uniform(0.02, 0.1)
        speed = max(0.0, speed + rng.normal(0.0, 0.2))
        v = np.zeros(len(FIELDS))
        row = dict(accel_x=rng.normal(0.0, 2.0), accel_y=rng.normal(0.0, 4.0), accel_z=9.81,
                   yaw_rate=rng.normal(0.0, 0.3), roll=rng.normal(0.0, 0.05), pitch=rng.normal(0.0, 0.03),
                   steering_wheel_angle=rng.normal(0.0, 0.5), throttle=rng.uniform(0.0, 1.0),
                   brake=rng.uniform(0.0, 1.0) * (rng.random() < 0.3), vehicle_speed=speed)
        if rng.random() < 0.01:
            row["accel_y"] = math.inf
        for name, x in row.items():
            v[FIELDS.index(name)] = x
        out.append((t, v))
    return out


def _trace(kf, vectors):
    vec = np.zeros(len(FIELDS))         # one array, rewritten each cycle (as the rx kernel's)
    rows = []
    for t, v in vectors:
        vec[:] = v
        ax, ay = kf.update_inputs(vec, t)
        rows.append(np.concatenate(([ax, ay, kf.healthy, kf.nis], kf._s, kf.x, kf.P.ravel(), kf._F.ravel(),
                                    kf._G.ravel(), kf.meas_cov.ravel())))
    return np.array(rows)


def _compiled_filter():
    kf = from_calibration(CAL, compiled=True)
    return None if kf._interpreted else kf


@pytest.mark.skipif(_compiled_filter() is None, reason="no compiled kernel here (no extension built, no numba)")
@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**32 - 1), cycles=st.integers(1, 60))
def test_the_compiled_cycle_over_the_input_vector_matches_the_interpreted_source(seed, cycles):
    """The whole cycle, compiled (the extension where built, else numba), agrees
    with the interpreted source to 1e-9 over random drives: estimate, health,
    NIS, scalar state, state, covariance and the discretised model."""
    vectors = _vectors(np.random.default_rng(seed), cycles)
    ref_kf = from_calibration(CAL)
    ref_kf.run_kernel(INTERPRETED.update, interpreted=True)
    ref, got = _trace(ref_kf, vectors), _trace(_compiled_filter(), vectors)
    assert np.array_equal(got[:, 2], ref[:, 2])                         # healthy, cycle by cycle
    ok = np.isfinite(ref)                                               # NaN after a reset, -inf: no settling time
    assert np.array_equal(got[~ok], ref[~ok], equal_nan=True)
    got, ref = np.where(ok, got, 0.0), np.where(ok, ref, 0.0)
    scale = np.abs(ref).max(axis=0) + 1.0
    assert (np.abs(got - ref) / scale).max() < 1e-9


def test_update_reads_the_fields_update_inputs_reads():
    """``update(m, t)`` is ``update_inputs`` over ``m``'s fields: the same estimate and state."""
    a, b = from_calibration(CAL), from_calibration(CAL)
    m = measurements(accel_y=4.0, yaw_rate=0.15, vehicle_speed=27.0, steering_wheel_angle=0.35, throttle=0.2,
                     accel_x=0.3, roll=0.02, pitch=-0.01)
    vec = np.array(m, dtype=float)
    for k in range(20):
        assert a.update(m, k * 0.002) == b.update_inputs(vec, k * 0.002)
    assert np.array_equal(a.P, b.P) and a.healthy == b.healthy
