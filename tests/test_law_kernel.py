"""The laws', the gate's and the control step's kernels
(palsctl.control.law_kernel) compiled against the same source interpreted,
and the classes around them against the object code they replaced
(tests/law_oracle.py).

The compiled kernels are the wheel's Cython extension (present after ``pip
install`` or ``setup.py build_ext --inplace``) and numba's compilation of the
same functions (``NUMBA_HELPERS``); each is held to the interpreted
source to 1e-9 over random parameter sets (both feedforward models, the PID's
gains) and random input sequences chained over cycles: saturation flags on
and off, non-finite accelerations, ride heights and proposals, scales beyond
0..1 and NaN, crossfade weights, stalls' long dt; the step kernel over chained
cycles of rung changes, lost-corner masks and re-allocation. A stale extension (the .py
edited, not rebuilt) fails here too: its functions take other arguments or
give other numbers."""

import math
import types
from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import law_oracle
from palsctl.control import law_kernel
from palsctl.control.controller import Controller, LawInputs
from palsctl.control.feedforward import default_calibration_path, load_calibration
from palsctl.control.gains import PID, AttitudeGains
from palsctl.control.gate import Gate, gate
from palsctl.control.inputs import FIELDS, ControllerInputs
from palsctl.control.virtual_arb import VirtualAntiRollBar
from source_first import interpreted

CAL = load_calibration(default_calibration_path(), "pals-suv")
NAN, INF = math.nan, math.inf


K = interpreted(law_kernel)
COMPILED = not law_kernel.__spec__.origin.endswith(".py")


def compiled_kernels():
    """(name, kernels) of each compilation available here: the extension where built, and numba's
    compilation of the source's functions (what a simulation loop compiled whole would call)."""
    out = [("cython", law_kernel)] if COMPILED else []
    try:
        import numba  # noqa: F401
    except ImportError:
        return out
    # numba's compilation as palsctl.compiled does it (helpers callees first), of the interpreted copy's
    # functions, not cached on disk (a cache entry names its module, and this one is not importable)
    from numba import njit
    done = {}
    for fn in dict.fromkeys((*K.NUMBA_HELPERS, K.crossfade, K.step)):
        done[fn.__name__] = njit(error_model="numpy")(
            types.FunctionType(fn.__code__, dict(K.__dict__, **done), fn.__name__))
    out.append(("numba", SimpleNamespace(**done, state=K.state, inputs_outputs=K.inputs_outputs,
                                         gate_array=K.gate_array, bank=K.bank, step_state=K.step_state)))
    return out


KERNELS = compiled_kernels()
needs_compiled = pytest.mark.skipif(not KERNELS, reason="no compiled kernel here (no extension built, no numba)")


def _params(kernel, rng, model):
    """A parameter array: random gains, the calibration's facts, a model (0: none, 1: fitted, 2: steady
    state) with random coefficients near the calibration's scales, random bars."""
    p = kernel.params()
    kernel.pack_gains(p, PID(*rng.uniform(0.0, 3e4, 3), rng.uniform(1.0, 200.0)),
                      PID(*rng.uniform(0.0, 3e4, 3), rng.uniform(1.0, 200.0)))
    kernel.pack_facts(p, CAL.facts)
    if model == 1:
        corners = [law_oracle_corner(rng) for _ in range(4)]
        kernel.pack_fitted(p, corners, rng.uniform(2.0, 9.0))
    elif model == 2:
        kernel.pack_steady_state(p, *rng.uniform(-500.0, 500.0, 3))
    kernel.pack_bar(p, *rng.uniform(0.0, 2e5, 2))
    return p


def law_oracle_corner(rng):
    from palsctl.control.feedforward import CornerFit
    return CornerFit(tuple(rng.normal(0.0, [600.0, 60.0, 6.0])), rng.normal(0.0, 300.0))


def _cycle_inputs(rng, special):
    """One cycle's io inputs (attitude, rates, heights, speed, ax, ay, saturation flags); ``special``:
    a non-finite value in ax, ay or a height (k in 0..5), else none."""
    io = np.zeros(K.NIO)
    io[K.IN_PITCH:K.IN_ROLL_RATE + 1] = rng.normal(0.0, [0.03, 0.05, 0.2, 0.3])
    io[K.IN_HEIGHT:K.IN_HEIGHT + 4] = rng.normal(0.0, 0.03, 4)
    io[K.IN_SPEED] = rng.uniform(0.0, 45.0)
    io[K.IN_AX], io[K.IN_AY] = rng.normal(0.0, [4.0, 8.0])
    io[K.IN_SAT:K.IN_SAT + 4] = rng.choice([-1.0, 0.0, 0.0, 0.0, 1.0], 4)
    if special < 6:
        io[(K.IN_AX, K.IN_AY, K.IN_HEIGHT, K.IN_HEIGHT + 1, K.IN_HEIGHT + 2, K.IN_HEIGHT + 3)[special]] = \
            rng.choice([NAN, INF, -INF])
    return io


def _run_laws(kernel, p, inputs, dts):
    """feedforward_pid and bar over the cycles; every io and state after each."""
    x = kernel.state()
    io = kernel.inputs_outputs()
    out = []
    for cycle, dt in zip(inputs, dts):
        io[:K.OUT_TOTAL] = cycle[:K.OUT_TOTAL]
        kernel.feedforward_pid(p, x, io, dt)
        out.append(np.concatenate((io, x)))
        ok = kernel.bar(p, io)
        out.append(np.append(io[K.OUT_TOTAL:K.OUT_TOTAL + 4], ok))
    return np.concatenate(out)


def _run_gate(kernel, limits, cycles):
    g = kernel.gate_array(limits)
    out = []
    for w, new, old, scale, max_step in cycles:
        kernel.crossfade(g, w, new, old)
        ok = kernel.gate(g, scale, max_step)
        out.append(np.append(g.copy(), ok))
    return np.concatenate(out)


def _close(got, ref):
    """Equal, both NaN, or within 1e-9 relative (1e-9 absolute below 1)."""
    both_nan = np.isnan(got) & np.isnan(ref)
    same = (got == ref) | both_nan
    scale = np.where(np.isfinite(ref), np.abs(ref), 0.0) + 1.0
    with np.errstate(invalid="ignore"):
        return bool(np.all(same | (np.abs(got - ref) / scale < 1e-9)))


@needs_compiled
@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**32 - 1), model=st.sampled_from([0, 1, 2]), cycles=st.integers(1, 40),
       specials=st.lists(st.integers(0, 30), min_size=40, max_size=40))
def test_compiled_laws_match_the_interpreted_source(seed, model, cycles, specials):
    rng = np.random.default_rng(seed)
    p = _params(K, rng, model)
    inputs = [_cycle_inputs(rng, specials[k]) for k in range(cycles)]
    dts = rng.choice([0.002, 0.002, 0.002, 0.004, 0.01], cycles)     # the nominal period, late ones, a stall's
    with np.errstate(all="ignore"):          # the interpreted source on numpy scalars: NaN warns
        ref = _run_laws(K, p, inputs, dts)
    for name, kernel in KERNELS:
        assert _close(_run_laws(kernel, p, inputs, dts), ref), name


@needs_compiled
@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), cycles=st.integers(1, 40),
       scales=st.lists(st.sampled_from([0.0, 0.3, 1.0, 1.0, 1.0, 1.2, -0.1, NAN]), min_size=40, max_size=40),
       bad=st.lists(st.sampled_from([None, None, None, NAN, INF, -INF]), min_size=40, max_size=40))
def test_compiled_gate_matches_the_interpreted_source(seed, cycles, scales, bad):
    rng = np.random.default_rng(seed)
    limits = tuple(rng.uniform(0.0, 300.0, 4))
    plan = []
    for k in range(cycles):
        new = list(rng.normal(0.0, 250.0, 4))
        if bad[k] is not None:
            new[int(rng.integers(4))] = bad[k]
        w = float(rng.choice([0.0, rng.uniform(), 1.0, 1.0, 1.5]))
        plan.append((w, tuple(new), tuple(rng.normal(0.0, 200.0, 4)), scales[k], float(rng.uniform(0.0, 40.0))))
    with np.errstate(all="ignore"):
        ref = _run_gate(K, limits, plan)
    for name, kernel in KERNELS:
        assert _close(_run_gate(kernel, limits, plan), ref), name


# the step kernel's rungs as the control step builds them (the contract's modes: OFF, PID, FF_PID, FF_SS_PID,
# VIRTUAL_ARB): their law kinds and parameter models (0: none, 1: fitted, 2: steady state)
STEP_KINDS = (K.LAW_NONE, K.LAW_PID, K.LAW_FF, K.LAW_FF, K.LAW_BAR)
STEP_MODELS = (0, 0, 1, 2, 0)


def _run_step(kernel, P, setup, plan):
    """``step`` over the cycles of ``plan`` (its arguments per cycle; a cycle that asks to re-allocate gets
    the intent's proposal through ``faded`` from the re-allocation's ``new`` and then ``finish``, as the
    control step does): every state, bank, io and gate array and the answer after each cycle."""
    s = kernel.step_state(*setup)
    X = kernel.bank(len(STEP_KINDS))[1]
    io, g = kernel.inputs_outputs(), kernel.gate_array((150.0, 200.0, 250.0, 300.0))
    out = []
    for v, t, dt, running, rung, mask, inputs_finite, ax, ay, reallocate, scale, new in plan:
        code = kernel.step(s, P, X, io, g, v, t, dt, running, rung, mask, inputs_finite, ax, ay, reallocate, scale)
        if code & K.REALLOCATE:
            for i in range(4):
                g[K.G_PROPOSED + i] = kernel.faded(s[K.S_FADE], new[i], s[K.S_FROM + i])
            code |= int(kernel.finish(s, g, dt, scale))
        out.append(np.concatenate((s, X.ravel(), io, g, [code])))
    return np.concatenate(out)


@needs_compiled
@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**32 - 1), cycles=st.integers(1, 60),
       rungs=st.lists(st.integers(0, 4), min_size=60, max_size=60),
       specials=st.lists(st.integers(0, 60), min_size=60, max_size=60))
def test_compiled_step_matches_the_interpreted_source(seed, cycles, rungs, specials):
    """The control step's kernel (palsctl.runtime.step's cycle after the supervisor) chained over random
    cycles: rung changes and lost-corner masks (crossfades, handovers), not running (the proposal held),
    non-finite inputs (the PID rung's zeroing, the others' refusal), NaN accelerations, re-allocation,
    scales beyond 0..1, late and stalled cycles (the law's dt capped, the gate cleared after the timeout)."""
    rng = np.random.default_rng(seed)
    P = K.bank(len(STEP_KINDS))[0]
    for r, model in enumerate(STEP_MODELS):
        P[r] = _params(K, rng, model)
    max_steps = tuple(rng.uniform(0.5, 40.0, len(STEP_KINDS)))
    setup = (0.002, float(rng.uniform(0.01, 0.1)), 0.02, float(rng.uniform(0.5, 40.0)), STEP_KINDS, max_steps, 0)
    plan, t = [], 0.0
    for k in range(cycles):
        dt = float(rng.choice([0.002, 0.002, 0.002, 0.004, 0.012, 0.03, -0.001]))   # late, stalled, time back
        t += abs(dt)
        v = rng.normal(0.0, 1.0, len(FIELDS)) * 0.1
        v[FIELDS.index("vehicle_speed")] = rng.uniform(0.0, 45.0)
        if specials[k] < len(FIELDS):
            v[specials[k]] = rng.choice([NAN, INF, -INF])
        rung = rungs[k] if rng.uniform() < 0.9 or k == 0 else rungs[k - 1]
        plan.append((v, t, dt, bool(rng.uniform() < 0.85), rung, int(rng.choice([0, 0, 0, 1, 4])),
                     math.isfinite(sum(v.tolist())), *(rng.normal(0.0, [3.0, 6.0]) if rng.uniform() < 0.9
                                                       else (NAN, 1.0)),
                     bool(rng.uniform() < 0.2), float(rng.choice([1.0, 1.0, 0.5, 0.0, 1.3, NAN])),
                     tuple(rng.normal(0.0, 200.0, 4))))
    with np.errstate(all="ignore"):
        ref = _run_step(K, P, setup, plan)
    for name, kernel in KERNELS:
        assert _close(_run_step(kernel, P, setup, plan), ref), name


def test_the_step_kernel_binding_is_the_step():
    """``BoundStep`` (the control step's binding) copies the inputs tuple into its vector and runs ``step``:
    the same arrays and answers as ``step`` on that vector."""
    rng = np.random.default_rng(7)
    P = law_kernel.bank(len(STEP_KINDS))[0]
    for r, model in enumerate(STEP_MODELS):
        P[r] = _params(K, rng, model)
    setup = (0.002, 0.04, 0.02, 20.0, STEP_KINDS, (20.0, 20.0, 20.0, 20.0, 8.0), 0)
    arrays = [(law_kernel.step_state(*setup), P.copy(), law_kernel.bank(5)[1], law_kernel.inputs_outputs(),
               law_kernel.gate_array((250.0,) * 4), np.zeros(len(FIELDS))) for _ in range(2)]
    bound = law_kernel.BoundStep(*arrays[1])
    for k in range(200):
        m = ControllerInputs(*rng.normal(0.0, 0.1, len(FIELDS)).tolist())
        rung = (1, 2, 3, 4)[k // 50]
        args = (k * 0.002, 0.002, True, rung, 0, True, 1.0, 2.0, False, 1.0)
        s, P1, X, io, g, v = arrays[0]
        v[:] = m
        want = law_kernel.step(s, P1, X, io, g, v, *args)
        assert bound.cycle(m, *args) == want
        assert all(np.array_equal(a, b, equal_nan=True) for a, b in zip(*arrays))
        assert bound.torque() == tuple(g[K.G_LAST:K.G_LAST + 4])
        total, ff, pid, ax, ay, valid, arb = bound.output()
        assert valid and total == tuple(io[K.OUT_TOTAL:K.OUT_TOTAL + 4]) == bound.intent()
        assert arb == (total if rung == 4 else (0.0,) * 4)


class GivenAccelerations:
    """The estimator of a law whose accelerations always come with its inputs (the step's shared one)."""

    def reset(self):
        pass


def _m(rng, special):
    """Random ControllerInputs; ``special`` < 21 puts a non-finite value in that field."""
    v = rng.normal(0.0, 1.0, 21) * np.array([3, 6, 1, .3, .2, .2, .04, .03, .03, .03, .03, .03, 2, 1, 1, 1, 10,
                                              50, 50, 50, 50])
    v[16] = abs(v[16]) + 5.0
    v[2] += 9.81
    if special < 21:
        v[special] = rng.choice([NAN, INF])
    return ControllerInputs(*v.tolist())


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**32 - 1), mode=st.sampled_from(["PID", "FF_PID", "FF_SS_PID"]),
       specials=st.lists(st.integers(0, 120), min_size=60, max_size=60),
       bad_accel=st.lists(st.booleans(), min_size=60, max_size=60))
def test_the_laws_and_the_gate_give_the_object_codes_torques(seed, mode, specials, bad_accel):
    """Controller, VirtualAntiRollBar and the gate (kernels, compiled where built) against the object
    code they replaced, chained through the gate's saturation flags: exactly the same numbers."""
    rng = np.random.default_rng(seed)
    gains = AttitudeGains(PID(*rng.uniform(0.0, 3e4, 3), rng.uniform(1.0, 200.0)),
                          PID(*rng.uniform(0.0, 3e4, 3), rng.uniform(1.0, 200.0)))
    law = Controller(mode, CAL, 0.002, {mode: gains}, estimator=GivenAccelerations())
    model = {"FF_PID": CAL.fitted, "FF_SS_PID": CAL.steady_state}.get(mode)
    delta = {"FF_PID": law_oracle.fitted_delta_fz, "FF_SS_PID": law_oracle.steady_state_delta_fz}.get(mode)
    ref = law_oracle.Law(gains, CAL.facts, model, delta)
    bar = VirtualAntiRollBar(CAL.facts, 1.5)
    limits = tuple(rng.uniform(50.0, 300.0, 4))
    g = Gate(limits)
    last, sat = (0.0,) * 4, (0, 0, 0, 0)
    for k in range(60):
        m = _m(rng, specials[k])
        accel = (NAN, 1.0) if bad_accel[k] and rng.uniform() < 0.2 else tuple(rng.normal(0.0, [3.0, 6.0]))
        dt = float(rng.choice([0.002, 0.004, 0.01]))
        out = law.update(LawInputs(m, accel, sat), dt)
        want = ref.update(m, accel, dt, sat)
        if want is None:
            assert not out.valid and out.total == (0.0,) * 4
        else:
            assert out.valid and (out.total, out.ff, out.pid) == want
            assert (out.ax, out.ay) == (accel if model is not None else (0.0, 0.0))
        assert law.pid.integral == ref.pid.integral
        heights = (m.height_fl, m.height_fr, m.height_rl, m.height_rr)
        b = bar.update(LawInputs(m), dt)
        if math.isfinite(sum(heights)):
            assert b.valid and b.total == law_oracle.bar_torques(CAL.facts, bar.stiffness, heights) == b.arb
        else:
            assert not b.valid and b.total == (0.0,) * 4
        w = float(rng.choice([0.3, 1.0]))
        proposed = out.total
        scale = float(rng.choice([1.0, 0.5, NAN]))
        g.propose(w, proposed, b.total)
        got = g.run(scale, 20.0)
        want_gate = law_oracle.gate(law_oracle.crossfade(w, proposed, b.total), scale, limits, last, 20.0)
        assert got == want_gate == gate(law_oracle.crossfade(w, proposed, b.total), scale, limits, last, 20.0)
        last, _, sat = got


def test_the_extension_has_the_sources_functions_and_layout():
    """The extension, where built, is the .py's: the same layout (a stale one after a layout edit
    reads the wrong slots: the equivalence tests above fail) and the same functions."""
    if not COMPILED:
        pytest.skip("law_kernel's extension is not built here")
    names = ("pid", "delta_fz", "feedforward_pid", "bar", "gate", "crossfade", "leverage", "BoundLaw", "BoundGate",
             "params", "state", "inputs_outputs", "gate_array", "faded", "law_intent", "propose", "finish", "step",
             "BoundStep", "bank", "step_state")
    assert all(hasattr(law_kernel, n) for n in names)
    assert law_kernel.params().shape == (K.NP,) and law_kernel.inputs_outputs().shape == (K.NIO,)
