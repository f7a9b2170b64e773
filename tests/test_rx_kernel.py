"""The receive/send kernel (palsctl.bus.rx_kernel) compiled against the same
source interpreted.

The compiled kernel is the one the wheel builds (Cython, from the .py and its
.pxd; present after ``pip install`` or ``setup.py build_ext --inplace``); where
it is not built, numba's compilation of the free functions that do not call a
second level of helpers (decode, encode, quantise, health, inputs) stands in.
Over random frame sequences -- good frames, corrupted CRCs, wrong DLCs,
repeated, skipped and wild counters, values out of range, values that jump,
gaps that make a message stale -- the compiled receiver gives the same result
per frame, the same state arrays and the same values (to 1e-9: in fact
exactly), health and SI inputs as the interpreted source; encode gives the
same bytes, quantise and decode the same values. A stale extension (the .py
edited, not rebuilt) fails here too."""

import random

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from palsctl.bus import rx_kernel
from palsctl.bus.e2e import CRC_TABLE
from palsctl.bus.receive import Receiver, RxLimits, Transmitter
from palsctl.contract import contract
from source_first import interpreted

C = contract()
CODEC = C.codec
EXPECTED = tuple(s.name for s in CODEC.received_by("PALSCTL"))
SPECS = CODEC.messages


INTERPRETED = interpreted(rx_kernel)
CYTHON = not rx_kernel.__spec__.origin.endswith(".py")


def numba_available():
    try:
        import numba  # noqa: F401
    except ImportError:
        return False
    return True


def leaf_kernels():
    """(name, module-like) of the compiled free functions that call at most one level of helpers."""
    if CYTHON:
        return [("cython", rx_kernel)]
    if not numba_available():
        return []
    from types import SimpleNamespace

    from palsctl.compiled import compiled
    k = rx_kernel
    return [("numba", SimpleNamespace(decode=compiled(k.decode), encode=compiled(k.encode, (k.to_raw, k.crc)),
                                      quantise=compiled(k.quantise, (k.to_raw,)),
                                      health=compiled(k.health, (k.stale,)), inputs=compiled(k.inputs)))]


LEAVES = leaf_kernels()


def _receivers():
    """The daemon's receiver, once on the compiled kernel and once on the interpreted one."""
    pair = []
    for module in (rx_kernel, INTERPRETED):
        rx = Receiver(CODEC, EXPECTED, RxLimits(5.0, 2, 3), C.ranges, C.steps)
        inputs = _input_arrays(rx)
        rx.kernel = module.Receive(rx.lay, rx.layf, rx.msg, CRC_TABLE, rx.chk, rx.chkf, rx.st, rx.tim, rx.val,
                                   rx.work, 2, 3, rx._hout, *inputs)
        rx._receive, rx.inputs = rx.kernel.receive, rx.kernel.inputs
        rx.kernel_inputs = inputs[-1]
        pair.append(rx)
    return pair


def _input_arrays(rx):
    rows, messages, factors, fills = [], [], [], []
    for s in C.inputs:
        state = rx.states[s.message]
        rows.append(state.rows.start + state.spec.signals.index(s.signal))
        messages.append(state.index)
        factors.append(s.factor)
        fills.append(0.0 if s.message == "Steering" else np.nan)
    return (np.array(rows, np.int64), np.array(messages, np.int64), np.array(factors), np.array(fills),
            np.zeros(len(rows)))


def _frames(rng: random.Random, n: int):
    """(name, data, dt) of a random frame sequence with every kind of fault."""
    tx = Transmitter(CODEC)
    out = []
    for _ in range(n):
        name = rng.choice(EXPECTED)
        spec = CODEC.spec(name)
        kind = rng.randrange(10)
        values = {}
        for sig in spec.signals:
            lo, hi = spec.limits[sig]
            # near the last value, anywhere in the DBC range, or a jump
            values[sig] = rng.choice([0.0, lo, hi, rng.uniform(lo, hi), rng.uniform(-1.0, 1.0)])
        data = bytearray(tx.payload(name, values))
        if kind == 0:
            data[rng.randrange(8)] ^= 1 << rng.randrange(8)              # corrupted: CRC (or a counter flip)
        elif kind == 1:
            data = data[:rng.randrange(8)] if rng.random() < 0.5 else data + b"\0"   # wrong DLC
        elif kind == 2:
            data[1] = (data[1] & 0xF0) | rng.randrange(16)              # any counter, CRC made valid
            data[0] = INTERPRETED.crc(CRC_TABLE, spec.data_id, bytes(data))
        elif kind == 3:
            out.append((name, bytes(data), rng.choice([0.0, 0.001])))    # the same frame twice: repeated
        elif kind == 4:
            tx.next_counter(name)                                       # a frame lost
        dt = rng.choice([0.0, 0.001, 0.002, 0.002, 0.01, 0.5])          # 0.5 s: stale
        out.append((name, bytes(data), dt))
    return out


def _state(rx, t):
    """Everything the kernel keeps or computes: state counts, times, values, health, SI inputs."""
    rx.kernel.health(t)
    rx.inputs()
    return rx.st.copy(), rx.tim.copy(), rx.val.copy(), rx._hout.copy(), rx.kernel_inputs.copy()


@pytest.mark.skipif(not CYTHON, reason="the compiled receiver is the Cython extension (not built here)")
@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, 300))
def test_the_compiled_receiver_matches_the_interpreted_source(seed, n):
    compiled, interpreted = _receivers()
    t = 0.0
    for name, data, dt in _frames(random.Random(seed), n):
        t += dt
        fid = CODEC.spec(name).frame_id
        assert compiled.on_frame(fid, data, t) == interpreted.on_frame(fid, data, t), (name, data.hex())
        (st_c, tim_c, val_c, h_c, in_c), (st_i, tim_i, val_i, h_i, in_i) = _state(compiled, t), _state(interpreted, t)
        assert np.array_equal(st_c, st_i) and np.array_equal(h_c, h_i)
        for a, b in ((tim_c, tim_i), (val_c, val_i), (in_c, in_i)):
            assert np.allclose(a, b, rtol=1e-9, atol=1e-9, equal_nan=True)
    assert compiled.health(t).messages == interpreted.health(t).messages


@pytest.mark.skipif(not CYTHON, reason="the compiled receiver is the Cython extension (not built here)")
@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, 60))
def test_the_batch_path_matches_the_interpreted_source(seed, n):
    """``on_values`` (decoded values, NaN and out-of-range ones included) through both kernels."""
    compiled, interpreted = _receivers()
    rng = random.Random(seed)
    t = 0.0
    for _ in range(n):
        name = rng.choice(EXPECTED)
        spec = CODEC.spec(name)
        values = {s: rng.choice([0.0, float("nan"), spec.limits[s][1] * 1.5, rng.uniform(*spec.limits[s])])
                  for s in spec.signals}
        t += rng.choice([0.0, 0.002, 0.5])
        assert compiled.on_values(name, values, t) == interpreted.on_values(name, values, t)
        assert np.array_equal(compiled.st, interpreted.st)
        assert np.allclose(compiled.val, interpreted.val, rtol=1e-9, atol=1e-9, equal_nan=True)


@pytest.mark.skipif(not LEAVES, reason="no compiled kernel here (no extension built, no numba)")
@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(spec=st.sampled_from(SPECS), data=st.data(), counter=st.integers(0, 14),
       payload=st.binary(min_size=8, max_size=8))
def test_compiled_encode_decode_quantise_match_the_interpreted_source(spec, data, counter, payload):
    values = np.array([data.draw(st.one_of(st.floats(-1e5, 1e5, allow_nan=False), st.sampled_from(
        [spec.limits[s][0], spec.limits[s][1], 0.5 * spec.layf[i, 0], -0.5 * spec.layf[i, 0],
         float("inf"), -float("inf")]))) for i, s in enumerate(spec.signals)])
    ns = len(values)
    for name, k in LEAVES:
        ref, got = bytearray(8), bytearray(8)
        assert INTERPRETED.encode(spec.lay, spec.layf, CRC_TABLE, spec.data_id, 0, ns, values, counter, ref)
        got_arr = np.zeros(8, np.uint8)
        assert k.encode(spec.lay, spec.layf, CRC_TABLE, spec.data_id, 0, ns, values, counter,
                        got if name == "cython" else got_arr)
        assert (bytes(got) if name == "cython" else got_arr.tobytes()) == bytes(ref), name
        q_ref, q_got = np.zeros(ns), np.zeros(ns)
        INTERPRETED.quantise(spec.layf, 0, ns, values, q_ref)
        k.quantise(spec.layf, 0, ns, values, q_got)
        assert np.array_equal(q_ref, q_got), name
        d_ref, d_got = np.zeros(ns), np.zeros(ns)
        INTERPRETED.decode(spec.lay, spec.layf, 0, ns, payload, d_ref)
        k.decode(spec.lay, spec.layf, 0, ns, payload if name == "cython" else np.frombuffer(payload, np.uint8), d_got)
        assert np.array_equal(d_ref, d_got), name
        nan = values.copy()
        nan[0] = float("nan")
        assert not k.encode(spec.lay, spec.layf, CRC_TABLE, spec.data_id, 0, ns, nan, counter,
                            got if name == "cython" else got_arr), "a NaN is never encoded"


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(0, 200))
def test_the_health_figures_agree_with_the_messages(seed, n):
    """Health's kernel figures (invalid_mask, is_valid, accepted, range_errors_of,
    the totals) say what its per-message healths say, for a receiver's snapshot
    and for a Health built from the messages; the snapshot does not move with
    later frames."""
    rx = Receiver(CODEC, EXPECTED, RxLimits(5.0, 2, 3), C.ranges, C.steps)
    t = 0.0
    frames = _frames(random.Random(seed), n)
    for name, data, dt in frames:
        t += dt
        rx.on_frame(CODEC.spec(name).frame_id, data, t)
    h = rx.health(t)
    for name, data, dt in frames:                # later frames: the snapshot stays what it was
        rx.on_frame(CODEC.spec(name).frame_id, data, t + dt)
    for health in (h, type(h)(h.t, dict(h.messages), h.unknown_ids, h.unexpected)):
        msgs = health.messages
        assert health.invalid() == tuple(m for m in EXPECTED if not msgs[m].valid)
        for name in EXPECTED:
            m = msgs[name]
            assert health.is_valid(name) == m.valid
            assert (health.accepted(name), health.range_errors_of(name)) == (m.accepted, m.range_errors)
        assert health.crc_errors == sum(m.crc_errors for m in msgs.values())
        assert health.counter_errors == sum(m.counter_errors for m in msgs.values())
        assert health.range_errors == sum(m.range_errors for m in msgs.values())
        assert not health.is_valid("Rocker_Torque_Cmd"), "not expected: never valid"
    twin = Receiver(CODEC, EXPECTED, RxLimits(5.0, 2, 3), C.ranges, C.steps)     # the same frames, no more
    t = 0.0
    for name, data, dt in frames:
        t += dt
        twin.on_frame(CODEC.spec(name).frame_id, data, t)
    assert h.messages == twin.health(t).messages


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, 40))
def test_values_quantised_in_the_receiver_are_the_codecs(seed, n):
    """``on_values(..., quantise=True)`` (the batch's bus in one kernel pass)
    leaves the receive states where quantise_spec then on_values leaves them."""
    fused = Receiver(CODEC, EXPECTED, RxLimits(5.0, 2, 3), C.ranges, C.steps)
    apart = Receiver(CODEC, EXPECTED, RxLimits(5.0, 2, 3), C.ranges, C.steps)
    rng = random.Random(seed)
    t = 0.0
    for _ in range(n):
        name = rng.choice(EXPECTED)
        spec = CODEC.spec(name)
        values = {s: rng.choice([0.0, spec.limits[s][1] * 1.5, rng.uniform(*spec.limits[s]), rng.uniform(-1, 1)])
                  for s in spec.signals}
        t += rng.choice([0.0, 0.002, 0.5])
        assert fused.on_values(name, values, t, quantise=True) == apart.on_values(name, CODEC.quantise_spec(spec, values), t)
        assert np.array_equal(fused.st, apart.st) and np.array_equal(fused.val, apart.val)
        assert fused.values(name) == apart.values(name)
    with pytest.raises(ValueError):
        fused.on_values(name, dict(values, **{spec.signals[0]: float("nan")}), t, quantise=True)


def _batch_receivers():
    """The batch's receiver (palsctl.runtime.batch) on the compiled and on the
    interpreted kernel, each with the batch's sensor schedule bound."""
    from palsctl.runtime.batch import BatchController

    pair = []
    for module in (rx_kernel, INTERPRETED):
        b = BatchController()
        rx = b.reader.rx
        rx.kernel = module.Receive(rx.lay, rx.layf, rx.msg, CRC_TABLE, rx.chk, rx.chkf, rx.st, rx.tim, rx.val,
                                   rx.work, rx.limits.max_delta, rx.limits.counter_fail_limit, rx._hout,
                                   *rx.input_arrays)
        rx.kernel.bind_offers(*b.offers)
        b._offer_due = rx.kernel.offer_due
        pair.append(b)
    return pair


@pytest.mark.skipif(not CYTHON, reason="the compiled receiver is the Cython extension (not built here)")
@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, 120))
def test_the_batch_schedule_matches_the_interpreted_source(seed, n):
    """``offer_due`` (the batch's sensor messages due at t, values from the
    sample vector, NaN, out-of-range and jumping values, messages withheld)
    through both kernels: the same result, schedule and receive states."""
    from palsctl.control.inputs import FIELDS

    compiled, interpreted = _batch_receivers()
    rng = random.Random(seed)
    withheld = {m: rng.choice([0.0, 0.05]) for m in rng.sample(C.input_messages, rng.randrange(3))}
    compiled.withheld = interpreted.withheld = withheld
    t = 0.0
    for _ in range(n):
        t += rng.choice([0.002, 0.002, 0.004, 0.0005, 0.3])
        sample = np.array([rng.choice([0.0, rng.uniform(-1.0, 1.0), rng.uniform(-50.0, 50.0)]) for _ in FIELDS])
        if rng.random() < 0.05:
            sample[rng.randrange(len(FIELDS))] = np.nan
        for b in (compiled, interpreted):
            b._sample[:] = sample
        got = compiled._offer_due(t, 1e-6)
        assert got == interpreted._offer_due(t, 1e-6)
        a, b = compiled.reader.rx, interpreted.reader.rx
        assert np.array_equal(compiled._times, interpreted._times)
        assert np.array_equal(a.st, b.st) and np.array_equal(a.val, b.val, equal_nan=True)
        assert np.array_equal(a.tim, b.tim, equal_nan=True)


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, 120))
def test_the_batch_schedule_delivers_what_on_values_would(seed, n):
    """The batch's sensor messages through ``offer_due`` leave the receive
    states exactly where the message-by-message ``on_values(..., quantise=True)``
    of ``contract.message_to_bus`` leaves them, each message on its DBC cycle
    time from t = 0 (Actuator_Health: left to the caller, its bit set)."""
    from palsctl.control.inputs import ControllerInputs
    from palsctl.runtime.batch import BatchController
    from palsctl.runtime.step import GRID_EPS

    b = BatchController()
    ref = Receiver(CODEC, EXPECTED, RxLimits(b.config.safety.stale_periods, b.config.safety.max_counter_delta),
                   C.ranges, C.steps)
    due = {s.name: 0.0 for s in b._send}
    rng = random.Random(seed)
    t = 0.0
    for _ in range(n):
        t += rng.choice([0.002, 0.002, 0.004, 0.0005])
        m = ControllerInputs._make(rng.choice([0.0, rng.uniform(-1.0, 1.0), rng.uniform(-50.0, 50.0)])
                                   for _ in ControllerInputs._fields)
        b._sample[:] = m
        python = b._offer_due(t, GRID_EPS)
        health_due = False
        for spec in b._send:
            if t + GRID_EPS >= due[spec.name]:
                while due[spec.name] <= t + GRID_EPS:
                    due[spec.name] += spec.period
                if spec.name == "Actuator_Health":
                    health_due = True
                else:
                    ref.on_values(spec.name, C.message_to_bus(spec.name, m), t, quantise=True)
        assert bool(python) == health_due and python >= 0
        assert np.array_equal(b.reader.rx.st, ref.st) and np.array_equal(b.reader.rx.val, ref.val)
        assert np.array_equal(b.reader.rx.tim, ref.tim, equal_nan=True)
