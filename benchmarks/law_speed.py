"""The laws' and the gate's share of the control step (issue 19 item 2), before
and after they became compiled kernels, side by side in one run. Prints medians
(interleaved repeats) and the ratio; asserts nothing.

  PYTHONPATH=. .venv/bin/python benchmarks/law_speed.py [--repeats 7]

Per cycle, as the step calls them on the 45 mph fishhook's recorded sensors
(FF_PID's law: the PID and the fitted feedforward; then the crossfade into
the gate and the gate at full scale):

* before: the object code the kernels replaced (tests/law_oracle.py), wrapped
  as it was (LawInputs in, a ControllerOutput of tuples out, the gate's tuples);
* after: ``Controller.update`` (law_kernel, compiled where the extension is
  built) and ``control.gate.Gate``'s propose/run.

Also the virtual bar's rung and the PID alone. ``extension`` says whether the
compiled kernels ran (``setup.py build_ext --inplace`` builds them)."""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))

import law_oracle  # noqa: E402

from palsctl.config import Config  # noqa: E402
from palsctl.control import law_kernel  # noqa: E402
from palsctl.control.controller import Controller, ControllerOutput, LawInputs, TorqueLimits  # noqa: E402
from palsctl.control.feedforward import default_calibration_path, load_calibration  # noqa: E402
from palsctl.control.gains import DEFAULT  # noqa: E402
from palsctl.control.gate import Gate  # noqa: E402
from palsctl.control.virtual_arb import VirtualAntiRollBar  # noqa: E402

CAL = load_calibration(default_calibration_path(), "pals-suv")
DT = Config().loop.period
MAX_STEP = TorqueLimits().rate * DT
LIMITS = TorqueLimits().torque


class _Given:
    def reset(self):
        pass


def recorded():
    """(inputs, accelerations) of the 45 mph fishhook under FF_PID, as the step sees them."""
    from palsctl.control.inputs import kinematic_accelerations
    from palsctl.runtime.batch import BatchController
    from plant_sim.scenarios.manoeuvres import get_manoeuvre
    from plant_sim.sim import MeasurementLog, simulate
    from plant_sim.vehicle.params import load_vehicle
    log = MeasurementLog(BatchController(Config(), mode="FF_PID"))
    simulate(load_vehicle("pals"), get_manoeuvre("fishhook", mes_mph=45), controller=log, seed=0,
             control_period=DT)
    ms = [m for _, m in log.samples]
    return ms, [kinematic_accelerations(m) for m in ms]


def before(mode):
    """The object code's cycle: law, ControllerOutput, crossfade, gate."""
    gains = DEFAULT[mode]
    model, delta = {"FF_PID": (CAL.fitted, law_oracle.fitted_delta_fz)}.get(mode, (None, None))
    law = law_oracle.Law(gains, CAL.facts, model, delta)
    state = {"torque": (0.0,) * 4, "sat": (0, 0, 0, 0)}

    def cycle(m, accel):
        law_in = LawInputs(m, accel, state["sat"])
        total, ff, pid = law.update(law_in.m, law_in.accel, DT, law_in.saturated)
        out = ControllerOutput(total, ff, pid, accel[0], accel[1], True)
        proposed = law_oracle.crossfade(1.0, out.total, state["torque"])
        state["torque"], _, state["sat"] = law_oracle.gate(proposed, 1.0, LIMITS, state["torque"], MAX_STEP)
    return cycle


def after(mode):
    """The kernels' cycle, as step.py calls them."""
    law = Controller(mode, CAL, DT, estimator=_Given()) if mode != "VIRTUAL_ARB" else VirtualAntiRollBar(CAL.facts)
    gate = Gate(LIMITS)
    state = {"torque": (0.0,) * 4, "sat": (0, 0, 0, 0)}

    def cycle(m, accel):
        out = law.update(LawInputs(m, accel, state["sat"]), DT)
        gate.propose(1.0, out.total, state["torque"])
        state["torque"], _, state["sat"] = gate.run(1.0, MAX_STEP)
    return cycle


def before_bar():
    state = {"torque": (0.0,) * 4}
    stiffness = (CAL.facts.anti_roll_bar_front, CAL.facts.anti_roll_bar_rear)

    def cycle(m, accel):
        heights = (m.height_fl, m.height_fr, m.height_rl, m.height_rr)
        out = law_oracle.bar_torques(CAL.facts, stiffness, heights)
        o = ControllerOutput(out, (0.0,) * 4, (0.0,) * 4, float("nan"), float("nan"), True, arb=out)
        proposed = law_oracle.crossfade(1.0, o.total, state["torque"])
        state["torque"], _, _ = law_oracle.gate(proposed, 1.0, LIMITS, state["torque"], MAX_STEP)
    return cycle


def per_cycle_us(cycle, ms, accels) -> float:
    """Median cost of one cycle [us] over the recording (timed per call)."""
    times = np.empty(len(ms))
    clock = time.perf_counter_ns
    for k, (m, a) in enumerate(zip(ms, accels)):
        t0 = clock()
        cycle(m, a)
        times[k] = clock() - t0
    return float(np.median(times)) / 1000.0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=7, help="interleaved repeats of each case (default 7)")
    args = ap.parse_args()
    ms, accels = recorded()
    extension = not law_kernel.__spec__.origin.endswith(".py")
    print(f"{len(ms)} cycles of the 45 mph fishhook; extension: {extension}; load {os.getloadavg()[0]:.1f}")
    cases = [("FF_PID law + gate", lambda: before("FF_PID"), lambda: after("FF_PID")),
             ("PID law + gate", lambda: before("PID"), lambda: after("PID")),
             ("virtual bar + gate", before_bar, lambda: after("VIRTUAL_ARB"))]
    for label, make_before, make_after in cases:
        b, a = [], []
        for _ in range(args.repeats):                 # interleaved: the load drifts alike for both
            b.append(per_cycle_us(make_before(), ms, accels))
            a.append(per_cycle_us(make_after(), ms, accels))
        mb, ma = float(np.median(b)), float(np.median(a))
        print(f"{label:<20}: before {mb:6.2f} us, after {ma:6.2f} us per cycle, {mb / ma:5.1f}x "
              f"(medians of {args.repeats} interleaved runs)")


if __name__ == "__main__":
    main()
