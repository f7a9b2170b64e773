"""The batch simulator's speed (issue 19, item 4). Prints medians; asserts nothing.

  PYTHONPATH=. .venv/bin/python benchmarks/batch_speed.py [--repeats 5] [--manoeuvre fishhook] [--mph 45]
                                                         [--controller-time]

Per case -- the passive car, the PALS car without a controller (its plant
alone), and the PALS car with the daemon's step in PID and FF_PID
(``plant_sim.controllers.make_controller``) -- interleaved so that every case
sees the same machine load: the run's own real-time factor (its summary's
``realtime_factor``: simulated time over the loop's wall time), the CPU time
per control period of the whole ``simulate`` call (``time.process_time``:
what the load on a shared machine does not inflate) and the run's wall time
against the passive car's run beside it (repeat by repeat, then the median).
``--controller-time`` also sums the CPU time inside the controller's
``update_vector`` (the batch's bus and the daemon's step) -- its two clock
reads a period then inflate the controlled runs' figures. Run it with another
tree first on ``PYTHONPATH`` to compare two versions of the loop on the same
machine.
"""

from __future__ import annotations

import argparse
import statistics
import time

from plant_sim.controllers import make_controller
from plant_sim.scenarios.manoeuvres import get_manoeuvre
from plant_sim.sim import simulate
from plant_sim.vehicle.params import load_vehicle

CASES = (("passive", None, "passive"), ("PALS, no controller", None, "pals"), ("PALS-PID", "PID", "pals"),
         ("FF-PID-non", "FF_PID", "pals"))


def timed(controller):
    """``controller`` with its ``update_vector`` (the loop's call of the daemon's
    step) wrapped to sum its CPU time [s] in ``controller.cpu`` (an instance
    attribute shadowing the method)."""
    update = controller.update_vector
    controller.cpu = 0.0

    def update_timed(v, t):
        c0 = time.process_time()
        out = update(v, t)
        controller.cpu += time.process_time() - c0
        return out

    controller.update_vector = update_timed
    return controller


def one(mode, car, man, controller_time: bool):
    """(the run's own real-time factor, CPU us per period of ``simulate``, of it
    the controller's or None, and the run's wall time [s]: its summary's)."""
    vehicle = load_vehicle(car)
    controller = make_controller(mode)
    if controller is not None and controller_time:
        timed(controller)
    c0 = time.process_time()
    r = simulate(vehicle, man, controller=controller)
    cpu = time.process_time() - c0
    n = len(r.t)
    spent = getattr(controller, "cpu", None)
    return r.realtime_factor, 1e6 * cpu / n, (1e6 * spent / n if spent is not None else None), r.wall_time


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--manoeuvre", default="fishhook")
    ap.add_argument("--mph", type=float, default=45.0)
    ap.add_argument("--controller-time", action="store_true", help="time the controller's calls too")
    args = ap.parse_args()
    man = get_manoeuvre(args.manoeuvre, **({"mes_mph": args.mph} if args.manoeuvre == "fishhook" else {}))
    for _, mode, car in CASES:
        one(mode, car, man, False)                        # warm-up: numba's cache, imports
    rows = {name: [] for name, _, _ in CASES}
    for _ in range(args.repeats):
        for name, mode, car in CASES:
            rows[name].append(one(mode, car, man, args.controller_time))
    import plant_sim
    print(f"{plant_sim.__file__}: {man.name}, {args.repeats} interleaved repeats, medians (range)")
    for name, mode, _ in CASES:
        rtf = [r[0] for r in rows[name]]
        cpu = statistics.median(r[1] for r in rows[name])
        ratio = statistics.median(a[3] / b[3] for a, b in zip(rows[name], rows["passive"]))
        line = (f"  {name:<20} {statistics.median(rtf):6.1f} x real time ({min(rtf):.0f}-{max(rtf):.0f}), "
                f"{cpu:5.1f} us CPU per period; wall time {ratio:.2f} x the passive car's")
        if rows[name][0][2] is not None:
            step = statistics.median(r[2] for r in rows[name])
            line += f"; controller.update_vector {step:5.1f} us ({100 * step / cpu:.0f} %)"
        print(line)


if __name__ == "__main__":
    main()
