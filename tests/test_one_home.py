"""One home per fact (issue 17 item 5, the loop period and the corner order).

The loop period lives in the configuration (``palsctl.config.LoopConfig.rate_hz``;
``LoopConfig.period``, ``default_period()``); the corner order in the bus contract
(``palsctl.contract``: the DBC's ``Rocker_Torque_Cmd`` signals). A source scan
fails when either is written a second time in the code; what the scan may still
find is listed below with the reason it is another fact."""

import ast
import dataclasses
import math
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SCANNED = ("palsctl", "plant_sim", "benchmarks")

# (file, text on the line): numbers equal to the period (0.002 s, 500 Hz, 2000 us)
# that are another fact
PERIOD_ALLOWED = {
    ("palsctl/config.py", "rate_hz: float = 500.0"): "the home itself",
    ("palsctl/config.py", '"rate_hz": (50.0, 2000.0)'): "the accepted range of loop.rate_hz",
    ("palsctl/config.py", '"ramp_time_s": (0.002, 0.05)'): "the accepted range of safety.ramp_time_s",
    ("palsctl/control/gains.py", "roll=PID(500.0, 5000.0, 4.0)"): "the paper's Table II roll Kp",
    ("palsctl/estimation/kalman.py", "Q_DENSITY = {"): "process-noise densities",
    ("palsctl/estimation/kalman.py", "AX: 0.3, DX: 0.2, VX: 0.01, BAX: 0.002}"): "process-noise densities",
    ("plant_sim/scenarios/manoeuvres.py", "rate: float = deg(500.0)"): "a steering rate [deg/s]",
    ("plant_sim/sim.py", "k % 500 == 0"): "how often the progress callback runs",
    ("plant_sim/vehicle/params.py", '_p("kg", 5.0, 500.0)'): "a parameter's accepted range",
    ("plant_sim/vehicle/params.py", '_p("1", 1.0, 500.0)'): "a parameter's accepted range",
    ("plant_sim/vehicle/params.py", '_p("Hz", 1.0, 500.0'): "a parameter's accepted range",
    ("plant_sim/vehicle/plant.py", "1e-5 <= dt <= 2e-3"): "the plant step's accepted range",
    ("plant_sim/bench/run.py", "[-2000:]"): "characters of a log tail",
    ("benchmarks/bench_realtime.py", "[-2000:]"): "characters of a log tail",
    ("benchmarks/campaign_speed.py", "n: int = 2000"): "a task count",
    ("benchmarks/ecu_compile.py", '"--cycles", type=int, default=2000'): "a cycle count",
    ("benchmarks/ecu_compile.py", "[-500:]"): "characters of an error message",
    ("palsctl/contract.py", '("IMU_Accel", "AccelX"): 500.0'): "a jerk bound [m/s^3] (plausibility in time)",
    ("palsctl/contract.py", '("IMU_Accel", "AccelY"): 500.0'): "a jerk bound [m/s^3] (plausibility in time)",
    ("palsctl/contract.py", '("Steering", "SteeringWheelAngle"): 2000.0'): "a hand-wheel rate bound [deg/s]",
    ("plant_sim/campaign/execute.py", '{exc}"[:500]'): "characters of an error message",
}
PERIOD_VALUES = (0.002, 500, 2000)


def _sources():
    for root in SCANNED:
        for path in sorted((ROOT / root).rglob("*.py")):
            rel = path.relative_to(ROOT).as_posix()
            text = path.read_text()
            yield rel, text, ast.parse(text, rel)


def _allowed(rel, line, allowed):
    return any(rel == f and snippet in line for f, snippet in allowed)


def test_the_loop_period_is_written_once():
    found = []
    for rel, text, tree in _sources():
        lines = text.splitlines()
        for node in ast.walk(tree):
            if (isinstance(node, ast.Constant) and type(node.value) in (int, float)
                    and any(math.isclose(node.value, v) for v in PERIOD_VALUES)):
                line = lines[node.lineno - 1]
                if not _allowed(rel, line, PERIOD_ALLOWED):
                    found.append(f"{rel}:{node.lineno}: {line.strip()}")
    assert not found, "the loop period written again (take palsctl.config's):\n" + "\n".join(found)


def _corner_names(node):
    """The string elements of a tuple/list literal, upper-cased."""
    if isinstance(node, (ast.Tuple, ast.List)):
        return [e.value.upper() for e in node.elts if isinstance(e, ast.Constant) and isinstance(e.value, str)]
    return []


def test_the_corner_order_is_written_once():
    order = ["FL", "FR", "RL", "RR"]
    found = []
    for rel, text, tree in _sources():
        for node in ast.walk(tree):
            names = _corner_names(node)
            if any(names[k:k + 4] == order for k in range(len(names) - 3)):
                found.append(f"{rel}:{node.lineno}: {ast.get_source_segment(text, node)}")
    assert not found, "the corner order written again (take palsctl.contract's):\n" + "\n".join(found)


def test_the_corner_order_comes_from_the_contract():
    from palsctl.contract import contract
    from plant_sim.campaign.spec import CORNERS as campaign_corners
    from plant_sim.vehicle import layout
    assert layout.CORNERS == contract().corners == ("FL", "FR", "RL", "RR")
    assert campaign_corners[1:] == contract().corners


@pytest.fixture
def period_4ms(monkeypatch):
    """The configuration's loop at 250 Hz (every law and tool must follow it)."""
    import palsctl.config
    monkeypatch.setattr(palsctl.config, "default_period", lambda: 0.004)
    return 0.004


def test_every_law_takes_the_configurations_period(period_4ms):
    from palsctl.control.controller import Controller
    from palsctl.control.feedforward import default_calibration_path, load_calibration
    from palsctl.control.gate import GatedLaw
    from palsctl.estimation.kalman import from_calibration
    cal = load_calibration(default_calibration_path(), "pals-suv")
    assert Controller("PID").dt == period_4ms
    assert Controller("FF_PID", cal).estimator.dt == period_4ms
    assert from_calibration(cal).dt == period_4ms
    assert GatedLaw(Controller("PID")).period == period_4ms


def test_the_simulator_runs_at_the_configured_period(period_4ms):
    from palsctl.config import Config, LoopConfig
    from plant_sim.scenarios.manoeuvres import StepSteer
    from plant_sim.sim import simulate
    from plant_sim.controllers import make_controller
    from plant_sim.vehicle.params import load_vehicle

    short = StepSteer(t_start=0.1, hold=0.1)
    assert simulate(load_vehicle("passive"), short).meta["control_period"] == period_4ms
    cfg = dataclasses.replace(Config(), loop=LoopConfig(rate_hz=250.0))
    ctl = make_controller("PID", cfg)
    assert ctl.period == 0.004
    assert simulate(load_vehicle("pals"), short, controller=ctl).meta["control_period"] == 0.004
    from plant_sim.errors import InputError
    with pytest.raises(InputError, match="configured for"):
        simulate(load_vehicle("pals"), short, controller=make_controller("PID", cfg), control_period=0.002)


def test_campaigns_and_the_loop_tool_take_the_configurations_period(period_4ms):
    from plant_sim.campaign.spec import ControllerSpec
    from plant_sim.study import loop
    assert ControllerSpec("passive", "passive").control_period == period_4ms
    f = [1.0, 10.0]
    default, at_4ms = loop.controller_response(1.0, 2.0, 0.1, 50.0, f), loop.controller_response(1.0, 2.0, 0.1, 50.0, f,
                                                                                                period_4ms)
    assert all((a == b).all() for a, b in zip(default, at_4ms))
