"""The safety supervisor's kernel (palsctl.safety_kernel): compiled against the
same source interpreted, and the kernel-backed supervisor against the object
code it replaced (tests/safety_oracle.py), over random cycle sequences with
stale and missing messages, range/CRC/counter errors, non-finite inputs, an
unhealthy estimator, rejected and accepted mode requests, overruns, stalls
(late commands), CAN error states, foreign senders, corner reports (lost,
kept, back), frozen and disagreeing measurements (lost, derated), ladder
transitions, trips and latches.

The compiled kernel is the one the wheel builds (Cython, from the .py and its
.pxd; present after ``pip install`` or ``setup.py build_ext --inplace``) or,
where it is not built, numba's compilation of the same source. A stale
extension (the .py edited, not rebuilt) fails here."""

import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import safety_oracle
from palsctl import safety, safety_kernel, safety_layout as L
from palsctl.bus.receive import Health, MessageHealth, Receiver, RxLimits
from palsctl.config import Config
from palsctl.contract import contract
from palsctl.control.inputs import FIELDS, ControllerInputs
from source_first import interpreted

C = contract()
NAMES = tuple(safety.WATCHED)
RX_NAMES = tuple(s.name for s in C.codec.received_by("PALSCTL"))     # the daemon's health report
FAULT_BITS = (0, C.actuator_mask("OVERTEMP"), C.actuator_mask("CMD_TIMEOUT"), C.actuator_mask("OVERCURRENT"),
              C.actuator_mask("SENSOR"))
MODES = (*C.requestable_modes, "BOGUS")


INTERPRETED = interpreted(safety_kernel)


def compiled_kernel():
    """(name, kernel module) of the compilation available here, or None."""
    if not safety_kernel.__spec__.origin.endswith(".py"):
        return "cython", safety_kernel
    kernel = safety.numba_kernel()
    return None if kernel is None else ("numba", kernel)


COMPILED = compiled_kernel()


def health(rng, bad, missing, ranges, crc):
    msgs = {n: MessageHealth(n, n not in bad, n in bad, True, 0.0, 1, 1, 0, 0, 0, 0, ranges[n])
            for n in NAMES if n not in missing}
    if "IMU_Accel" in msgs:
        msgs["IMU_Accel"] = msgs["IMU_Accel"]._replace(crc_errors=crc[0], counter_errors=crc[1])
    return Health(0.0, msgs, 0, 0)


def scenario(seed: int, cycles: int):
    """A random but sticky cycle sequence: conditions hold for a few to a few
    dozen cycles, so that rungs are lost and regained, trips repeat and latch,
    corners disagree long enough to be lost or derated. Yields ("request",
    mode, t) or ("step", kwargs, command)."""
    rng = np.random.default_rng(seed)
    t = 0.0
    bad, missing = set(), set()
    ranges = dict.fromkeys(NAMES, 0)
    crc = [0, 0]
    foreign = 0
    flags = dict(inputs_valid=True, estimator_ok=True, torque_valid=True, can_state="error-active")
    corner = [0, 0, 0, 0]
    offset = [0.0, 0.0, 0.0, 0.0]
    gain = [1.0, 1.0, 1.0, 1.0]               # < 1: a corner short of its command (derated)
    base = [0.0, 0.0, 0.0, 0.0]               # the commands: steady for a while, then elsewhere
    frozen = [None] * 4
    per_corner = True
    overruns = 0
    for _ in range(cycles):
        if rng.random() < 0.08:                        # a message goes stale, missing or comes back
            n = NAMES[rng.integers(len(NAMES))]
            (bad.symmetric_difference_update if rng.random() < 0.8 else missing.symmetric_difference_update)({n})
        if rng.random() < 0.03:
            ranges[NAMES[rng.integers(len(NAMES))]] += 1
        if rng.random() < 0.02:
            crc[rng.integers(2)] += 1
        if rng.random() < 0.01:
            foreign += int(rng.integers(1, 4))
        if rng.random() < 0.04:
            key = ("inputs_valid", "estimator_ok", "torque_valid")[rng.integers(3)]
            flags[key] = not flags[key] if not flags[key] else rng.random() < 0.5
        if rng.random() < 0.02:
            flags["can_state"] = ("error-active", "error-passive", "bus-off")[rng.integers(3)]
        if rng.random() < 0.03:
            overruns = int(rng.integers(0, 8))
        if rng.random() < 0.05:                        # a corner's report changes
            corner[rng.integers(4)] = int(FAULT_BITS[rng.integers(len(FAULT_BITS))]) if rng.random() < 0.6 else 0
        if rng.random() < 0.01:
            per_corner = not per_corner
        if rng.random() < 0.04:                        # a corner's measurement drifts off, or back
            offset[rng.integers(4)] = float(rng.choice([0.0, 0.0, 60.0, -80.0, 200.0, -400.0]))
        if rng.random() < 0.03:
            gain[rng.integers(4)] = float(rng.choice([1.0, 1.0, 0.5, 0.3, 0.0]))
        if rng.random() < 0.05:
            base[rng.integers(4)] = float(rng.choice([-250.0, -150.0, 0.0, 150.0, 250.0]))
        if rng.random() < 0.02:                        # one freezes, or answers again
            i = rng.integers(4)
            frozen[i] = None if frozen[i] is not None else float(rng.normal(0.0, 50.0))
        if rng.random() < 0.02:
            yield "request", MODES[rng.integers(len(MODES))], t
        dt = 0.002 if rng.random() > 0.02 else float(rng.choice([0.0, 0.004, 0.018, 0.03, 0.2]))  # stalls
        t += dt
        command = tuple(float(b + x) for b, x in zip(base, rng.normal(0.0, 5.0, 4)))
        measured = None
        if "Actuator_Status" not in bad | missing:
            measured = tuple(frozen[i] if frozen[i] is not None else
                             round(gain[i] * command[i] + offset[i] + float(rng.normal(0.0, 0.3)), 1)
                             for i in range(4))
            if rng.random() < 0.01:
                measured = (300.0, *measured[1:])      # pinned at full scale: saturated, not frozen
        reports = tuple(corner) if per_corner and "Actuator_Health" not in bad | missing else None
        act = 0
        for bits in corner:
            act |= bits
        yield "step", dict(t=t, dt=dt, health=health(rng, bad, missing, ranges, crc), **flags,
                           actuator_faults=act, overruns_last_s=overruns, foreign_frames=foreign,
                           corner_faults=reports, measured=measured,
                           measured_new=bool(rng.random() < 0.2 or measured is None)), command


def _supervisors(module, calibrated, requested, **cfg):
    s = replace(Config().safety, **cfg)
    return module.Supervisor.from_config(s, Config().loop.period, calibrated, requested)


def _run(sup, events):
    """Each step's (state, mode, scale, faults, events, lost, derated), the supervisor fed ``events``."""
    out = []
    for kind, a, b in events:
        if kind == "request":
            out.append(("request", sup.request_mode(a, b, "test")))
            continue
        d = sup.step(**a)
        sup.corners.note_command(b)
        out.append((d.state.name, d.mode, d.scale, int(d.faults),
                    tuple((e.t, e.level, e.message, e.kind) for e in d.events),
                    dict(sup.corners.lost), dict(sup.corners.derated), sup.corners.mask, sup.rung))
    return out


CASE = dict(seed=st.integers(0, 2**32 - 1), calibrated=st.booleans(),
            requested=st.sampled_from(C.requestable_modes), recovery=st.integers(1, 20),
            latch=st.integers(1, 4), window=st.sampled_from([0.1, 0.5, 10.0]))


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(**CASE)
def test_the_supervisor_decides_as_the_object_code_it_replaced(seed, calibrated, requested, recovery, latch,
                                                                window):
    events = list(scenario(seed, 1500))
    cfg = dict(recovery_cycles=recovery, latch_trips=latch, latch_window_s=window)
    if requested in ("FF_PID", "FF_SS_PID") and not calibrated:
        requested = "PID"
    ref = _run(_supervisors(safety_oracle, calibrated, requested, **cfg), events)
    got = _run(_supervisors(safety, calibrated, requested, **cfg), events)
    for k, (a, b) in enumerate(zip(ref, got)):
        assert a == b, (k, a, b)


def _arrays(sup):
    return (sup._si.copy(), sup._sf.copy(), sup.corners._ci.copy(), sup.corners._cf.copy())


@pytest.mark.skipif(COMPILED is None, reason="no compiled kernel here (no extension built, no numba)")
@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(**CASE)
def test_the_compiled_kernel_matches_the_interpreted_source(seed, calibrated, requested, recovery, latch, window):
    """Cycle by cycle, every slot of the four arrays: integers equal, floats to
    1e-9 relative (NaN where NaN), and the same decisions."""
    events = list(scenario(seed, 600))
    cfg = dict(recovery_cycles=recovery, latch_trips=latch, latch_window_s=window)
    if requested in ("FF_PID", "FF_SS_PID") and not calibrated:
        requested = "PID"
    ref, got = _supervisors(safety, calibrated, requested, **cfg), _supervisors(safety, calibrated, requested, **cfg)
    ref.bind(INTERPRETED)
    got.bind(COMPILED[1])
    for item in events:
        a, b = _run(ref, [item]), _run(got, [item])
        assert a == b, (COMPILED[0], item)
        for x, y in zip(_arrays(ref), _arrays(got)):
            if x.dtype.kind == "i":
                assert np.array_equal(x, y), COMPILED[0]
            else:
                assert np.array_equal(np.isnan(x), np.isnan(y))
                ok = ~np.isnan(x) & np.isfinite(x)
                assert np.all(np.abs(x[ok] - y[ok]) <= 1e-9 * (np.abs(x[ok]) + 1.0)), COMPILED[0]
                assert np.array_equal(x[~ok & ~np.isnan(x)], y[~ok & ~np.isnan(x)])


def test_the_scenarios_reach_the_edges():
    """The random sequences are worth their name: across a few seeds they see
    every state, every rung, trips that latch, corners lost each way, derated
    and back, stalls and foreign senders."""
    seen = set()
    for seed in range(12):
        sup = _supervisors(safety, True, "FF_PID", recovery_cycles=5, latch_trips=2, latch_window_s=10.0)
        for row in _run(sup, list(scenario(seed, 1500))):
            if row[0] == "request":
                continue
            state, mode, _, faults, events = row[:5]
            seen |= {state, mode} | {n for n in safety.fault_names(faults)}
            for _, _, message, _ in events:
                for key in ("latched out", "stopped answering", "reported", "back:", "derated to", "against commands",
                            "kept out", "foreign sender", "rung "):
                    if key in message:
                        seen.add(key)
    wanted = {"INIT", "ACTIVE", "DEGRADED", "SAFE", "FAULT", "FF_PID", "PID", "VIRTUAL_ARB", "LATE_COMMAND",
              "LATCHED", "FOREIGN_SENDER", "latched out", "stopped answering", "reported", "back:", "derated to",
              "against commands", "kept out", "foreign sender", "rung "}
    assert wanted <= seen, wanted - seen


def test_a_corner_lost_from_outside_is_lost_to_the_kernel():
    """``CornerMonitor.lose`` (the study's oracles) reaches the kernel: the supervisor sees the corner gone."""
    sup = _supervisors(safety, True, "PID", recovery_cycles=1)
    h = Health(0.0, {n: MessageHealth(n, True, False, True, 0.0, 1, 1, 0, 0, 0, 0, 0) for n in NAMES}, 0, 0)
    for k in range(5):
        sup.step(k * 0.002, 0.002, h, True)
    sup.corners.lose(2, "known (oracle)")
    d = sup.step(0.012, 0.002, h, True)
    assert safety.Fault.ACTUATOR_FAULT in d.faults and sup.corners.mask == 4 and d.state.name == "DEGRADED"
    assert d.scale > 0.0, "the torque is kept"


def finite_where_valid(m, health) -> bool:
    """The inputs-valid flag as the control step computed it before the kernel
    (every input of a message valid in the report finite): the reference."""
    msgs = health.messages
    return all(math.isfinite(getattr(m, s.field)) for s in C.inputs if s.message in msgs and msgs[s.message].valid)


def report_of(order, present, valid) -> Health:
    """A hand-built report of the receiver's messages in ``order``, those ``present``, each ``valid`` or stale."""
    return Health(0.0, {n: MessageHealth(n, v, not v, True, 0.0, 1, 1, 0, 0, 0, 0, 0)
                        for n, p, v in zip(order, present, valid) if p}, 0, 0)


VALUE = st.one_of(st.floats(-1e3, 1e3), st.sampled_from([math.nan, math.inf, -math.inf]))


@settings(max_examples=300, deadline=None)
@given(order=st.permutations(RX_NAMES), present=st.lists(st.booleans(), min_size=9, max_size=9),
       valid=st.lists(st.booleans(), min_size=9, max_size=9),
       values=st.lists(VALUE, min_size=len(FIELDS), max_size=len(FIELDS)))
def test_inputs_valid_is_every_input_of_a_valid_message_finite(order, present, valid, values):
    """``safety_kernel.inputs_valid`` (through ``Supervisor.inputs_valid``) over
    reports of any order and subset of the receiver's messages, valid or not,
    and inputs with NaN and infinities anywhere: the reference's answer,
    interpreted and compiled alike."""
    h, m = report_of(order, present, valid), ControllerInputs(*values)
    want = finite_where_valid(m, h)
    sup = _supervisors(safety, True, "PID")
    for kernel in (INTERPRETED,) + ((COMPILED[1],) if COMPILED else ()):
        sup.bind(kernel)
        assert sup.inputs_valid(m, h) is want, kernel


def test_the_decision_is_the_last_one_while_nothing_changes():
    """A cycle that changes nothing in the Decision (state, mode, fault bits,
    scale, no event) returns the previous one itself; a change -- the scale
    ramping, a fault bit, an event -- a new one."""
    sup = _supervisors(safety, True, "PID", recovery_cycles=1)
    h = report_of(RX_NAMES, [True] * 9, [True] * 9)
    t = 0.0
    ds = []
    for _ in range(40):                         # INIT -> ACTIVE, the scale ramping up to 1 over 0.04 s
        t += 0.002
        ds.append(sup.step(t, 0.002, h, True))
    assert ds[-1].state.name == "ACTIVE" and ds[-1].scale == 1.0
    ramp = [d for d in ds if 0.0 < d.scale < 1.0]
    assert len(ramp) > 10 and len({id(d) for d in ramp}) == len(ramp), "every step of the ramp its own Decision"
    assert ds[-1] is ds[-2] is ds[-10], "the steady cycle's Decision is the previous one"
    t += 0.002
    d = sup.step(t, 0.002, h, True, estimator_ok=False)          # a fault bit
    assert d is not ds[-1] and safety.Fault.ESTIMATOR in d.faults
    t += 0.002
    assert sup.step(t, 0.002, h, True, estimator_ok=False) is d
    t += 0.002
    back = sup.step(t, 0.002, h, True)
    assert back is not d and back == ds[-1]
    sup.request_mode("BOGUS", t, "test")                          # a refused request: an event, a fault bit
    t += 0.002
    refused = sup.step(t, 0.002, h, True)
    assert refused.events and safety.Fault.MODE_REJECTED in refused.faults
    t += 0.002
    after = sup.step(t, 0.002, h, True)
    assert after is not refused and after == back, "an event is never handed on twice"


@pytest.mark.parametrize("kernel", [safety_kernel, INTERPRETED], ids=["as-imported", "interpreted"])
def test_the_kernel_reads_the_receivers_own_arrays(kernel):
    """What a fused cycle relies on: ``cycle`` and ``inputs_valid`` handed the
    receiver's own health report (``hout``) and input vector decide as
    ``Supervisor.step`` and ``Supervisor.inputs_valid`` do on the cycle's Health
    snapshot (every slot of the arrays alike), the receiver fed messages that
    arrive on their periods, fall silent and come back, and carry values out
    of range; the vector with NaN anywhere now and then."""
    rng = np.random.default_rng(7)
    rx = Receiver.for_node(C.codec, "PALSCTL", RxLimits(), C.ranges, C.steps)
    inp = C.bind_inputs(rx, set(C.input_messages) - set(safety.REQUIRED))
    snapshot, direct = (_supervisors(safety, True, "FF_PID", recovery_cycles=3) for _ in range(2))
    snapshot.bind(kernel)
    direct.watch(rx.expected)
    flags = L.IN_ESTIMATOR_OK | L.IN_TORQUE_VALID
    silent, seen = set(), set()
    t = 0.0
    for cycle in range(2000):
        t += 0.002
        if rng.random() < 0.02:
            silent ^= {rx.expected[rng.integers(len(rx.expected))]}
        for name, state in rx.states.items():
            if name in silent or cycle % round(state.spec.period / 0.002):
                continue
            values = dict.fromkeys(state.spec.signals, 0.0)
            if rng.random() < 0.01:
                values[state.spec.signals[0]] = 1e4                 # out of range: rejected, counted
            rx.on_values(name, values, t)
        health = rx.health(t)
        rx.inputs()
        if rng.random() < 0.2:
            inp[rng.integers(len(inp))] = math.nan
        valid = snapshot.inputs_valid(ControllerInputs(*inp.tolist()), health)
        assert bool(kernel.inputs_valid(direct._si, inp, rx._hout)) is valid
        d = snapshot.step(t, 0.002, health, valid)
        r = int(kernel.cycle(direct._si, direct._sf, direct.corners._ci, direct.corners._cf, rx._hout, t, 0.002,
                             0, 0, 0, flags | (L.IN_VALID if valid else 0)))
        assert r & L.LOW32 == int(d.faults), cycle
        for a, b in zip(_arrays(snapshot), _arrays(direct)):
            assert np.array_equal(a, b, equal_nan=True), cycle
        seen |= {d.state.name, d.mode, valid} | set(safety.fault_names(int(d.faults)))
    assert {"ACTIVE", "DEGRADED", "SAFE", "FF_PID", "PID", "VIRTUAL_ARB", "INPUT_RANGE", "IMU_STALE", True,
            False} <= seen, seen
