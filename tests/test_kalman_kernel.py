"""The Kalman estimator's kernels (palsctl.estimation.kalman_kernel) compiled
against the same source interpreted, and the estimator's steady cycle without
allocation.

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
from palsctl.estimation import kalman, kalman_kernel
from palsctl.estimation.kalman import N, from_calibration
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
            out.append(("numba", compiled(kalman_kernel.cycle, (kalman_kernel.spd_inverse,)),
                        compiled(kalman_kernel.discretise)))
    return out


KERNELS = compiled_kernels()
KF = from_calibration(CAL)


def _arrays(rng, v, dt):
    """One cycle's inputs: the model at speed v, a random SPD covariance and
    state, inputs and measurements near the filter's scales."""
    KF._continuous(max(v, kalman.MIN_SPEED))
    A, B = KF._A.copy(), KF._B.copy()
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
            np.zeros((nz, nz)), np.zeros((nz, nz)), np.zeros((n, nz)), np.zeros(nz))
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
def test_the_steady_cycle_allocates_nothing_that_stays():
    """After warm-up the estimator's cycle, compiled (the extension the daemon
    runs where built, else numba's), leaves no new memory blocks behind: the
    block count after 3000 more cycles equals that after 300. (Interpreted, the
    loops allocate a float per operation: tracing them would take minutes.)"""
    kf = from_calibration(CAL, compiled=True)
    m = measurements(accel_y=4.0, yaw_rate=4.0 / 27.0, vehicle_speed=27.0, steering_wheel_angle=math.radians(20.0))
    t = 0.0
    for _ in range(200):
        t += 0.002
        kf.update(m, t)
    tracemalloc.start(25)           # deep enough to see palsctl below numpy's frames
    try:
        counts = []
        for n in (300, 3000):
            for _ in range(n):
                t += 0.002
                kf.update(m, t)
            # blocks still held that were allocated anywhere under palsctl's code
            snap = tracemalloc.take_snapshot().filter_traces([tracemalloc.Filter(True, "*/palsctl/*",
                                                                                 all_frames=True)])
            counts.append(len(snap.traces))
            del snap
    finally:
        tracemalloc.stop()
    assert kf.healthy
    assert counts[1] <= counts[0], counts
