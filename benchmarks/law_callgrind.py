"""The laws' and the gate's cost in instructions (callgrind), before and after
they became compiled kernels: a figure the shared machine's load does not move.
Prints instructions per cycle; asserts nothing.

  PYTHONPATH=. .venv/bin/python benchmarks/law_callgrind.py [--cycles 1000 4000]

Runs ``valgrind --tool=callgrind`` on this file's ``--run`` mode for each case
(``none``: the inputs alone; ``before`` and ``after``: benchmarks/law_speed.py's
FF_PID law + crossfade + gate cycle) at two cycle counts; the per-cycle figure
is the slope between them (start-up cancels) less ``none``'s slope (the
synthetic inputs). The garbage collector is off during the cycles so that the
counts repeat."""

from __future__ import annotations

import argparse
import gc
import math
import os
import re
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent


def run(which: str, n: int) -> None:
    """``n`` cycles of case ``which`` (the process valgrind watches)."""
    sys.path[:0] = [str(HERE), str(HERE.parent / "tests")]
    import law_speed
    from helpers import measurements
    ms = [measurements(roll=0.03 * math.sin(0.01 * k), pitch=0.01 * math.cos(0.013 * k),
                       roll_rate=0.1 * math.cos(0.01 * k), height_fl=0.01 * math.sin(0.01 * k),
                       height_fr=-0.01 * math.sin(0.01 * k), vehicle_speed=25.0) for k in range(n)]
    acc = [(0.5 * math.sin(0.02 * k), 6.0 * math.sin(0.01 * k)) for k in range(n)]
    cycle = {"before": law_speed.before, "after": law_speed.after}.get(which, lambda _: lambda m, a: None)("FF_PID")
    gc.collect()
    gc.disable()
    for m, a in zip(ms, acc):
        cycle(m, a)


def instructions(which: str, n: int) -> int:
    with tempfile.TemporaryDirectory() as tmp:
        out = subprocess.run(["valgrind", "--tool=callgrind", f"--callgrind-out-file={tmp}/cg.out", sys.executable,
                              __file__, "--run", which, str(n)], capture_output=True, text=True, timeout=1800,
                             env=dict(os.environ, PYTHONHASHSEED="0"))
    return int(re.search(r"Collected : (\d+)", out.stderr).group(1))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cycles", type=int, nargs=2, default=(1000, 4000), metavar=("FEW", "MANY"))
    ap.add_argument("--run", nargs=2, metavar=("CASE", "N"), help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.run:
        run(args.run[0], int(args.run[1]))
        return
    few, many = args.cycles
    slope = {w: (instructions(w, many) - instructions(w, few)) / (many - few) for w in ("none", "before", "after")}
    b, a = slope["before"] - slope["none"], slope["after"] - slope["none"]
    print(f"FF_PID law + gate, instructions per cycle (callgrind): before {b:,.0f}, after {a:,.0f}, {b / a:.1f}x")


if __name__ == "__main__":
    main()
