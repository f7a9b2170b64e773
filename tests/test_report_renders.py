"""``write_report`` assembles the whole study report (results/report.md) from a
study's results: here synthetic runs under every key the study produces, the
loop identification, Bode and fit figures patched out -- so a report change that
breaks ``make reproduce`` at its last step fails here, in seconds."""

import numpy as np
import pytest

from plant_sim.study import report
from plant_sim.study import runs as study
from plant_sim.vehicle.events import Interval, classify

T = np.linspace(0.0, 12.0, 6001)
VX = np.where(T < 8.0, 27.0, np.maximum(27.0 - 10.0 * (T - 8.0), 0.0))
WINDOWS = ("response", "steady", "braking", "cruise", "acceleration", "stop", "sine", "analysis")


def _run(i):
    rng = np.random.default_rng(i)
    roll = 0.02 * np.sin(T + rng.uniform()) * rng.uniform(0.2, 1.0)
    events = [Interval("two-wheel-lift", "right", 2.0, 2.2)] if i % 3 == 0 else []
    vy = np.where(T > 5.0, 8.0, 0.0) if i % 4 == 0 else np.zeros_like(T)       # some spin out
    return {"t": T, "roll": roll, "pitch": -np.abs(roll), "ay": np.linspace(0.0, 8.0, len(T)), "ax": -np.ones_like(T),
            "vx": VX, "vy": vy, "yaw_rate": 0 * T, "psi": 0 * T, "steer": np.linspace(0.0, 1.0, len(T)),
            "fz": np.full((len(T), 4), 5000.0), "t_lss": np.full((len(T), 4), 100.0), "temp_max": 50.0,
            "rolled_over": False, "rollover_time": None, "reversal_time": 1.5,
            "events": [(e.kind, e.side, e.start, e.end) for e in events],
            "outcome": classify(T, VX, vy, events, False, None),
            "windows": {k: (1.0, 8.0 if k == "cruise" else 7.5) for k in WINDOWS},
            # what a fault-table run carries besides (plant_sim.study.faults.run_case): no corner lost
            "lost_at": None, "lost": {}, "unmet": None, "lost_torque": {}, "limit": 273.0, "off_at": None,
            "derated": {}}


@pytest.fixture
def synthetic_study(monkeypatch):
    import plant_sim.scenarios.manoeuvres as manoeuvres
    monkeypatch.setattr(manoeuvres, "calibrate_delta_ini", lambda *a, **k: 0.1)
    for heavy in ("fig_bode", "fig_fits"):
        monkeypatch.setattr(report, heavy, lambda *a, **k: None)
    monkeypatch.setattr(study, "loop_table", lambda res: [])
    keys = [c.key for c in study.cases()]
    keys += [study.fh_key(s, m, "fixed", payload, tyre) for procedure, payload, tyre in study.FISHHOOK_VARIANTS
             if procedure == "fixed" for s in ("PALS-PID", "FF-PID-non") for m in study.MES]
    return {k: _run(i) for i, k in enumerate(keys)}


def test_the_whole_report_renders_with_outcomes_and_the_feedforward_grid(synthetic_study, tmp_path):
    text = report.write_report(synthetic_study, tmp_path)
    assert (tmp_path / "report.md").read_text() == text
    assert "## Where the feedforward pays and where it costs" in text
    assert "MES 55 mph (beyond the procedure)" in text and "first spin-out" in text
    assert "**spin-out** at" in text
    assert f"Over the {len(study.PAY_MANOEUVRES) * 12} paired cells" in text
