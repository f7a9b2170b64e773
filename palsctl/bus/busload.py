"""Bus load of the contract at its DBC cycle times.

Worst-case frame length of a classic CAN data frame with an 11-bit ID and n data
bytes, stuff bits included (the usual bound, e.g. Davis et al. 2007):
    bits = 47 + 8 n + floor((34 + 8 n - 1) / 4)
(135 bits for 8 bytes), plus 3 bits of interframe space already counted in 47.
"""

from __future__ import annotations

from dataclasses import dataclass

from .codec import BusCodec


def frame_bits(dlc: int) -> int:
    """Worst-case bits on the wire for a standard-ID frame of ``dlc`` bytes."""
    return 47 + 8 * dlc + (34 + 8 * dlc - 1) // 4


@dataclass(frozen=True)
class MessageLoad:
    name: str
    period: float     # [s]
    bits: int
    bits_per_s: float


def bus_load(codec: BusCodec, bitrate: int, period_scale: float = 1.0) -> tuple[list[MessageLoad], float]:
    """Per-message load and the total fraction of ``bitrate`` (0..1)."""
    rows = []
    for spec in codec.messages:
        period = spec.period * period_scale
        bits = frame_bits(spec.length)
        rows.append(MessageLoad(spec.name, period, bits, bits / period))
    return rows, sum(r.bits_per_s for r in rows) / bitrate


def format_table(codec: BusCodec, bitrates=(1_000_000, 500_000)) -> str:
    rows, _ = bus_load(codec, bitrates[0])
    head = f"{'message':<26}{'period':>9}{'bits':>6}{'kbit/s':>9}" + "".join(f"{b // 1000:>9}k %" for b in bitrates)
    lines = [head, "-" * len(head)]
    for r in rows:
        lines.append(f"{r.name:<26}{r.period * 1000:>7.0f}ms{r.bits:>6}{r.bits_per_s / 1000:>9.1f}"
                     + "".join(f"{100 * r.bits_per_s / b:>11.2f}" for b in bitrates))
    total = sum(r.bits_per_s for r in rows)
    lines.append("-" * len(head))
    lines.append(f"{'total':<26}{'':>9}{'':>6}{total / 1000:>9.1f}" + "".join(f"{100 * total / b:>11.2f}" for b in bitrates))
    return "\n".join(lines)
