"""CRC-8 SAE J1850 against published check values; E2E profile 1 counter rules."""

import pytest
from hypothesis import given, strategies as st

from palsctl.bus.e2e import CounterStatus, classify_counter, crc8_sae_j1850, e2e_crc, next_counter


def test_crc_catalogue_check_value():
    # CRC RevEng catalogue, CRC-8/SAE-J1850: check = 0x4B
    assert crc8_sae_j1850(b"123456789") == 0x4B


@pytest.mark.parametrize("data,crc", [
    # AUTOSAR SWS CRC Library, Crc_CalculateCRC8 (SAE J1850) check values
    ("00000000", 0x59), ("F20183", 0x37), ("0FAA0055", 0x79), ("00FF5511", 0xB8),
    ("332255AABBCCDDEEFF", 0xCB), ("926B55", 0x8C), ("FFFFFFFF", 0x74),
])
def test_crc_autosar_check_values(data, crc):
    assert crc8_sae_j1850(bytes.fromhex(data)) == crc


@given(st.integers(0, 0xFFFF), st.binary(min_size=8, max_size=8))
def test_e2e_crc_is_crc_over_data_id_then_bytes_1_to_7(data_id, frame):
    assert e2e_crc(data_id, frame) == crc8_sae_j1850(bytes([data_id & 0xFF, data_id >> 8]) + frame[1:])


def test_counter_wraps_14_to_0():
    assert next_counter(13) == 14
    assert next_counter(14) == 0


@pytest.mark.parametrize("last,new,status,lost", [
    (None, 7, CounterStatus.INITIAL, 0),
    (3, 4, CounterStatus.OK, 0),
    (14, 0, CounterStatus.OK, 0),            # wrap
    (3, 3, CounterStatus.REPEATED, 0),
    (3, 5, CounterStatus.OK_SOME_LOST, 1),   # one lost, max_delta = 2
    (14, 1, CounterStatus.OK_SOME_LOST, 1),  # lost across the wrap
    (3, 6, CounterStatus.WRONG_SEQUENCE, 0),
    (3, 2, CounterStatus.WRONG_SEQUENCE, 0), # a step back is a jump of 14
    (3, 15, CounterStatus.INVALID, 0),
])
def test_counter_classification_profile1(last, new, status, lost):
    assert classify_counter(last, new, max_delta=2) == (status, lost)


@given(st.integers(0, 14), st.integers(0, 14), st.integers(1, 14))
def test_counter_delta_is_modulo_15(last, new, max_delta):
    status, lost = classify_counter(last, new, max_delta)
    delta = (new - last) % 15
    expected = {0: CounterStatus.REPEATED, 1: CounterStatus.OK}.get(
        delta, CounterStatus.OK_SOME_LOST if delta <= max_delta else CounterStatus.WRONG_SEQUENCE)
    assert status == expected
    assert lost == (delta - 1 if status == CounterStatus.OK_SOME_LOST else 0)
