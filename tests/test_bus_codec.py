"""The DBC is the contract: names, layout, ranges, round trips."""

import math

import pytest
from hypothesis import given, settings, strategies as st

from palsctl.bus.codec import BusCodec
from palsctl.errors import BusContractError

CONTRACT = {
    "IMU_Accel": ["AccelX", "AccelY", "AccelZ"],
    "IMU_Rate": ["RollRate", "PitchRate", "YawRate"],
    "IMU_Attitude": ["Roll", "Pitch"],
    "Ride_Height": ["HeightFL", "HeightFR", "HeightRL", "HeightRR"],
    "Steering": ["SteeringWheelAngle", "SteeringWheelRate"],
    "Driver_Pedals": ["Throttle", "Brake", "VehicleSpeed"],
    "Rocker_Torque_Cmd": ["TorqueFL", "TorqueFR", "TorqueRL", "TorqueRR"],
    "Actuator_Status": ["MeasTorqueFL", "MeasTorqueFR", "MeasTorqueRL", "MeasTorqueRR"],
    "Actuator_Health": ["FaultFL", "FaultFR", "FaultRL", "FaultRR",
                        "WindingTempFL", "WindingTempFR", "WindingTempRL", "WindingTempRR"],
    "Controller_Status": ["Mode", "State", "Faults", "Overruns", "LostCorners"],
    "Controller_Mode_Request": ["RequestedMode"],
}
PERIODS_MS = {"IMU_Accel": 2, "IMU_Rate": 2, "IMU_Attitude": 2, "Ride_Height": 2, "Steering": 10,
              "Driver_Pedals": 10, "Rocker_Torque_Cmd": 2, "Actuator_Status": 10,
              "Actuator_Health": 100, "Controller_Status": 10, "Controller_Mode_Request": 100}

codec = BusCodec()


def test_every_contract_message_and_signal_is_there():
    assert {s.name: list(s.signals) for s in codec.messages} == CONTRACT
    assert {s.name: round(s.period * 1000) for s in codec.messages} == PERIODS_MS
    assert len({s.data_id for s in codec.messages}) == len(CONTRACT)
    for s in codec.messages:
        assert s.senders and s.receivers


@pytest.mark.parametrize("message,signal,span,resolution", [
    ("IMU_Accel", "AccelX", 40, 0.005), ("IMU_Rate", "YawRate", 300, 0.01),
    ("IMU_Attitude", "Roll", 90, 0.005), ("Ride_Height", "HeightRR", 150, 0.1),
    ("Steering", "SteeringWheelAngle", 800, 0.1), ("Steering", "SteeringWheelRate", 2000, 0.1),
    ("Rocker_Torque_Cmd", "TorqueFL", 300, 0.1), ("Actuator_Status", "MeasTorqueRR", 300, 0.1),
])
def test_ranges_and_resolutions(message, signal, span, resolution):
    spec = codec.spec(message)
    sig = spec.message.get_signal_by_name(signal)
    assert sig.scale <= resolution
    assert spec.limits[signal] == (-span, span)


def test_value_tables():
    mode = codec.spec("Controller_Status").message.get_signal_by_name("Mode").choices
    assert {int(k): str(v) for k, v in mode.items()} == {0: "OFF", 1: "PID", 2: "FF_PID", 3: "FF_SS_PID",
                                                         4: "VIRTUAL_ARB"}
    state = codec.spec("Controller_Status").message.get_signal_by_name("State").choices
    assert [str(state[k]) for k in range(6)] == ["INIT", "ACTIVE", "DEGRADED", "SAFE", "FAULT", "STOPPING"]


def _signal_values(spec):
    """Hypothesis strategy: every signal anywhere in its range, on its resolution grid."""
    fields = {}
    for name in spec.signals:
        sig = spec.message.get_signal_by_name(name)
        lo, hi = spec.limits[name]
        n_lo, n_hi = math.ceil((lo - sig.offset) / sig.scale), math.floor((hi - sig.offset) / sig.scale)
        fields[name] = st.integers(n_lo, n_hi).map(lambda k, s=sig: k * s.scale + s.offset)
    return st.fixed_dictionaries(fields)


@pytest.mark.parametrize("name", list(CONTRACT))
@settings(max_examples=300, deadline=None)
@given(data=st.data(), counter=st.integers(0, 14))
def test_round_trip_within_resolution(name, data, counter):
    spec = codec.spec(name)
    values = data.draw(_signal_values(spec))
    frame = codec.encode(name, values, counter)
    assert len(frame) == 8 and frame[1] & 0x0F == counter
    out = codec.decode_spec(spec, frame)
    for sig, v in values.items():
        assert out[sig] == pytest.approx(v, abs=spec.message.get_signal_by_name(sig).scale / 2 + 1e-9)


@given(st.floats(-1e6, 1e6, allow_nan=False))
def test_encoding_saturates_never_wraps(torque):
    spec = codec.spec("Rocker_Torque_Cmd")
    frame = codec.encode("Rocker_Torque_Cmd", {s: torque for s in spec.signals}, 0)
    out = codec.decode_spec(spec, frame)["TorqueFL"]
    assert -300.0 <= out <= 300.0
    assert out == pytest.approx(min(max(torque, -300.0), 300.0), abs=0.05 + 1e-9)   # half a step (0.1 N m), float slack as above


def _cantools_encode(spec, values, counter):
    """What cantools' own Message.encode gives for the saturated values, with the E2E CRC."""
    from palsctl.bus.e2e import e2e_crc
    data = {"CRC": 0, "Counter": counter}
    for sig in spec.signals:
        lo, hi = spec.limits[sig]
        data[sig] = min(max(values[sig], lo), hi)
    raw = bytearray(spec.message.encode(data, strict=False))
    raw[0] = e2e_crc(spec.data_id, raw)
    return bytes(raw)


@pytest.mark.parametrize("name", list(CONTRACT))
@settings(max_examples=300, deadline=None)
@given(data=st.data(), counter=st.integers(0, 14), payload=st.binary(min_size=8, max_size=8))
def test_the_packing_gives_cantools_bytes_and_values(name, data, counter, payload):
    """The codec's own bit packing against cantools': the same frame for any value
    (in range or saturated), the same values (and types) for any 8 bytes; and
    quantising gives what decoding the frame gives."""
    spec = codec.spec(name)
    values = {sig: data.draw(st.one_of(st.floats(-1e5, 1e5, allow_nan=False), st.integers(-10**5, 10**5)))
              for sig in spec.signals}
    frame = codec.encode(name, values, counter)
    assert frame == _cantools_encode(spec, values, counter)
    decoded = codec.decode_spec(spec, frame)
    quantised = codec.quantise_spec(spec, values)         # the batch simulator's bus: no bytes
    assert quantised == decoded and [type(v) for v in quantised.values()] == [type(v) for v in decoded.values()]
    ours = codec.decode_spec(spec, payload)
    theirs = spec.message.decode(payload, decode_choices=False)
    del theirs["CRC"], theirs["Counter"]
    assert ours == theirs and [type(v) for v in ours.values()] == [type(v) for v in theirs.values()]


def test_unknown_message_names_the_known_ones():
    with pytest.raises(BusContractError, match="unknown message 'IMU_Foo'; known: IMU_Accel"):
        codec.spec("IMU_Foo")


def test_contract_violations_are_refused(tmp_path):
    src = codec.path.read_text()
    bad = src.replace(' SG_ Counter : 8|4@1+ (1,0) [0|14] "" PALSCTL\n SG_ AccelX',
                      ' SG_ Counter : 8|3@1+ (1,0) [0|7] "" PALSCTL\n SG_ AccelX', 1)
    p = tmp_path / "bad.dbc"
    p.write_text(bad)
    with pytest.raises(BusContractError, match="IMU_Accel: Counter must be bits 8..11"):
        BusCodec(p)
    p.write_text(src.replace('BA_ "E2EDataID" BO_ 257 4353;', 'BA_ "E2EDataID" BO_ 257 4352;'))
    with pytest.raises(BusContractError, match="E2EDataID 0x1100 used twice"):
        BusCodec(p)
    p.write_text(src.replace('SG_ AccelX : 12|14@1- (0.005,0) [-40|40]', 'SG_ AccelX : 12|14@1- (0.005,0) [-41|41]'))
    with pytest.raises(BusContractError, match=r"IMU_Accel.AccelX: range \(-41.0, 41.0\) does not fit 14 bits"):
        BusCodec(p)
    p.write_text("not a dbc")
    with pytest.raises(BusContractError, match="cannot load DBC strictly"):
        BusCodec(p)


def test_busload_under_half_of_1mbit():
    from palsctl.bus.busload import bus_load, frame_bits
    assert frame_bits(8) == 135
    _, load = bus_load(codec, 1_000_000)
    assert 0.35 < load <= 0.50
    _, load500 = bus_load(codec, 500_000)
    assert load500 == pytest.approx(2 * load)


def test_palsctl_busload_cli(palsctl_cli):
    out = palsctl_cli("busload")
    assert out.returncode == 0
    assert "worst-case load at 1000 kbit/s: 39.4 %" in out.stdout
    assert "500k %" in out.stdout
