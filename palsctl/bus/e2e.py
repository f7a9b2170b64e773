"""AUTOSAR E2E profile 1 protection as the bus contract lays it out (DESIGN.md s3).

* CRC-8 SAE J1850: polynomial 0x1D, initial value 0xFF, final XOR 0xFF, no
  reflection (check value of b"123456789" is 0x4B). Computed over the message's
  16-bit data ID, low byte then high byte, followed by payload bytes 1..7; the
  result goes in byte 0.
* Alive counter in bits 8-11 (low nibble of byte 1): 0..14, +1 per frame,
  14 wraps to 0; 15 is never sent.
* The receiver classifies each frame's counter against the last accepted one as
  profile 1's check does (delta modulo 15).
"""

from __future__ import annotations

from enum import IntEnum

import numpy as np

from . import rx_kernel

COUNTER_MODULO = 15           # counters 0..14
COUNTER_INVALID = 15


def _make_table(poly: int = 0x1D) -> tuple[int, ...]:
    table = []
    for byte in range(256):
        crc = byte
        for _ in range(8):
            crc = ((crc << 1) ^ poly) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
        table.append(crc)
    return tuple(table)


_TABLE = _make_table()
CRC_TABLE = np.array(_TABLE, np.int64)      # the kernels' copy (rx_kernel.crc)


def crc8_sae_j1850(data: bytes, init: int = 0xFF, xor_out: int = 0xFF) -> int:
    """CRC-8 SAE J1850 of ``data``."""
    crc = init
    table = _TABLE
    for b in data:
        crc = table[crc ^ b]
    return crc ^ xor_out


def e2e_crc(data_id: int, frame: bytes) -> int:
    """Profile 1 CRC of an 8-byte frame (byte 0, the CRC itself, excluded)."""
    return int(rx_kernel.crc(CRC_TABLE, data_id, frame))


def next_counter(counter: int) -> int:
    return (counter + 1) % COUNTER_MODULO


class CounterStatus(IntEnum):
    """Profile 1 check results for the counter (CRC failures are classified before)."""

    INITIAL = 0         # first frame accepted as the reference
    OK = 1              # +1
    OK_SOME_LOST = 2    # +2 .. +max_delta: accepted, the gap is counted as lost
    REPEATED = 3        # +0: a repeated frame, values not used
    WRONG_SEQUENCE = 4  # beyond max_delta: rejected, the new counter becomes the reference
    INVALID = 5         # counter value 15


def classify_counter(last: int | None, counter: int, max_delta: int) -> tuple[CounterStatus, int]:
    """(status, frames lost) of ``counter`` after the last accepted ``last``
    (``rx_kernel.classify``, the receive kernel's own check)."""
    status = CounterStatus(rx_kernel.classify(-1 if last is None else last, counter, max_delta))
    lost = (counter - last) % COUNTER_MODULO - 1 if status == CounterStatus.OK_SOME_LOST else 0
    return status, lost
