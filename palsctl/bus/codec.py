"""Encode and decode the bus contract's messages by name, with E2E protection.

The DBC is loaded once, strictly (cantools), and checked against the
contract's layout (``CRC`` in bits 0-7, ``Counter`` in bits 8-11, 8-byte
frames, a unique non-zero ``E2EDataID`` and a ``GenMsgCycleTime`` on every
message, integer Intel-order signals whose DBC range fits their bits). Values
are in the DBC's engineering units; the conversion to SI lives with the users of
the codec, once.

The bit packing is done from each message's layout, derived once from the
DBC into flat arrays (``MessageSpec.lay``, ``layf``: each signal a shift and a
mask, plus sign extension, scaled with the numbers of cantools' own conversion
objects) by the compiled kernel ``rx_kernel``. It gives the bytes and values
cantools' ``Message.encode``/``decode`` give (a property test compares them),
at a fraction of their per-call cost -- the loop decodes four to five frames
and encodes one or two every 2 ms. The daemon's hot paths (``receive.Receiver``,
``receive.Transmitter``) bind the same kernels to their own arrays.

Encoding saturates every signal to its DBC range: a torque command must never
wrap around to the opposite sign.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping, NamedTuple

import cantools
import numpy as np

from ..errors import BusContractError
from . import rx_kernel
from .e2e import COUNTER_INVALID, CRC_TABLE

RESERVED = ("CRC", "Counter")


class SignalLayout(NamedTuple):
    """Where a payload signal sits in the frame read as one little-endian integer."""

    name: str
    start: int          # [bit]
    mask: int           # (1 << length) - 1
    sign_bit: int       # 1 << (length - 1) for a signed signal, else 0
    scale: float        # DBC value = raw * scale + offset (cantools' conversion's own numbers)
    offset: float


@dataclass(frozen=True)
class MessageSpec:
    """One message of the contract."""

    name: str
    frame_id: int
    data_id: int
    period: float                  # [s], from GenMsgCycleTime
    signals: tuple[str, ...]       # payload signals (CRC and Counter excluded)
    limits: Mapping[str, tuple[float, float]]
    senders: tuple[str, ...]
    receivers: tuple[str, ...]
    message: cantools.database.can.Message
    layout: tuple[SignalLayout, ...]     # the payload signals, in ``signals`` order
    # the layout as the kernels read it (rx_kernel's LAYOUT_COLUMNS, LAYOUTF_COLUMNS), one row per signal
    lay: np.ndarray = field(compare=False, repr=False)
    layf: np.ndarray = field(compare=False, repr=False)
    integer: tuple[bool, ...] = ()      # per signal: integer scale and offset (its values are ints, as cantools')

    def values_of(self, values: list) -> dict[str, float]:
        """{signal: value} of the signal values in order, ints where cantools gives ints."""
        return {n: int(v) if i else v for n, v, i in zip(self.signals, values, self.integer)}

    @property
    def length(self) -> int:
        return self.message.length


def default_dbc_path() -> Path:
    """The packaged copy of dbc/pals.dbc."""
    return Path(__file__).resolve().parent.parent / "data" / "pals.dbc"


class BusCodec:
    """The whole contract: message specs by name and by frame ID, encode/decode."""

    def __init__(self, path: str | Path | None = None):
        path = Path(path) if path is not None else default_dbc_path()
        try:
            db = cantools.database.load_file(str(path), strict=True)
        except Exception as exc:  # cantools raises several unrelated types for bad files
            raise BusContractError(f"{path}: cannot load DBC strictly: {exc}") from exc
        self.path = path
        self.db = db
        self._local = threading.local()     # each thread's bound kernel (``bound``) for the *_spec methods
        self._by_name: dict[str, MessageSpec] = {}
        self._by_id: dict[int, MessageSpec] = {}
        data_ids = set()
        for m in db.messages:
            spec = self._spec(m)
            if spec.data_id in data_ids:
                raise BusContractError(f"{m.name}: E2EDataID {spec.data_id:#06x} used twice")
            data_ids.add(spec.data_id)
            self._by_name[m.name] = spec
            self._by_id[m.frame_id] = spec

    @staticmethod
    def _spec(m) -> MessageSpec:
        if m.length != 8 or m.is_extended_frame:
            raise BusContractError(f"{m.name}: must be a standard-ID 8-byte frame")
        sig = {s.name: s for s in m.signals}
        for name, start, length in (("CRC", 0, 8), ("Counter", 8, 4)):
            s = sig.get(name)
            if s is None or s.start != start or s.length != length or s.byte_order != "little_endian":
                raise BusContractError(f"{m.name}: {name} must be bits {start}..{start + length - 1}, Intel")
        for s in m.signals:
            if s.name not in RESERVED and s.start < 12:
                raise BusContractError(f"{m.name}.{s.name}: payload signals start at bit 12")
        attrs = m.dbc.attributes if m.dbc else {}
        if "E2EDataID" not in attrs or not attrs["E2EDataID"].value:
            raise BusContractError(f"{m.name}: E2EDataID attribute missing or zero")
        if not m.cycle_time:
            raise BusContractError(f"{m.name}: GenMsgCycleTime missing")
        payload = tuple(s.name for s in m.signals if s.name not in RESERVED)
        limits = {s.name: (float(s.minimum), float(s.maximum)) for s in m.signals if s.name not in RESERVED}
        layout = tuple(BusCodec._layout(m.name, s, limits[s.name]) for s in m.signals if s.name not in RESERVED)
        lay = np.array([(s.start, s.mask, s.sign_bit) for s in layout], np.int64).reshape(-1, 3)
        layf = np.array([(s.scale, s.offset, *limits[s.name]) for s in layout], float).reshape(-1, 4)
        return MessageSpec(m.name, m.frame_id, int(attrs["E2EDataID"].value), m.cycle_time / 1000.0,
                           payload, limits, tuple(m.senders), tuple(m.receivers), m, layout, lay, layf,
                           tuple(isinstance(s.scale, int) and isinstance(s.offset, int) for s in layout))

    @staticmethod
    def _layout(message: str, s, limits: tuple[float, float]) -> SignalLayout:
        if s.byte_order != "little_endian" or s.conversion.is_float:
            raise BusContractError(f"{message}.{s.name}: payload signals are Intel-order integers")
        conv = s.conversion
        lo, hi = (-(1 << (s.length - 1)), (1 << (s.length - 1)) - 1) if s.is_signed else (0, (1 << s.length) - 1)
        if not all(lo <= conv.numeric_scaled_to_raw(v) <= hi for v in limits):
            raise BusContractError(f"{message}.{s.name}: range {limits} does not fit {s.length} bits")
        return SignalLayout(s.name, s.start, (1 << s.length) - 1, (1 << (s.length - 1)) if s.is_signed else 0,
                            conv.scale, conv.offset)

    # --- lookup -------------------------------------------------------------------
    @property
    def messages(self) -> tuple[MessageSpec, ...]:
        return tuple(self._by_name.values())

    def spec(self, name: str) -> MessageSpec:
        try:
            return self._by_name[name]
        except KeyError:
            raise BusContractError(f"unknown message {name!r}; known: {', '.join(self._by_name)}") from None

    def by_id(self, frame_id: int) -> MessageSpec | None:
        return self._by_id.get(frame_id)

    def sent_by(self, node: str) -> tuple[MessageSpec, ...]:
        return tuple(s for s in self.messages if node in s.senders)

    def received_by(self, node: str) -> tuple[MessageSpec, ...]:
        return tuple(s for s in self.messages if node in s.receivers)

    # --- encode / decode ------------------------------------------------------------
    def encode(self, name: str, values: Mapping[str, float], counter: int) -> bytes:
        """Protected 8-byte payload of ``name`` with ``counter`` (0..14). Missing
        signals are an error; values are saturated to the DBC range."""
        spec = self.spec(name)
        return self.encode_spec(spec, values, counter)

    def bound(self) -> "BoundCodec":
        """A new work space over every message's layout, bound to the kernels."""
        return BoundCodec(self.messages)

    def _bound(self, spec: MessageSpec) -> "BoundCodec":
        """This thread's bound kernel, if ``spec`` is this codec's (else a new one for ``spec``)."""
        if self._by_name.get(spec.name) is not spec:
            return BoundCodec((spec,))
        b = getattr(self._local, "bound", None)
        if b is None:
            b = self._local.bound = self.bound()
        return b

    def encode_spec(self, spec: MessageSpec, values: Mapping[str, float], counter: int) -> bytes:
        if not 0 <= counter < COUNTER_INVALID:
            raise ValueError(f"{spec.name}: counter {counter} outside 0..14")
        return self._bound(spec).encode(spec.name, values, counter)

    def quantise_spec(self, spec: MessageSpec, values: Mapping[str, float]) -> dict[str, float]:
        """What decoding ``encode_spec``'s frame of ``values`` gives, without the
        bytes: each value saturated and rounded to its signal's resolution (the
        raw value fits its bits: checked when the DBC is loaded). The batch
        simulator's bus, which cannot corrupt a frame."""
        return self._bound(spec).quantise(spec, values)

    def decode_spec(self, spec: MessageSpec, data: bytes) -> dict[str, float]:
        """Signal values of a frame already checked by the caller (no E2E check)."""
        if len(data) != spec.length:
            raise ValueError(f"{spec.name}: {len(data)} bytes, not {spec.length}")
        return self._bound(spec).decode(spec, data)


class BoundCodec:
    """The layouts of ``specs`` as one array set with its own work space, bound to
    the kernels (``rx_kernel.Codec``): one per thread or per port, so no two
    threads write the same buffer."""

    def __init__(self, specs):
        sizes = [len(s.signals) for s in specs]
        self.rows = {s.name: (k, sum(sizes[:k]), s.signals) for k, s in enumerate(specs)}
        msg = np.array([(s.data_id, sum(sizes[:k]), sizes[k], s.length) for k, s in enumerate(specs)],
                       np.int64).reshape(-1, len(rx_kernel.MESSAGE_COLUMNS))
        self.work, self.frame = np.zeros(sum(sizes)), bytearray(8)
        self.kernel = rx_kernel.Codec(np.concatenate([s.lay for s in specs]), np.concatenate([s.layf for s in specs]),
                                      msg, CRC_TABLE, self.work, self.frame)

    def put(self, name: str, values) -> tuple[int, int, int]:
        """``values`` ({signal: DBC value}, or the values in the signals' order) into
        the work space; (message row, first signal row, signals)."""
        k, row, signals = self.rows[name]
        work = self.work
        if type(values) is not tuple and (type(values) is dict or isinstance(values, Mapping)):
            for i, sig in enumerate(signals):       # (a tuple first: the ABC check costs ~0.3 us)
                work[row + i] = values[sig]
        else:
            if len(values) != len(signals):
                raise ValueError(f"{name}: {len(values)} values for {len(signals)} signals")
            for i, v in enumerate(values):
                work[row + i] = v
        return k, row, len(signals)

    def encode(self, name: str, values, counter: int) -> bytes:
        """The protected frame of ``name`` with ``values`` and ``counter`` (0..14)."""
        k, _, _ = self.put(name, values)
        if not self.kernel.encode(k, counter):
            raise ValueError(f"{name}: NaN in {values}")
        return bytes(self.frame)

    def quantise(self, spec: MessageSpec, values) -> dict[str, float]:
        k, row, n = self.put(spec.name, values)
        if not self.kernel.quantise(k):
            raise ValueError(f"{spec.name}: NaN in {values}")
        return spec.values_of(self.work[row:row + n].tolist())

    def decode(self, spec: MessageSpec, data: bytes) -> dict[str, float]:
        k, row, signals = self.rows[spec.name]
        self.kernel.decode(k, data)
        return spec.values_of(self.work[row:row + len(signals)].tolist())
