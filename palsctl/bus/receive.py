"""Receive side of the bus contract (opendbc's MessageState, with E2E profile 1).

Each expected message has one ``MessageState``: the last accepted counter, the
profile 1 classification of every frame, a counter-failure score with hysteresis,
CRC and DLC failure counts, and the time of the last wholly valid frame. Signal
values change only on a frame whose DLC, CRC and counter all pass ("no partial
update"). A frame that passes E2E but carries a value outside its accept range
(the DBC minimum/maximum, or the narrower plausibility limits the contract adds)
is rejected whole and counted per message (``range_errors``): its values never
reach the controller, and a message whose frames keep failing goes stale like a
silent one. Plausibility in time: a frame whose value moved from the last
accepted one by more than the signal's largest change per frame (``steps``,
the contract's physical rate bounds) times the frames the counter says passed
is rejected and counted the same way (a forged or broken frame; no reference
after a wrong sequence or once the message is stale: the next frame in range
is the new reference). Time is passed in; nothing here reads a clock, and nothing raises on
a bad frame -- it is rejected, counted and reflected in ``health``.

The arithmetic is ``rx_kernel``'s (compiled ahead of time where the wheel is
built): the states are flat arrays, one row per expected message and one value
per signal, allocated once and written in place per frame; ``MessageState`` is
a view of a row, ``Health`` the cycle's snapshot of the kernel's summary (its
``invalid_mask``, ``is_valid``, ``accepted``, ``range_errors_of`` and totals
without a Python object per message; ``messages`` built when first read).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import IntEnum
from typing import Mapping, NamedTuple

import numpy as np

from . import rx_kernel as K
from .codec import BusCodec, MessageSpec
from .e2e import CRC_TABLE, CounterStatus

ST = {n: i for i, n in enumerate(K.STATE_COLUMNS)}      # the kernel's columns, by name
TIM = {n: i for i, n in enumerate(K.TIME_COLUMNS)}
H_FLAGS = len(K.HEALTH_COLUMNS)                         # the health summary: totals, then HM_N figures a message
HM_N = len(K.HEALTH_MESSAGE_COLUMNS)
H_RANGE = K.HEALTH_COLUMNS.index("range_errors")
HM_ACCEPTED, HM_RANGE = K.HEALTH_MESSAGE_COLUMNS.index("accepted"), K.HEALTH_MESSAGE_COLUMNS.index("range_errors")
F_VALID, F_STALE, F_COUNTER_OK = 1, 2, 4                 # rx_kernel's flags of a message's health


class FrameResult(IntEnum):
    ACCEPTED = 0
    UNKNOWN_ID = 1
    UNEXPECTED = 2        # in the contract but not expected by this node
    WRONG_DLC = 3
    CRC_ERROR = 4
    COUNTER_INVALID = 5
    REPEATED = 6
    WRONG_SEQUENCE = 7
    OUT_OF_RANGE = 8
    IMPLAUSIBLE_CHANGE = 9    # E2E-valid, in range, but moved further than a real signal can in the frames passed


RESULTS = tuple(FrameResult)        # the kernel's int -> FrameResult, without constructing one per frame


@dataclass(frozen=True)
class RxLimits:
    """Receive policy. ``timeout_periods``: a message is stale after this many of
    its periods without a valid frame. ``max_delta``: largest counter step still
    accepted (profile 1 MaxDeltaCounter). ``counter_fail_limit``: the counter is
    judged bad while its failure score is at or above this (score +1 per counter
    failure, -1 per good frame, saturating at ``2 * limit``)."""

    timeout_periods: float = 5.0
    max_delta: int = 2
    counter_fail_limit: int = 3


def _count(col: str):
    """A MessageState property reading one column of the receiver's state array."""
    j = ST[col]
    return property(lambda self: self._st.item(self.index, j))


class MessageState:
    """One expected message's receive state, as a view of its row of the
    receiver's arrays (the kernel writes them): the counts, the last counter,
    the failure score, the time of the last valid frame and the last accepted
    ``values`` ({signal: DBC value}; the same dict until a frame is accepted)."""

    def __init__(self, receiver: "Receiver", index: int, spec: MessageSpec, ranges, steps):
        self.spec, self.limits, self.ranges, self.steps = spec, receiver.limits, ranges, steps
        self.index = index
        self.rows = slice(receiver.sig0[index], receiver.sig0[index] + len(spec.signals))
        self._st, self._tim, self._val = receiver.st, receiver.tim, receiver.val
        self._values: dict | None = None
        self._values_at = 0                 # accepted count of the frame ``_values`` holds

    frames = _count("frames")
    accepted = _count("accepted")
    crc_errors = _count("crc_errors")
    dlc_errors = _count("dlc_errors")
    counter_errors = _count("counter_errors")      # invalid, repeated and wrong-sequence frames
    lost = _count("lost")                          # frames missing inside accepted gaps
    range_errors = _count("range_errors")          # E2E-valid frames with a value outside its range or moved too far
    change_errors = _count("change_errors")        # ... of them, the ones that moved too far (plausibility in time)
    counter_score = _count("counter_score")

    @property
    def last_counter(self) -> int | None:
        c = self._st.item(self.index, ST["last_counter"])
        return None if c < 0 else c

    @property
    def frames_since(self) -> int | None:
        """Frames since the last accepted one (None: unknown, no reference)."""
        n = self._st.item(self.index, ST["frames_since"])
        return None if n < 0 else n

    @property
    def last_status(self) -> CounterStatus | None:
        c = self._st.item(self.index, ST["last_status"])
        return None if c < 0 else CounterStatus(c)

    @property
    def last_valid_t(self) -> float | None:
        t = self._tim.item(self.index, TIM["last_valid_t"])
        return None if t != t else t

    @property
    def values(self) -> dict | None:
        n = self.accepted
        if n != self._values_at:
            self._values = self.spec.values_of(self._val[self.rows].tolist())
            self._values_at = n
        return self._values

    def stale(self, t: float) -> bool:
        return bool(K.stale(self._tim, self.index, t))

    def counter_ok(self) -> bool:
        return self.counter_score < self.limits.counter_fail_limit

    def valid(self, t: float) -> bool:
        """Fresh values from a sequence the profile 1 check trusts."""
        return not self.stale(t) and self.counter_ok()


class MessageHealth(NamedTuple):
    name: str
    valid: bool
    stale: bool
    counter_ok: bool
    age: float | None
    frames: int
    accepted: int
    crc_errors: int
    dlc_errors: int
    counter_errors: int
    lost: int
    range_errors: int


_new_health = tuple.__new__


class Health:
    """What the safety supervisor reads: per-message health and the totals.

    ``invalid_mask`` (bit i: the i-th of ``names`` is not valid), ``is_valid``,
    ``accepted``, ``range_errors_of`` and the totals are the receiver kernel's
    figures of the cycle, ready without a Python object per message;
    ``messages`` ({name: MessageHealth}) is built from the cycle's snapshot the
    first time it is read. ``Health(t, messages, unknown_ids, unexpected)``
    builds one from per-message healths (tests, a supervisor fed by hand)."""

    __slots__ = ("t", "unknown_ids", "unexpected", "names", "invalid_mask", "crc_errors", "counter_errors",
                 "range_errors", "_index", "_messages", "_summary", "_times")

    def __init__(self, t: float, messages: dict[str, MessageHealth], unknown_ids: int, unexpected: int):
        hs = tuple(messages.values())
        summary = [sum(1 << i for i, h in enumerate(hs) if not h.valid), sum(h.crc_errors for h in hs),
                   sum(h.counter_errors for h in hs), sum(h.range_errors for h in hs)]
        for h in hs:
            summary += (h.valid * F_VALID | h.stale * F_STALE | h.counter_ok * F_COUNTER_OK, *h[5:])
        names = tuple(messages)
        self._fill(t, names, {n: i for i, n in enumerate(names)}, summary, None, unknown_ids, unexpected)
        self._messages = messages

    @classmethod
    def _snapshot(cls, t, names, index, summary, times, unknown_ids, unexpected) -> "Health":
        h = cls.__new__(cls)
        h._fill(t, names, index, summary, times, unknown_ids, unexpected)
        return h

    def _fill(self, t, names, index, summary, times, unknown_ids, unexpected) -> None:
        self.t, self.unknown_ids, self.unexpected, self.names, self._index = t, unknown_ids, unexpected, names, index
        self.invalid_mask, self.crc_errors, self.counter_errors, self.range_errors = summary[:H_FLAGS]
        self._summary, self._times, self._messages = summary, times, None

    def __contains__(self, name: str) -> bool:
        """``name`` is one of the messages this health reports on."""
        return name in self._index

    def is_valid(self, name: str) -> bool:
        """``name`` is expected, fresh and from a trusted counter sequence."""
        i = self._index.get(name)
        return i is not None and not self.invalid_mask >> i & 1

    def accepted(self, name: str) -> int:
        """Frames of ``name`` accepted so far."""
        return self._summary[H_FLAGS + HM_N * self._index[name] + HM_ACCEPTED]

    def range_errors_of(self, name: str) -> int:
        """Frames of ``name`` rejected for a value out of range or moved too far, so far."""
        return self._summary[H_FLAGS + HM_N * self._index[name] + HM_RANGE]

    @property
    def messages(self) -> dict[str, MessageHealth]:
        if self._messages is None:
            t, s, out = self.t, self._summary, {}
            for i, (n, lv) in enumerate(zip(self.names, self._times.tolist())):
                o = H_FLAGS + HM_N * i
                f = s[o]
                out[n] = _new_health(MessageHealth, (n, f & F_VALID != 0, f & F_STALE != 0, f & F_COUNTER_OK != 0,
                                                     None if lv != lv else t - lv, *s[o + 1:o + HM_N]))
            self._messages = out
        return self._messages

    def invalid(self) -> tuple[str, ...]:
        return tuple(n for i, n in enumerate(self.names) if self.invalid_mask >> i & 1)


@dataclass
class Receiver:
    """Receive states of the messages a node expects; feed it every frame.

    The states are flat arrays (``rx_kernel``'s columns), one row per expected
    message and one value per signal, allocated once: the kernel checks,
    decodes and accepts each frame in place; ``states`` are views of them."""

    codec: BusCodec
    expected: tuple[str, ...]
    limits: RxLimits = field(default_factory=RxLimits)
    ranges: Mapping[str, Mapping[str, tuple[float, float]]] | None = None   # message -> accept ranges
    steps: Mapping[str, Mapping[str, float]] | None = None      # message -> largest change per frame

    def __post_init__(self):
        r, d = self.ranges or {}, self.steps or {}
        specs = [self.codec.spec(n) for n in self.expected]
        n_msg = len(specs)
        sizes = [len(s.signals) for s in specs]
        self.sig0 = [sum(sizes[:i]) for i in range(n_msg)]
        n_sig = sum(sizes)
        self.lay = np.ascontiguousarray(np.concatenate([s.lay for s in specs]) if specs
                                        else np.zeros((0, len(K.LAYOUT_COLUMNS)), np.int64))
        self.layf = np.ascontiguousarray(np.concatenate([s.layf for s in specs]) if specs
                                         else np.zeros((0, len(K.LAYOUTF_COLUMNS))))
        self.msg = np.zeros((n_msg, len(K.MESSAGE_COLUMNS)), np.int64)
        self.chk = np.zeros((n_sig, len(K.CHECK_COLUMNS)), np.int64)
        self.chkf = np.zeros((n_sig, len(K.CHECKF_COLUMNS)))
        self.st = np.zeros((n_msg, len(K.STATE_COLUMNS)), np.int64)
        self.tim = np.zeros((n_msg, len(K.TIME_COLUMNS)))
        self.val = np.zeros(n_sig)
        self.work = np.zeros(n_sig)
        for k, spec in enumerate(specs):
            self.msg[k] = (spec.data_id, self.sig0[k], sizes[k], spec.length)
            ranges = r.get(spec.name)
            ranges = ranges if ranges is not None else spec.limits
            steps = d.get(spec.name) or {}
            for i, sig in enumerate(spec.signals):
                row = self.sig0[k] + i
                q = abs(spec.layf[i, K.LAYOUTF_COLUMNS.index("scale")])
                if sig in ranges:       # half a quantisation step of slack: a value at the limit decodes near it
                    lo, hi = ranges[sig]
                    self.chk[row, 0], self.chkf[row, 0], self.chkf[row, 1] = 1, lo - 0.5 * q, hi + 0.5 * q
                if sig in steps:        # one step of slack: two values each within half a step of the truth
                    self.chk[row, 1], self.chkf[row, 2], self.chkf[row, 3] = 1, steps[sig], q
            self.tim[k, TIM["timeout"]] = self.limits.timeout_periods * spec.period
        self.st[:, ST["last_counter"]] = self.st[:, ST["last_status"]] = -1
        self.tim[:, TIM["last_valid_t"]] = np.nan
        self._hout = np.zeros(H_FLAGS + HM_N * n_msg, np.int64)
        self._last_valid = self.tim[:, TIM["last_valid_t"]]          # a view: the health snapshot's ages
        self._bind(np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0), np.zeros(0), np.zeros(0))
        self.states = {spec.name: MessageState(self, k, spec, r.get(spec.name), d.get(spec.name))
                       for k, spec in enumerate(specs)}
        self._index = {n: k for k, n in enumerate(self.expected)}
        self._by_id = {spec.frame_id: k for k, spec in enumerate(specs)}
        self.unknown_ids = 0
        self.unexpected = 0

    def _bind(self, *inputs) -> None:
        """The arrays bound to the kernel once (``inputs``: ``bind_inputs``' five arrays)."""
        self.input_arrays = inputs
        self.kernel = K.Receive(self.lay, self.layf, self.msg, CRC_TABLE, self.chk, self.chkf, self.st, self.tim,
                                self.val, self.work, self.limits.max_delta, self.limits.counter_fail_limit,
                                self._hout, *inputs)
        self._receive, self.inputs = self.kernel.receive, self.kernel.inputs

    @classmethod
    def for_node(cls, codec: BusCodec, node: str, limits: RxLimits | None = None, ranges=None,
                 steps=None) -> "Receiver":
        return cls(codec, tuple(s.name for s in codec.received_by(node)), limits or RxLimits(), ranges, steps)

    def bind_inputs(self, rows, messages, factors, fills):
        """Bind an input vector: ``inputs()`` then gives ``val[rows[i]] * factors[i]``
        where message ``messages[i]`` (an index in ``expected``) has values, else
        ``fills[i]``. Returns the vector (a float64 array written in place)."""
        out = np.zeros(len(rows))
        self._bind(np.array(rows, np.int64), np.array(messages, np.int64), np.array(factors, float),
                   np.array(fills, float), out)
        return out

    def on_frame(self, arbitration_id: int, data: bytes, t: float) -> FrameResult:
        k = self._by_id.get(arbitration_id)
        if k is None:
            if self.codec.by_id(arbitration_id) is None:
                self.unknown_ids += 1
                return FrameResult.UNKNOWN_ID
            self.unexpected += 1
            return FrameResult.UNEXPECTED
        return RESULTS[self._receive(k, data, len(data), t)]

    def feed(self, arbitration_id: int, data, t: float) -> None:
        """``on_frame`` without its result (the port's drain)."""
        k = self._by_id.get(arbitration_id)
        if k is None:
            self.on_frame(arbitration_id, data, t)
        else:
            self._receive(k, data, len(data), t)

    def on_values(self, name: str, values: Mapping[str, float], t: float, quantise: bool = False) -> FrameResult:
        """A frame of ``name`` that cannot have been corrupted (the batch
        simulator's bus), given as its decoded ``values``: counted, range-checked
        and accepted as ``on_frame`` accepts a frame that passes the E2E checks.
        ``quantise``: the values are the sender's, saturated and rounded here
        as its frame would carry them (``BusCodec.quantise_spec``, in the
        kernel: no dict between the two)."""
        state = self.states[name]
        work, row, k = self.work, state.rows.start, state.index
        for i, sig in enumerate(state.spec.signals):
            work[row + i] = values[sig]
        if quantise and not self.kernel.quantise(k):
            raise ValueError(f"{name}: NaN in {values}")
        return RESULTS[self.kernel.accept(k, t)]

    def values(self, name: str) -> dict | None:
        """Last valid values of ``name`` (None before the first valid frame)."""
        return self.states[name].values

    def index(self, name: str) -> int:
        """``name``'s row in the arrays (its bit in ``Health.invalid_mask``)."""
        return self._index[name]

    def health(self, t: float) -> Health:
        self.kernel.health(t)
        return self.snapshot(t)

    def snapshot(self, t: float) -> Health:
        """The health the kernel last computed (``health``, or the cycle kernel's), as a ``Health`` at ``t``."""
        return Health._snapshot(t, self.expected, self._index, self._hout.tolist(), self._last_valid.copy(),
                                self.unknown_ids, self.unexpected)

    @property
    def range_errors(self) -> int:
        """Frames refused for a value out of range or moved too far, so far, at the kernel's last health."""
        return int(self._hout[H_RANGE])


class Transmitter:
    """Alive counters per message; builds protected payloads (``rx_kernel.encode``
    through its own ``BoundCodec``: one per port, so two threads' ports never
    share a buffer)."""

    def __init__(self, codec: BusCodec):
        self.codec = codec
        self._counters: dict[str, int] = {}
        self._bound = codec.bound()

    def next_counter(self, name: str) -> int:
        """The alive counter of the next ``name`` frame (0..14, +1 per frame)."""
        c = (self._counters.get(name, -1) + 1) % 15
        self._counters[name] = c
        return c

    def payload(self, name: str, values) -> bytes:
        """The protected payload of ``name`` with ``values``: {signal: DBC value}
        or the values in the message's signal order (a sequence)."""
        return self._bound.encode(name, values, self.next_counter(name))
