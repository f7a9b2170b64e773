"""The batch simulator's speed (issue 19, item 4). Prints medians; asserts nothing.

  PYTHONPATH=. .venv/bin/python benchmarks/batch_speed.py [--repeats 5] [--manoeuvre fishhook] [--mph 45]

Per case (the passive car, then the PALS car with the daemon's step in PID and
FF_PID, ``plant_sim.controllers.make_controller``), interleaved so that every
case sees the same machine load: the run's own real-time factor (its summary's
``realtime_factor``: simulated time over wall time), the CPU time per control
period (``time.process_time``: what the load on a shared machine does not
inflate), and for the controlled runs the CPU time inside the controller's
``update`` (the BatchController: its bus round trip and the daemon's step) and
the share of the period it takes. Run it with another tree first on
``PYTHONPATH`` to compare two versions of the loop on the same machine.

Measured (issue 19 item 4, 45 mph fishhook, 2 shared cores at load 1.8-3.7,
the tree before (f03e0ce) and after, interleaved, --repeats 3, five rounds):
passive 18.0-24.4 -> 13.9-20.7 us CPU per period (108-112 x -> 143-145 x real
time in the quieter rounds); PID 97-137 -> 90-134 us, FF_PID 102-146 -> 94-141
us, of which the controller (today's step and its bus round trip) 71-77 %.
"""

from __future__ import annotations

import argparse
import statistics
import time

from plant_sim.controllers import make_controller
from plant_sim.scenarios.manoeuvres import get_manoeuvre
from plant_sim.sim import simulate
from plant_sim.vehicle.params import load_vehicle

CASES = ((None, "passive"), ("PID", "pals"), ("FF_PID", "pals"))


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


def one(mode, car, man):
    """(the run's own real-time factor, CPU us per period of the loop, of it the
    controller's or None, and the run's wall time [s]: its summary's)."""
    vehicle = load_vehicle(car)
    controller = make_controller(mode)
    if controller is not None:
        timed(controller)
    c0 = time.process_time()
    r = simulate(vehicle, man, controller=controller)
    cpu = time.process_time() - c0
    n = len(r.t)
    return (r.realtime_factor, 1e6 * cpu / n, (1e6 * controller.cpu / n if controller is not None else None),
            r.wall_time)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--manoeuvre", default="fishhook")
    ap.add_argument("--mph", type=float, default=45.0)
    args = ap.parse_args()
    man = get_manoeuvre(args.manoeuvre, **({"mes_mph": args.mph} if args.manoeuvre == "fishhook" else {}))
    for mode, car in CASES:
        one(mode, car, man)                               # warm-up: numba's cache, imports
    rows = {mode: [] for mode, _ in CASES}
    for _ in range(args.repeats):
        for mode, car in CASES:
            rows[mode].append(one(mode, car, man))
    import plant_sim
    print(f"{plant_sim.__file__}: {man.name}, {args.repeats} interleaved repeats, medians")
    for mode, car in CASES:
        rtf = statistics.median(r[0] for r in rows[mode])
        cpu = statistics.median(r[1] for r in rows[mode])
        line = f"  {mode or 'passive':<8} {rtf:7.1f} x real time (wall), {cpu:6.1f} us CPU per period"
        if mode is not None:
            step = statistics.median(r[2] for r in rows[mode])
            # the run's wall time against the passive car's run beside it, repeat by repeat
            ratio = statistics.median(a[3] / b[3] for a, b in zip(rows[mode], rows[None]))
            line += (f"; controller.update_vector {step:6.1f} us ({100 * step / cpu:.0f} %); wall time "
                     f"{ratio:.2f} x the passive car's")
        print(line)


if __name__ == "__main__":
    main()
