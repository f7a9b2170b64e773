"""The control step's share after the supervisor (issue 19: the crossfade,
handover, law, gate and ``note_command`` as one law_kernel call), this tree
against another commit's, side by side. Prints medians; asserts nothing.

  PYTHONPATH=. .venv/bin/python benchmarks/step_speed.py [--baseline main] [--rounds 5] [--cycles 4000]

Each leg runs in a fresh interpreter on its tree's sources (Cython extensions
built in place; a baseline's worktree under /tmp, as daemon_speed.py builds
it), legs interleaved over the rounds. The cycle is tests/test_steady_cycle.py's
(FF_PID, the Kalman source, every input message each cycle, ACTIVE after the
ramp; the receive states fed decoded values, as the batch does). Per cycle: the
whole step the driver calls (``ControlStep.cycle`` on a tree with the cycle
kernel, else ``ControlStep.__call__``); on a tree without it also the part
after ``Supervisor.step`` returned, and the call without the estimator's
(``AccelerationKF.update``) and the supervisor's calls in it: the step's own
glue, laws and gate (wrappers note the times; both trees pay them).

Measured (issue 19, the orchestration after the supervisor into one
``law_kernel.step`` call; --baseline 20498a3, the tree before it, --rounds 5
--cycles 4000, 20000 cycles a side, 2 shared cores at load 5.3): after the
supervisor 3.83 -> 1.99 us median (p99 19.3 -> 6.3 us); the step without the
estimator and the supervisor 5.74 -> 3.74 us; the whole call 14.67 -> 12.21 us.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np


def leg(cycles: int) -> dict:
    """This interpreter's tree: per-cycle [us] of the step, of its part after the supervisor, and of
    the estimator's and the supervisor's calls in it (the classes' methods wrapped here, in this leg's
    own interpreter)."""
    sys.path.insert(0, str(Path.cwd() / "tests"))
    import test_steady_cycle
    from palsctl.estimation.kalman import AccelerationKF
    from palsctl.runtime.step import ControlStep
    from palsctl.safety import Supervisor
    clock = time.perf_counter_ns
    rows, row = [], {}

    def wrap(cls, name, key, before, after):
        real = getattr(cls, name)

        def call(self, *args, **kw):
            t0 = clock()
            if before:
                row.clear()
            out = real(self, *args, **kw)
            t1 = clock()
            row[key] = (t0, t1)
            if after:
                rows.append(dict(row))
            return out
        setattr(cls, name, call)
    # the step the steady-cycle driver calls: ControlStep.cycle where the tree has the cycle kernel (the
    # supervisor and the estimator then run inside it, in C: their parts are not told apart), else __call__
    wrap(ControlStep, "cycle" if hasattr(ControlStep, "cycle") else "__call__", "call", True, True)
    wrap(Supervisor, "step", "sup", False, False)
    wrap(AccelerationKF, "update", "est", False, False)
    cycle = test_steady_cycle._driver()
    warm = 600
    for k in range(warm + cycles):
        out = cycle(k)
    assert out.decision.state.name == "ACTIVE" and out.decision.mode == "FF_PID", out.decision
    us = {"whole": [], "after": [], "glue": []}
    for r in rows[warm:]:
        c0, c1 = r["call"]
        us["whole"].append((c1 - c0) / 1000)
        if "sup" in r:                      # the Python path: the supervisor's and the estimator's calls apart
            (s0, s1), (e0, e1) = r["sup"], r.get("est", (0, 0))
            us["after"].append((c1 - s1) / 1000)
            us["glue"].append((c1 - c0 - (s1 - s0) - (e1 - e0)) / 1000)
    return us


def run_leg(tree: Path, cycles: int) -> dict:
    argv = [sys.executable, str(Path(__file__).resolve()), "--leg", "--cycles", str(cycles)]
    out = subprocess.run(argv, env=dict(os.environ, PYTHONPATH=str(tree)), capture_output=True, text=True,
                         timeout=900, cwd=tree)
    if out.returncode != 0:
        raise SystemExit(f"leg failed ({tree}): {out.stderr[-1500:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--leg", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--baseline", default="main", help="git ref to compare with (default main)")
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--cycles", type=int, default=4000)
    a = ap.parse_args()
    if a.leg:
        print(json.dumps(leg(a.cycles)))
        return
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from daemon_speed import baseline_tree
    here = Path(__file__).resolve().parent.parent
    legs = [("this tree", here), (f"baseline {a.baseline}", baseline_tree(a.baseline))]
    got = {name: {"whole": [], "after": [], "glue": []} for name, _ in legs}
    print(f"load: {os.getloadavg()[0]:.2f} {os.getloadavg()[1]:.2f} {os.getloadavg()[2]:.2f}")
    for _ in range(a.rounds):
        for name, tree in legs:
            r = run_leg(tree, a.cycles)
            for k in r:
                got[name][k] += r[k]
    for name, r in got.items():
        line = (f"  {name:16s} ControlStep call median {np.median(r['whole']):6.2f} us (p99 "
                f"{np.percentile(r['whole'], 99):6.2f}), {len(r['whole'])} cycles")
        if len(r["after"]) == len(r["whole"]):
            line += (f" | after the supervisor {np.median(r['after']):5.2f} us (p99 {np.percentile(r['after'], 99):5.2f})"
                     f" | all but the estimator and the supervisor {np.median(r['glue']):5.2f} us "
                     f"(p99 {np.percentile(r['glue'], 99):5.2f})")
        else:
            line += " | the supervisor and the estimator inside the cycle kernel (not told apart)"
        print(line)
    print(f"load: {os.getloadavg()[0]:.2f} {os.getloadavg()[1]:.2f} {os.getloadavg()[2]:.2f}")


if __name__ == "__main__":
    main()
