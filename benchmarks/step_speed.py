"""The control step's share after the supervisor (issue 19: the crossfade,
handover, law, gate and ``note_command`` as one law_kernel call), this tree
against another commit's, side by side. Prints medians; asserts nothing.

  PYTHONPATH=. .venv/bin/python benchmarks/step_speed.py [--baseline main] [--rounds 5] [--cycles 4000]

Each leg runs in a fresh interpreter on its tree's sources (Cython extensions
built in place; a baseline's worktree under /tmp, as daemon_speed.py builds
it), legs interleaved over the rounds. The cycle is tests/test_steady_cycle.py's
(FF_PID, the Kalman source, every input message each cycle, ACTIVE after the
ramp; the receive states fed decoded values, as the batch does). Per cycle: the
whole ``ControlStep.__call__``, and its part after ``Supervisor.step``
returned (wrappers around both note the times; both trees pay them).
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
    """This interpreter's tree: per-cycle [us] of the step and of its part after the supervisor (the
    class's ``__call__`` and the supervisor's ``step`` wrapped here, in this leg's own interpreter)."""
    sys.path.insert(0, str(Path.cwd() / "tests"))
    import test_steady_cycle
    from palsctl.runtime.step import ControlStep
    from palsctl.safety import Supervisor
    clock = time.perf_counter_ns
    marks = []
    real_call, real_sup = ControlStep.__call__, Supervisor.step

    def call(self, inputs):
        t0 = clock()
        out = real_call(self, inputs)
        marks.append((t0, marks.pop(), clock()))
        return out

    def sup(self, *args, **kw):
        d = real_sup(self, *args, **kw)
        marks.append(clock())
        return d
    ControlStep.__call__, Supervisor.step = call, sup
    cycle = test_steady_cycle._driver()
    warm = 600
    for k in range(warm + cycles):
        out = cycle(k)
    assert out.decision.state.name == "ACTIVE" and out.decision.mode == "FF_PID", out.decision
    m = np.array(marks[warm:], dtype=np.int64)
    return {"whole": ((m[:, 2] - m[:, 0]) / 1000).tolist(), "after": ((m[:, 2] - m[:, 1]) / 1000).tolist()}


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
    got = {name: {"whole": [], "after": []} for name, _ in legs}
    print(f"load: {os.getloadavg()[0]:.2f} {os.getloadavg()[1]:.2f} {os.getloadavg()[2]:.2f}")
    for _ in range(a.rounds):
        for name, tree in legs:
            r = run_leg(tree, a.cycles)
            for k in r:
                got[name][k] += r[k]
    for name, r in got.items():
        print(f"  {name:20s} ControlStep call median {np.median(r['whole']):6.2f} us (p99 "
              f"{np.percentile(r['whole'], 99):6.2f}) | after the supervisor {np.median(r['after']):6.2f} us "
              f"(p99 {np.percentile(r['after'], 99):6.2f}), {len(r['whole'])} cycles")
    print(f"load: {os.getloadavg()[0]:.2f} {os.getloadavg()[1]:.2f} {os.getloadavg()[2]:.2f}")


if __name__ == "__main__":
    main()
