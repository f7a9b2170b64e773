"""The actuators' torque ratings have one home, ``plant_sim/data/suv.toml``: the
daemon reads them from the calibration that ``plant-sim fit`` writes from it, and
no code, docstring or shipped config writes them a second time."""

import io
import json
import re
import tokenize
from pathlib import Path

from palsctl.control.controller import PEAK_TORQUE, TorqueLimits
from palsctl.control.feedforward import actuator_ratings, default_calibration_path
from plant_sim.vehicle.params import load_vehicle

ROOT = Path(__file__).resolve().parent.parent
RATING = re.compile(r"(?<![\w.])(273|166|165)(\.0*)?(?![\w.])")


def _numbers_and_text(path: Path):
    """(line, text) of the number, string (docstring) and comment tokens of a file."""
    toks = tokenize.generate_tokens(io.StringIO(path.read_text()).readline)
    for tok in toks:
        if tok.type in (tokenize.NUMBER, tokenize.STRING, tokenize.COMMENT):
            yield tok.start[0], tok.string


def test_no_rating_is_written_in_code_a_second_time():
    hits = []
    for folder in ("palsctl", "plant_sim", "benchmarks"):
        for path in sorted((ROOT / folder).rglob("*.py")):
            for line, text in _numbers_and_text(path):
                if RATING.search(text):
                    hits.append(f"{path.relative_to(ROOT)}:{line}: {text.strip()[:80]}")
    for path in sorted((ROOT / "systemd").glob("*.toml")):
        for k, line in enumerate(path.read_text().splitlines(), 1):
            if RATING.search(line):
                hits.append(f"{path.relative_to(ROOT)}:{k}: {line.strip()[:80]}")
    assert not hits, "actuator ratings written outside suv.toml:\n" + "\n".join(hits)


def test_the_daemon_limits_are_the_calibration_ratings_and_those_the_parameter_file():
    v = load_vehicle("pals")
    from_toml = ((v.front.lss_torque_peak,) * 2 + (v.rear.lss_torque_peak,) * 2,
                 (v.front.lss_torque_continuous,) * 2 + (v.rear.lss_torque_continuous,) * 2)
    facts = json.loads(default_calibration_path().read_text())["vehicle"]["facts"]
    assert (tuple(facts["torque_peak"]), tuple(facts["torque_continuous"])) == from_toml
    assert tuple(actuator_ratings()) == from_toml
    assert PEAK_TORQUE == TorqueLimits().torque == from_toml[0]


def test_the_ratings_follow_the_calibration_file(tmp_path):
    doc = json.loads(default_calibration_path().read_text())
    doc["vehicle"]["facts"]["torque_peak"] = [200.0, 201.0, 202.0, 203.0]
    path = tmp_path / "cal.json"
    path.write_text(json.dumps(doc))
    assert actuator_ratings(str(path)).peak == (200.0, 201.0, 202.0, 203.0)


def test_the_step_bounds_its_limits_by_the_configured_calibrations_ratings(tmp_path):
    """The control step's limits are the configured ones, bounded by the ratings of
    the calibration it runs with, not the packaged one's (issue 19: a calibration
    of weaker actuators let the packaged peak through as the limit)."""
    import dataclasses

    import pytest

    from palsctl.config import Config
    from palsctl.errors import ConfigError
    from palsctl.runtime.step import ControlStep, load_calibration_for
    doc = json.loads(default_calibration_path().read_text())
    weak = [0.5 * p for p in doc["vehicle"]["facts"]["torque_peak"]]
    doc["vehicle"]["facts"]["torque_peak"] = weak
    doc["vehicle"]["facts"]["torque_continuous"] = [0.5 * c for c in doc["vehicle"]["facts"]["torque_continuous"]]
    path = tmp_path / "weak.json"
    path.write_text(json.dumps(doc))
    cfg = Config()
    cfg = dataclasses.replace(cfg, control=dataclasses.replace(cfg.control, calibration=str(path)))
    cal = load_calibration_for(cfg)
    with pytest.raises(ConfigError, match="beyond the calibration's actuator peak"):
        ControlStep(cfg, cal)                        # the packaged peak as the limit: above these actuators'
    within = dataclasses.replace(cfg, limits=dataclasses.replace(cfg.limits, torque_nm=tuple(weak)))
    step = ControlStep(within, cal)
    assert step.limits.torque == tuple(weak) and step.limits.peak == tuple(weak)
    assert ControlStep(Config(), load_calibration_for(Config())).limits.peak == PEAK_TORQUE
