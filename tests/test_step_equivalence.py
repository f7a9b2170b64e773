"""The control step's torques are pinned to a recording: a fixed input sequence
(the PALS car's sensors under the shipped FF_PID in the 45 mph fishhook, where
the torque saturates and the PID's anti-windup acts) driven through the daemon's
step with a script of stale inputs, a ladder down and back up, a stall, a late
command, CAN error states, overruns, mode requests (one refused), a corner's
OVERCURRENT report and its re-arming. ``tests/data/step_golden.npz`` holds the
inputs and what the step decided each cycle (torque, state, rung, fault bits),
recorded by running this file (``python tests/test_step_equivalence.py``) on
the code before the refactor of issue 19 (the shape: one Law protocol, the gate
alone saturating): a refactor that means to change no behaviour must give the
same torques to 1e-9 N m. Differences the refactor made on purpose are listed in
``EXPLAINED`` with the reason, cycle by cycle.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from palsctl.config import Config
from palsctl.contract import contract
from palsctl.control.inputs import FIELDS, ControllerInputs
from palsctl.runtime.batch import BatchController

GOLDEN = Path(__file__).parent / "data" / "step_golden.npz"
C = contract()
RUNGS = ("OFF", "PID", "FF_PID", "FF_SS_PID", "VIRTUAL_ARB")
# the script: time [s] -> what happens (the harness below reads it)
WITHHELD = {"IMU_Rate": (1.5, 1.8), "Steering": (2.5, 2.7), "Actuator_Health": (2.9, 3.0)}
STALLS = {3.2: 6, 3.6: 15}          # t [s] -> periods skipped (6: a stall the gate bridges; 15: a late command)
CAN_STATES = ((4.0, 4.3, "error-passive"), (4.5, 4.52, "bus-off"))
OVERRUNS = {5.0: 60}
REQUESTS = {5.5: "PID", 5.8: "SPORT", 6.0: "FF_PID", 6.3: "FF_SS_PID", 7.5: "OFF", 7.7: "FF_PID"}
REPORT = ("RL", 6.8, C.actuator_fault_bits["OVERCURRENT"], 7.5)     # corner, from, bits, until [s]


def measurements() -> tuple[np.ndarray, np.ndarray]:
    """The recorded sensor sequence: (t [s], ControllerInputs rows)."""
    from plant_sim.scenarios.manoeuvres import get_manoeuvre
    from plant_sim.sim import MeasurementLog, simulate
    from plant_sim.vehicle.params import load_vehicle
    log = MeasurementLog(BatchController(Config(), mode="FF_PID"))
    simulate(load_vehicle("pals"), get_manoeuvre("fishhook", mes_mph=45), controller=log, seed=0,
             control_period=Config().loop.period)
    return np.array([t for t, _ in log.samples]), np.array([[getattr(m, f) for f in FIELDS] for _, m in log.samples])


def run(t_in: np.ndarray, rows: np.ndarray) -> dict:
    """Drive the daemon's step (through the batch's bus feed) over the script;
    the measured torques are the last command with 0.3 N m of noise (a live
    current-based estimate: a reading that never moves is a silent corner)."""
    batch = BatchController(Config(), mode="FF_PID")
    batch.withheld = {}
    out = {k: [] for k in ("t_cycle", "torque", "state", "rung", "faults")}
    last = (0.0,) * 4
    noise = np.random.default_rng(0)
    skip_until = -1.0
    for t, row in zip(t_in, rows):
        t = float(t)
        if t < skip_until - 1e-9:
            continue
        for period, n in STALLS.items():
            if abs(t - period) < 1e-6:
                skip_until = t + n * batch.period
        if skip_until > t + 1e-9:
            continue
        meas = np.asarray(last) + noise.normal(0.0, 0.3, 4)
        m = ControllerInputs(*row)._replace(meas_torque_fl=meas[0], meas_torque_fr=meas[1],
                                            meas_torque_rl=meas[2], meas_torque_rr=meas[3])
        batch.withheld = {msg: start for msg, (start, stop) in WITHHELD.items() if t < stop}
        corner, start, bits, until = REPORT
        batch.reports = {corner: (start, bits)} if t < until else {}
        can = next((s for a, b, s in CAN_STATES if a <= t < b), "error-active")
        requests = [mode for tr, mode in REQUESTS.items() if abs(t - tr) < 1e-6]
        overruns = sum(n for to, n in OVERRUNS.items() if abs(t - to) < 1e-6)
        last, d = cycle(batch, m, t, can, requests, overruns)
        out["t_cycle"].append(t)
        out["torque"].append(last)
        out["state"].append(int(d.state))
        out["rung"].append(RUNGS.index(d.mode))
        out["faults"].append(int(d.faults))
    return {k: np.array(v) for k, v in out.items()} | {"t": np.array(t_in), "rows": rows}


def cycle(batch, m, t, can, requests, overruns):
    """One cycle: the CAN state, overruns and mode requests in the step's inputs
    (before issue 19's refactor they went through the step's side doors)."""
    torque = batch.update(m, t, can, overruns, tuple((mode, "test") for mode in requests))
    return torque, batch.step.decision


# Differences the refactor made on purpose: (from, to [s], largest [N m], why). Everything else agrees
# to 1e-9 N m, saturated stretches, ramps, SAFE ramp-outs, the stall and the corner's re-allocation included.
EXPLAINED = (
    (1.546, 1.548, 10.0, "the virtual bar's own slew (3000 N m/s from its first output, on its share of the "
                         "crossfade) is the gate's now, on the command once the crossfade is over: two frames"),
    (1.898, 1.934, 100.0, "PID -> FF_PID: the FF law's own slew from the handover's command (20 N m a frame on "
                          "its share inside the crossfade, a second rate formula) is gone; the gate's holds"),
    (5.500, 5.511, 10.0, "FF_PID -> PID: the same double slew in the crossfade"),
    (5.511, 5.999, 0.02, "the PID's anti-windup read its own stale flags from its last run (2.8 s, all corners "
                         "saturated) for 14 cycles after the handover; it reads the gate's flags of the previous "
                         "cycle now, so its integral differs by 0.016 N m until the next handover (6.0 s)"),
    (6.000, 6.036, 10.0, "PID -> FF_PID: the double slew in the crossfade again"),
)


@pytest.fixture(scope="module")
def golden():
    return dict(np.load(GOLDEN))


def test_the_script_visits_every_rung_and_state(golden):
    """The recording is worth pinning: it saturates, walks the ladder, goes SAFE
    and DEGRADED, and runs every mode it requests."""
    rungs = {RUNGS[i] for i in golden["rung"]}
    assert {"PID", "FF_PID", "FF_SS_PID", "VIRTUAL_ARB", "OFF"} <= rungs
    states = set(golden["state"])
    assert {0, 1, 2, 3} <= states, states          # INIT, ACTIVE, DEGRADED, SAFE (the DBC's table)
    assert np.max(np.abs(golden["torque"])) == pytest.approx(max(Config().limits.torque_nm))


def test_the_step_gives_the_recorded_torques(golden):
    got = run(golden["t"], golden["rows"])
    n = len(golden["torque"])
    assert len(got["torque"]) == n
    diff = np.max(np.abs(got["torque"] - golden["torque"]), axis=1)
    t = golden["t_cycle"]
    allowed = np.full(n, 1e-9)
    for t0, t1, bound, _ in EXPLAINED:
        allowed[(t >= t0 - 1e-6) & (t <= t1 + 1e-6)] = bound
    bad = np.nonzero(diff > allowed)[0]
    assert not len(bad), (f"{len(bad)} cycles differ, first at t={t[bad[0]]:.3f}s: "
                          f"{got['torque'][bad[0]]} vs {golden['torque'][bad[0]]}")
    for k in ("state", "rung", "faults"):
        assert np.array_equal(got[k], golden[k]), k


if __name__ == "__main__":          # record the golden file (on the code it pins)
    rec = run(*measurements())
    np.savez_compressed(GOLDEN, **rec)
    print(f"{GOLDEN}: {len(rec['torque'])} cycles", file=sys.stderr)
