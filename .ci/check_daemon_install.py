#!/usr/bin/env python3
"""Check a daemon-only install (``make install-daemon PREFIX=...``) as an ECU
integrator would use it. Standard library only (runs with the host python3).

  .ci/check_daemon_install.py PREFIX [--wheel dist/pals-*.whl]

1. the wheel holds every tracked file of the packages (code and data:
   calibration.json, pals.dbc, suv.toml);
2. no package of the ``sim`` extra is installed unless a daemon dependency
   itself requires it (then it is named, with who pulls it);
3. the venv's size, the largest distributions, who requires them and what
   each direct dependency costs; fails above ``--max-mb`` (the 150 MB target);
4. ``palsctl check-config systemd/palsctl.toml`` exits 0 with the calibration;
5. ``palsctl run`` (the console script) starts in FF_PID and stops after a
   bounded number of cycles, exit 0;
6. tests/install_probe.py with the venv's python: FF_PID on a virtual bus
   reaches ACTIVE with feedforward, from the installed package alone;
7. the same probe with the kernel's W^X on (PR_SET_MDWE, Linux >= 6.3): what
   palsctl.service's MemoryDenyWriteExecute=yes relies on (no JIT, no
   writable-executable mappings); skipped with a note on older kernels;
8. the numeric kernels imported are the wheel's compiled extensions, not the
   interpreted .py (README, "The ECU build").
Each step prints its duration; exit 1 on the first failure.
"""

from __future__ import annotations

import argparse
import json
import re
import subprocess
import sys
import tempfile
import time
import zipfile
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
PACKAGES = ("palsctl", "plant_sim")
TARGET_MB = 150

# run by the venv's python: every distribution's normalised name, installed
# size (from its RECORD) and requirements (with their markers)
INVENTORY = r"""
import json, re
from importlib import metadata
def norm(n): return re.sub(r"[-_.]+", "-", n).lower()
out = {}
for d in metadata.distributions():
    size = sum((f.size or 0) for f in (d.files or []))
    out[norm(d.metadata["Name"])] = {"size": size, "requires": d.requires or []}
print(json.dumps(out))
"""


class Failed(Exception):
    pass


def step(name):
    def wrap(fn):
        def run(*a, **kw):
            t0 = time.monotonic()
            try:
                return fn(*a, **kw)
            finally:
                print(f"[check-daemon] {name}: {time.monotonic() - t0:.1f} s", flush=True)
        return run
    return wrap


def req_name(req: str) -> str:
    """The normalised distribution name of a requirement string."""
    return re.sub(r"[-_.]+", "-", re.split(r"[\s;\[<>=!~(]", req, maxsplit=1)[0]).lower()


def base_requirements(reqs: list[str]) -> list[str]:
    return [r for r in reqs if "extra ==" not in r.partition(";")[2]]


def extra_requirements(reqs: list[str], extra: str) -> set[str]:
    return {req_name(r) for r in reqs if f'extra == "{extra}"' in r.partition(";")[2]}


def closure(inv: dict, roots: list[str]) -> dict[str, set]:
    """Every installed distribution reachable from ``roots`` (the daemon's own
    requirements), with the set of distributions that require it."""
    required_by: dict[str, set] = {}
    todo = [(r, "pals") for r in roots]
    while todo:
        name, parent = todo.pop()
        if name not in inv:
            continue
        first = name not in required_by
        required_by.setdefault(name, set()).add(parent)
        if first:
            todo += [(req_name(r), name) for r in base_requirements(inv[name]["requires"])]
    return required_by


def megabytes(inv: dict, names) -> float:
    return sum(inv[n]["size"] for n in names) / 2**20


@step("wheel contents")
def check_wheel(wheel: Path) -> None:
    names = set(zipfile.ZipFile(wheel).namelist())
    tracked = subprocess.run(["git", "-C", str(REPO), "ls-files", *PACKAGES], capture_output=True, text=True,
                             check=True).stdout.split()
    missing = [f for f in tracked if f not in names]
    data = [f for f in tracked if not f.endswith(".py")]
    print(f"  {wheel.name}: {len(names)} entries; {len(tracked)} tracked package files, all present: "
          f"{not missing}; data files: {', '.join(data)}")
    if missing:
        raise Failed(f"missing from the wheel: {', '.join(missing)}")


@step("dependencies and size")
def check_inventory(prefix: Path, max_mb: float) -> None:
    inv = json.loads(subprocess.run([str(prefix / "bin" / "python"), "-c", INVENTORY], capture_output=True,
                                    text=True, check=True, cwd=tempfile.gettempdir()).stdout)
    pals = inv["pals"]["requires"]
    direct = [req_name(r) for r in base_requirements(pals)]
    required_by = closure(inv, direct)
    pulled_by = {n: ", ".join(sorted(p)) for n, p in required_by.items()}
    sim = extra_requirements(pals, "sim")
    leaked = sorted(n for n in sim & set(inv) if n not in pulled_by)
    transitive = sorted(n for n in sim & set(inv) if n in pulled_by)
    for n in transitive:
        print(f"  note: {n} (a sim dependency) is installed because {pulled_by[n]} requires it")
    if leaked:
        raise Failed(f"simulator dependencies in the daemon install: {', '.join(leaked)}")
    du_mb = int(subprocess.run(["du", "-sm", str(prefix)], capture_output=True, text=True, check=True)
                .stdout.split()[0])
    print(f"  daemon-only venv {prefix}: {du_mb} MB on disk (du -sm), target <= {TARGET_MB} MB: "
          f"{'met' if du_mb <= TARGET_MB else 'NOT met'}")
    print(f"  {'distribution':<22}{'MB':>7}  required by")
    for name, d in sorted(inv.items(), key=lambda kv: -kv[1]["size"])[:12]:
        print(f"  {name:<22}{d['size'] / 2**20:>7.1f}  {pulled_by.get(name, '-')}")
    total = megabytes(inv, required_by)
    print(f"  the daemon's distributions: {total:.1f} MB (RECORD sizes; du also counts blocks and the venv). "
          "What each direct dependency alone costs (itself and what only it pulls in):")
    for d in direct:
        rest = closure(inv, [x for x in direct if x != d])
        print(f"    {d:<20}{total - megabytes(inv, rest):>7.1f} MB")
    if du_mb > max_mb:
        raise Failed(f"daemon-only venv {du_mb} MB > {max_mb} MB")


@step("palsctl check-config systemd/palsctl.toml")
def check_config(prefix: Path) -> None:
    r = subprocess.run([str(prefix / "bin" / "palsctl"), "check-config", str(REPO / "systemd" / "palsctl.toml")],
                       capture_output=True, text=True, cwd=tempfile.gettempdir(), timeout=120)
    print(f"  exit {r.returncode}: {(r.stdout + r.stderr).strip()}")
    if r.returncode != 0 or "calibration loaded" not in r.stdout:
        raise Failed("check-config of the shipped configuration failed or found no calibration")


@step("palsctl run (FF_PID, bounded)")
def check_run(prefix: Path) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        cfg = Path(tmp) / "ff.toml"
        cfg.write_text('[bus]\ninterface = "virtual"\nchannel = "install-run"\n[control]\nmode = "FF_PID"\n'
                       '[telemetry]\nenabled = false\n')
        r = subprocess.run([str(prefix / "bin" / "palsctl"), "run", "--config", str(cfg), "--cycles", "250"],
                           capture_output=True, text=True, cwd=tmp, timeout=120)
    print(f"  exit {r.returncode}; last line: {r.stderr.strip().splitlines()[-1] if r.stderr.strip() else '-'}")
    if r.returncode != 0 or "mode FF_PID" not in r.stderr:
        raise Failed(f"palsctl run in FF_PID failed:\n{r.stderr}")


@step("FF_PID on the virtual bus reaches ACTIVE with feedforward")
def check_active(prefix: Path) -> None:
    r = subprocess.run([str(prefix / "bin" / "python"), str(REPO / "tests" / "install_probe.py")],
                       capture_output=True, text=True, cwd=tempfile.gettempdir(), timeout=300)
    lines = r.stdout.strip().splitlines()
    print(f"  {lines[-1] if lines else r.stderr[-2000:]}")
    if r.returncode != 0:
        raise Failed(f"install probe failed:\n{r.stderr[-4000:]}")


# run the probe with PR_SET_MDWE(PR_MDWE_REFUSE_EXEC_GAIN): no mapping may be
# writable and executable, nor become executable (inherited by every thread)
MDWE = r"""
import ctypes, runpy, sys
if ctypes.CDLL(None, use_errno=True).prctl(65, 1, 0, 0, 0) != 0:
    print("PR_SET_MDWE not supported by this kernel", file=sys.stderr)
    sys.exit(77)
sys.argv = sys.argv[1:]
runpy.run_path(sys.argv[0], run_name="__main__")
"""


@step("the same under W^X (PR_SET_MDWE)")
def check_active_wx(prefix: Path) -> None:
    r = subprocess.run([str(prefix / "bin" / "python"), "-c", MDWE, str(REPO / "tests" / "install_probe.py")],
                       capture_output=True, text=True, cwd=tempfile.gettempdir(), timeout=300)
    if r.returncode == 77:
        print(f"  skipped: {r.stderr.strip()}")
        return
    lines = r.stdout.strip().splitlines()
    print(f"  {lines[-1] if lines else r.stderr[-2000:]}")
    if r.returncode != 0:
        raise Failed(f"install probe under W^X failed (MemoryDenyWriteExecute=yes would too):\n{r.stderr[-4000:]}")


# run by the venv's python with the kernels' module names: where each was imported from
KERNELS = r"""
import importlib, json, sys
print(json.dumps({n: importlib.import_module(n).__spec__.origin for n in sys.argv[1:]}))
"""


def kernel_modules() -> list[str]:
    """The modules setup.py compiles (its KERNELS: the one list of them)."""
    text = (Path(__file__).resolve().parent.parent / "setup.py").read_text()
    return sorted(set(re.findall(r'"(palsctl(?:\.\w+)*\.\w+_kernel)"', text)))


@step("compiled kernels")
def check_kernels(prefix: Path) -> None:
    names = kernel_modules()
    if not names:
        raise Failed("no kernel module found in setup.py's KERNELS")
    r = subprocess.run([str(prefix / "bin" / "python"), "-c", KERNELS, *names], capture_output=True, text=True,
                       cwd=tempfile.gettempdir(), timeout=60)
    origins = json.loads(r.stdout) if r.returncode == 0 else {}
    print(f"  {origins or r.stderr[-2000:]}")
    interpreted = [m for m, o in origins.items() if not o.endswith(".so")]
    if not origins or interpreted:
        raise Failed(f"kernels not compiled in the install: {', '.join(interpreted) or r.stderr[-2000:]}")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("prefix", type=Path)
    ap.add_argument("--wheel", type=Path, help="default: the one wheel in dist/")
    ap.add_argument("--max-mb", type=float, default=TARGET_MB)
    args = ap.parse_args()
    wheel = args.wheel or next(iter(sorted((REPO / "dist").glob("pals-*.whl"))), None)
    try:
        if wheel is None:
            raise Failed("no wheel in dist/ (make wheel)")
        check_wheel(wheel)
        check_inventory(args.prefix, args.max_mb)
        check_config(args.prefix)
        check_run(args.prefix)
        check_active(args.prefix)
        check_active_wx(args.prefix)
        check_kernels(args.prefix)
    except (Failed, subprocess.CalledProcessError, subprocess.TimeoutExpired) as exc:
        print(f"[check-daemon] FAILED: {exc}", file=sys.stderr)
        return 1
    print("[check-daemon] ok")
    return 0


if __name__ == "__main__":
    sys.exit(main())
