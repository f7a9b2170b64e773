"""The study's single-actuator fault table (issue 18 item 5): its cases, the
plant setup of each fault kind, one reported fault on the simulated car, and
the report section it renders."""

import math

import numpy as np
import pytest

from plant_sim.study import faults
from plant_sim.study.runs import Case, cases as study_cases, study_controller


def test_every_corner_and_kind_in_every_manoeuvre_beside_passive_and_healthy():
    keys = [c.key for c in faults.cases()]
    assert len(keys) == len(set(keys)) == 3 * (4 * (6 + 5 + 1) + 2) + len(faults.LIMITS)
    for man in faults.MANOEUVRES:
        for what in ["passive", "healthy"] + [f"{c}/{k}" for c in faults.CORNERS for k in faults.KINDS]:
            assert f"fault/{man}/{what}" in keys
        for c in faults.CORNERS:                # the oracle twin of every kind the controller has to infer
            assert {f"fault/{man}/{c}/{k}/oracle" for k in faults.KINDS if k != "reported"} <= set(keys)
            assert f"fault/{man}/{c}/stuck/evidence" in keys
    assert set(keys) <= {c.key for c in study_cases()}, "the study runs them (results/report.md)"


@pytest.mark.parametrize("kind, plant_kind, fail_safe, reported", [
    ("stuck", "stuck", {}, 0), ("open", "open", {}, 0),
    ("inverter-open", "inverter", {"RL": "open-circuit"}, 0),
    ("inverter-short", "inverter", {"RL": "short-circuit"}, 0),
    ("reported", "inverter", {}, 2), ("silent", "inverter", {}, 0)])
def test_each_kind_is_a_plant_fault_and_what_the_controller_hears(kind, plant_kind, fail_safe, reported):
    setup, bits = faults._setup("RL", kind)
    (f,) = setup.faults
    assert (f.corner, f.kind, f.start) == ("RL", plant_kind, faults.ONSET)
    assert dict(setup.fail_safe) == fail_safe and bits == reported


@pytest.mark.slow
def test_a_reported_overcurrent_on_the_simulated_car():
    """ISO step steer, FR reports OVERCURRENT at the onset and sits in its
    fail-safe: its command is zero within 170 ms, the three others keep
    commanding a roll-resisting torque, and the roll peak is below the passive
    car's; the report renders the tables from such runs."""
    from plant_sim.sim import simulate
    from plant_sim.vehicle.params import load_vehicle
    setup, bits = faults._setup("FR", "reported")
    c = study_controller("FF_PID")
    c.reports["FR"] = (faults.ONSET, bits)
    w = faults._Watched(c, "FR", False)
    r = simulate(load_vehicle("pals"), faults._manoeuvre("step-steer"), w, seed=1, actuators=setup)
    t, cmd = r.t, r.corners("t_cmd")
    after = t >= faults.ONSET + 0.170
    assert np.all(cmd[after, 1] == 0.0)
    assert np.all(cmd[after, 0] < -50) and np.all(cmd[after, 2] < -50) and np.all(cmd[after, 3] > 50), \
        "a left turn: the left corners pull down, the right one pushes up"
    assert list(w.lost) == [1] and w.lost[1].startswith("OVERCURRENT reported"), w.lost
    passive = faults.run_case(Case("fault/step-steer/passive", "fault", "step-steer"))
    fault = faults.run_case(Case("fault/step-steer/FR/reported", "fault", "step-steer",
                                 (("corner", "FR"), ("kind", "reported"))))
    peak = float(np.max(np.abs(r["roll"]))) * 180 / math.pi
    assert faults._row(fault)["roll_peak"] == pytest.approx(peak)
    assert peak < faults._row(passive)["roll_peak"]
    res = {}
    for case in faults.cases():
        res[case.key] = passive if case.key.endswith("/passive") else fault
    text = "\n".join(faults.report_lines(res))
    assert text.count("| FL/stuck |") == 3 and text.count("| healthy |") == 3
    assert "lost at" in text and "What actuator the step steer needs" in text
