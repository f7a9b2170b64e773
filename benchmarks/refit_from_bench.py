"""Issue 12 item 7 end to end: record the fit's drives on the bench (palsctl in
PID mode closing the loop with the plant node over CAN, lockstep; the recorder
takes the daemon's telemetry and the plant's true tyre loads from
pals/<vid>/plant/truth), refit with `plant-sim fit --from` (the daemon's
telemetry; it prints the target's error against the truth beside it), and
compare with the batch fit shipped in palsctl/data/calibration.json. Prints the per-corner model difference; asserts
nothing. Long: the ISO 4138 cornering is 401 s of simulated time.

  .venv/bin/python benchmarks/refit_from_bench.py [--transport virtual] [--out runs/refit]
"""

import argparse
import subprocess
import sys
import time
from pathlib import Path

from plant_sim.bench.run import run_bench
from plant_sim.study.fit import DECELERATIONS

ap = argparse.ArgumentParser()
ap.add_argument("--transport", default="virtual", choices=("virtual",),
                help="the in-process bench (the node's CLI takes no manoeuvre parameters)")
ap.add_argument("--out", default="runs/refit")
args = ap.parse_args()

drives = [("steady-state-cornering", {})] + [("constant-deceleration", {"decel": d}) for d in DECELERATIONS]
recordings = []
for name, opts in drives:
    t0 = time.perf_counter()
    s = run_bench(name, mode="PID", transport=args.transport, out=args.out, options=opts)
    files = sorted(Path(s["run_dir"]).glob("*.mcap"))
    recordings += files
    print(f"{name} {opts}: {s['bench']['outcome']}, lockstep misses {s['bus']['lockstep_misses']}, "
          f"{time.perf_counter() - t0:.0f} s wall, {len(files)} recording(s)", flush=True)
cmd = [str(Path(sys.executable).with_name("plant-sim")), "fit", "--from", *map(str, recordings)]
print("$ " + " ".join(cmd), flush=True)
sys.exit(subprocess.run(cmd).returncode)
