"""``plant-sim loop``: the identified roll and pitch loops, the shipped gains'
margins on them, and refusal of bad or unstable gains."""

import math

import numpy as np
import pytest

from palsctl.control.controller import Controller, TorqueLimits
from palsctl.control.gate import GatedLaw
from palsctl.control.gains import DEFAULT, PER_DEG, TABLE_II
from plant_sim.errors import InputError
from plant_sim.sim import simulate
from plant_sim.study.loop import AXES, Straight, _interp, check_stable, controller_response, identify, margins
from plant_sim.vehicle.params import load_vehicle


@pytest.fixture(scope="module")
def plants():
    pals = load_vehicle("pals")
    return {axis: identify(pals, axis) for axis in ("roll", "pitch")}


@pytest.mark.parametrize("mode", ["PID", "FF_PID", "FF_SS_PID"])
def test_shipped_gains_meet_the_margins_on_both_loops(plants, mode):
    for axis, plant in plants.items():
        g = getattr(DEFAULT[mode], axis)
        m = margins(plant, g.kp, g.ki, g.kd, g.d_filter_hz)
        assert m.meets(pm=45.0, gm=6.0, ms=2.0), (mode, m)
        assert m.delay_margin_s > 0.02, (mode, m)


def test_table_two_read_per_degree_is_unstable_and_refused(plants):
    g = TABLE_II["PID"].roll
    m = margins(plants["roll"], g.kp * PER_DEG, g.ki * PER_DEG, g.kd * PER_DEG, g.d_filter_hz)
    assert not m.stable and m.phase_margin_deg < 0
    assert 3.0 < m.crossover_hz < 6.0          # the limit cycle of session 1's per-degree trial
    with pytest.raises(InputError, match="unstable on the identified roll loop"):
        check_stable(m, "Table II per degree")
    ok = margins(plants["roll"], g.kp, g.ki, g.kd, g.d_filter_hz)
    assert ok.stable and ok.crossover_hz < 0.5, "read in SI it is stable, and slow"


def test_identified_loop_predicts_the_closed_loop(plants):
    """A 2 Hz roll torque disturbance on the car under the shipped PALS-PID: the
    roll it leaves is |P / (1 + L)| of it, as the identified loop says (within
    15 %; this checks the identification and the controller model together)."""
    f, amp = 2.0, 20.0
    pattern = AXES["roll"][0]
    ctrl = GatedLaw(Controller("PID"), TorqueLimits((273.0,) * 4, rate=1e9))

    class Disturbed:
        def update(self, m, t):
            d = amp * math.sin(2 * math.pi * f * t)
            return tuple(c + d * s for c, s in zip(ctrl.update(m, t).total, pattern))

    r = simulate(load_vehicle("pals"), Straight(6.0), controller=Disturbed(), seed=3)
    t = r.t
    w = t >= 2.0
    measured = abs(2 * np.mean(r["roll"][w] * np.exp(-2j * math.pi * f * t[w])))
    g = DEFAULT["PID"].roll
    pa, pr = _interp(plants["roll"], np.array([f]))
    ca, cr = controller_response(g.kp, g.ki, g.kd, g.d_filter_hz, np.array([f]))
    predicted = amp * abs(pa[0] / (1 + ca[0] * pa[0] + cr[0] * pr[0]))
    assert measured == pytest.approx(predicted, rel=0.15)


def test_cli_refuses_non_finite_gains_and_unknown_sets(plant_sim):
    out = plant_sim("loop", "--kp", "inf")
    assert out.returncode == 2 and "gains.roll.kp: must be finite" in out.stderr
    out = plant_sim("loop", "--gains", "fancy")
    assert out.returncode == 2 and "unknown gain set 'fancy'; known: table-ii, tuned" in out.stderr


def test_study_refuses_shipped_gains_unstable_on_the_identified_loop(plants, monkeypatch):
    from palsctl.control import gains as gains_module
    from palsctl.control.gains import PID, AttitudeGains, gain_set
    from plant_sim.study import runs

    results = {f"loop/{axis}": {"plant": p} for axis, p in plants.items()}
    runs._refuse_unstable(results)                       # the shipped set passes
    per_degree = PID.per_degree(500.0, 5000.0, 4.0)
    monkeypatch.setattr(gains_module, "DEFAULT", gain_set(pid=AttitudeGains(per_degree, per_degree),
                                                          ff=DEFAULT["FF_PID"]))
    with pytest.raises(InputError, match="shipped PID gains: unstable on the identified roll loop"):
        runs._refuse_unstable(results)
