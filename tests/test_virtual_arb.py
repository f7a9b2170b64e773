"""The virtual anti-roll bar law: the passive car's bars rebuilt from the ride
heights through beta and the track; behind the gate at its own rate limit."""

import math

import numpy as np
import pytest

from palsctl.config import parse
from palsctl.control.controller import LawInputs, TorqueLimits
from palsctl.control.gate import GatedLaw
from palsctl.control.feedforward import default_calibration_path, load_calibration
from palsctl.control.inputs import ControllerInputs
from palsctl.control.virtual_arb import VirtualAntiRollBar, bar_torques
from palsctl.errors import ConfigError

CAL = load_calibration(default_calibration_path(), "pals-suv")
F = CAL.facts
NAN = math.nan


def _inputs(heights, imu=NAN):
    """Inputs with the given ride heights and every other field ``imu`` (NaN: the
    IMU and attitude are gone)."""
    return ControllerInputs(*([imu] * 8), *heights, *([imu] * 9))


def _roll_heights(phi, heave=0.0):
    """Compressions of a body rolled by ``phi`` (right side down +) about the axle centres."""
    return (heave - 0.5 * F.track_front * math.sin(phi), heave + 0.5 * F.track_front * math.sin(phi),
            heave - 0.5 * F.track_rear * math.sin(phi), heave + 0.5 * F.track_rear * math.sin(phi))


def test_the_bars_come_from_the_calibration_file():
    assert (F.anti_roll_bar_front, F.anti_roll_bar_rear) == (80000.0, 40000.0)    # plant_sim/data/suv.toml


@pytest.mark.parametrize("phi_deg", [-3.0, 0.5, 2.0, 5.0])
def test_roll_moment_is_the_passive_bars(phi_deg):
    """The PALS forces beta(s) T at the four corners give the passive bars' roll
    couple -K sin(phi) per axle, and no heave force."""
    phi = math.radians(phi_deg)
    s = _roll_heights(phi)
    t = bar_torques(F, (F.anti_roll_bar_front, F.anti_roll_bar_rear), s)
    forces = [F.beta(s[i]) * t[i] for i in range(4)]
    y = (F.track_front / 2, -F.track_front / 2, F.track_rear / 2, -F.track_rear / 2)
    moment_front = forces[0] * y[0] + forces[1] * y[1]
    moment_rear = forces[2] * y[2] + forces[3] * y[3]
    assert moment_front == pytest.approx(-80000.0 * math.sin(phi), rel=1e-12)
    assert moment_rear == pytest.approx(-40000.0 * math.sin(phi), rel=1e-12)
    assert sum(forces) == pytest.approx(0.0, abs=1e-9)


def test_heave_alone_gives_no_torque():
    assert bar_torques(F, (80000.0, 40000.0), (0.03, 0.03, -0.02, -0.02)) == (0.0, 0.0, 0.0, 0.0)


def test_behind_the_gate_it_saturates_at_the_limits_and_moves_at_its_own_rate():
    limits = TorqueLimits((166.0, 166.0, 165.0, 165.0), 10000.0)
    bar = GatedLaw(VirtualAntiRollBar(F), limits, period=0.002, rate=3000.0)
    bar.update(_inputs((0.0,) * 4), 0.0)
    m = _inputs(_roll_heights(math.radians(6.0)))
    outs = [bar.update(m, 0.002 * (k + 1)).total for k in range(200)]
    steps = np.abs(np.diff(np.array([(0.0,) * 4] + outs), axis=0))
    assert np.max(steps) <= 3000.0 * 0.002 + 1e-9
    assert outs[-1][0] == pytest.approx(-166.0) and outs[-1][1] == pytest.approx(166.0)
    assert np.all(np.abs(outs) <= np.array(limits.torque) + 1e-9)


def test_runs_without_imu_and_gives_zero_intent_without_heights():
    bar = VirtualAntiRollBar(F)
    bar.handover()                                  # the step crossfades: the bar gives its own torque
    heights = _roll_heights(math.radians(-1.0))
    first = bar.update(LawInputs(_inputs(heights)), 0.002)      # IMU gone: still a bar
    assert first.total == pytest.approx(bar_torques(F, bar.stiffness, heights), rel=1e-12)
    assert first.valid and first.pid == first.ff == (0.0,) * 4 and first.arb == first.total
    assert first.total[0] > 0.0 > first.total[1]                             # left side down (compressed): push it up
    out = bar.update(LawInputs(_inputs((NAN,) * 4)), 0.002)                 # heights gone: zero intent
    assert not out.valid and out.total == (0.0,) * 4


def test_refuses_a_softer_bar_or_a_rate_beyond_the_gate():
    with pytest.raises(ValueError, match="gain"):
        VirtualAntiRollBar(F, gain=0.8)
    with pytest.raises(ConfigError, match="virtual_arb_rate_nm_per_s"):
        parse({"control": {"virtual_arb_rate_nm_per_s": 3000.0}, "limits": {"rate_nm_per_s": 2000.0}})
