"""The ECU build, measured (issue 19 item 3): how the daemon's numeric kernels
get compiled for a hardened ECU install. Every candidate side by side in one
run; prints medians and the decision's inputs, asserts nothing.

  .venv/bin/python benchmarks/ecu_compile.py [--daemon-venv PREFIX ...] [--baseline REV] [--build-venv VENV]

1. cost per cycle of the Kalman estimator (``AccelerationKF.update``, what the
   daemon pays each cycle), blocks interleaved across the
   candidates, medians: the numpy form of ``--baseline`` (the estimator before
   the loop kernel) interpreted (the daemon-only install until then) and under
   numba; the loop kernel (palsctl/estimation/kalman_kernel.py) interpreted,
   under numba and compiled by Cython (the wheel's extension: installed, or
   ``setup.py build_ext --inplace`` in a checkout); with ``--build-venv`` (a
   venv with Cython): the numpy form compiled by Cython as it is (the
   loop kernel under mypyc is no longer built: since its cycle runs over the
   input vector it imports its package's layouts and the driver-input kernel,
   so one file alone does not compile; the README keeps the figure measured
   before);
2. install size: each ``--daemon-venv`` (``make install-daemon``) on disk, the
   extension's size, and what numba + llvmlite would add (their RECORD sizes);
3. start-up to READY=1: ``PREFIX/bin/palsctl run`` with a NOTIFY_SOCKET,
   median of ``--starts``; beside it what a numba daemon adds: ``import
   numba`` and the kernels' compilation with an empty and with a warm cache;
4. ``systemd-analyze security`` of palsctl.service as shipped and as numba's
   JIT would need it (MemoryDenyWriteExecute=no, a CacheDirectory= for its cache);
5. the wheels' tags, and the kernel's generated C cross-compiled for aarch64
   when ``aarch64-linux-gnu-gcc`` is installed (apt: gcc-aarch64-linux-gnu,
   libc6-dev-arm64-cross), with the host's Python headers (a wheel for the ECU
   is built with the target's: README, "The ECU build").
"""

from __future__ import annotations

import argparse
import importlib.machinery
import importlib.util
import json
import math
import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from importlib import metadata
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO / "tests"))

from helpers import measurements  # noqa: E402
from palsctl.config import default_period  # noqa: E402
from palsctl.control.feedforward import default_calibration_path, load_calibration  # noqa: E402
from palsctl.control import input_kernel  # noqa: E402
from palsctl.estimation import kalman, kalman_kernel  # noqa: E402
from source_first import interpreted  # noqa: E402

CAL = load_calibration(default_calibration_path(), "pals-suv")
KERNEL_PY = REPO / "palsctl" / "estimation" / "kalman_kernel.py"
DT = default_period()                # [s] the loop's period
TURN = measurements(accel_y=4.0, yaw_rate=4.0 / 27.0, vehicle_speed=27.0, steering_wheel_angle=math.radians(20.0))


def load(name: str, path: Path):
    """Module ``name`` from ``path`` (.py interpreted, or an extension; an extension's ``name`` is its own)."""
    cls = importlib.machinery.SourceFileLoader if path.suffix == ".py" else importlib.machinery.ExtensionFileLoader
    loader = cls(name, str(path))
    module = importlib.util.module_from_spec(importlib.util.spec_from_loader(name, loader))
    if path.suffix == ".py":
        sys.modules[name] = module          # numba's disk cache finds a kernel's module by name
    loader.exec_module(module)
    return module


def numpy_form(rev: str, tmp: Path) -> Path | None:
    """kalman.py of git revision ``rev`` (the numpy form), imports made absolute, as tmp/kalman_numpy.py."""
    r = subprocess.run(["git", "-C", str(REPO), "show", f"{rev}:palsctl/estimation/kalman.py"],
                       capture_output=True, text=True)
    if r.returncode != 0 or "kalman_kernel" in r.stdout:
        return None
    src = r.stdout.replace("from ..", "from palsctl.").replace("from .facts", "from palsctl.estimation.facts")
    path = tmp / "kalman_numpy.py"
    path.write_text(src)
    return path


def build(venv: Path, tmp: Path, numpy_py: Path | None) -> dict[str, Path]:
    """Extensions built with ``venv``'s Cython in ``tmp``: {candidate: .so}."""
    out = {}
    if numpy_py is not None and (venv / "bin" / "cythonize").exists():
        d = tmp / "cython-numpy"
        d.mkdir()
        shutil.copy(numpy_py, d)
        subprocess.run([str(venv / "bin" / "cythonize"), "-i", "-3", "kalman_numpy.py"], cwd=d,
                       capture_output=True, check=True)
        out["numpy form, Cython as it is"] = next(d.glob("kalman_numpy*.so"))
    return out


def on_kernel(module):
    """An estimator whose cycle is ``module``'s ``update`` (the loop kernel's source, interpreted)."""
    kf = kalman.from_calibration(CAL)
    kf.run_kernel(module.update, interpreted=True)
    return kf


def with_numba(source, inputs):
    """An estimator running the loop kernel's source ``source`` (its helpers
    from it and from the driver-input kernel's source ``inputs``) through numba."""
    from palsctl.compiled import compiled
    helpers = tuple(getattr(inputs if h.__module__ == input_kernel.__name__ else source, h.__name__)
                    for h in kalman.HELPERS)
    kf = kalman.from_calibration(CAL)
    kf.run_kernel(compiled(source.update, helpers), interpreted=False)
    return kf


def candidates(args, tmp: Path) -> dict:
    """{name: (estimator, loop kernel?)}; names of those not measurable here map to a reason."""
    out: dict = {}
    numpy_py = numpy_form(args.baseline, tmp)
    source, inputs = interpreted(kalman_kernel), interpreted(input_kernel)
    built = build(args.build_venv, tmp, numpy_py) if args.build_venv else {}
    if numpy_py is not None:
        old = load("kalman_numpy", numpy_py)
        out["numpy form, interpreted (the daemon until now)"] = (old.from_calibration(CAL), False)
        try:
            import numba  # noqa: F401
            out["numpy form, numba"] = (old.from_calibration(CAL, compiled=True), False)
        except ImportError:
            out["numpy form, numba"] = "numba not installed"
    else:
        out["numpy form"] = f"--baseline {args.baseline} has no numpy-form estimator"
    if "numpy form, Cython as it is" in built:
        out["numpy form, Cython as it is"] = (load("kalman_numpy", built["numpy form, Cython as it is"])
                                              .from_calibration(CAL), False)
    out["loops, interpreted"] = (on_kernel(source), True)
    if not args.build_venv:
        out["numpy form Cython as is"] = "pass --build-venv (a venv with Cython)"
    try:
        import numba  # noqa: F401, F811
        out["loops, numba"] = (with_numba(source, inputs), True)
    except ImportError:
        out["loops, numba"] = "numba not installed"
    if kalman_kernel.__spec__.origin.endswith(".py"):
        out["loops, Cython (the wheel's)"] = "extension not built (pip install . or setup.py build_ext --inplace)"
    else:
        out["loops, Cython (the wheel's)"] = (kalman.from_calibration(CAL), True)
    return out


def cycle_cost(cands: dict, blocks: int, n: int) -> None:
    live = {k: v for k, v in cands.items() if isinstance(v, tuple)}
    t = 0.0
    for kf, _ in live.values():
        for _ in range(50):
            t += DT
            kf.update(TURN, t)
    upd: dict = {k: [] for k in live}
    for b in range(blocks):
        for name, (kf, loops) in live.items():
            m = max(n // 50, 20) if name.endswith("interpreted") and loops else n
            t0 = time.perf_counter_ns()
            for i in range(m):
                kf.update(TURN, t + (b * n + i) * DT)
            upd[name].append((time.perf_counter_ns() - t0) / m / 1e3)
    ref = "numpy form, interpreted (the daemon until now)"
    print(f"1. Kalman estimator per cycle, {blocks} interleaved blocks, medians [us] (load average "
          f"{os.getloadavg()[0]:.1f}; yardstick below)")
    print(f"   {'candidate':<48}{'update()':>10}{'vs today':>10}")
    for name, v in cands.items():
        if not isinstance(v, tuple):
            print(f"   {name:<48}  not measured: {v}")
            continue
        u = float(np.median(upd[name]))
        ratio = f"{np.median(upd[ref]) / u:9.1f}x" if ref in upd else ""
        print(f"   {name:<48}{u:10.1f}{ratio}")
    yard = subprocess.run([sys.executable, "-m", "timeit", "sum(range(1000))"], capture_output=True, text=True)
    print(f"   yardstick python -m timeit 'sum(range(1000))': {yard.stdout.strip()}")


def dist_mb(*names: str) -> float:
    total = 0
    for n in names:
        try:
            total += sum((f.size or 0) for f in (metadata.distribution(n).files or []))
        except metadata.PackageNotFoundError:
            return math.nan
    return total / 2**20


def install_size(prefixes: list[Path]) -> None:
    print("2. install size")
    for p in prefixes:
        if not (p / "bin" / "palsctl").exists():
            print(f"   {p}: not a daemon install (make install-daemon PREFIX={p})")
            continue
        mb = subprocess.run(["du", "-sm", str(p)], capture_output=True, text=True).stdout.split()[0]
        so = sorted(p.glob("lib/python*/site-packages/palsctl/**/*.so"))
        ext = ", ".join(f"{s.name} {s.stat().st_size / 1024:.0f} kB" for s in so) or "no extension (pure wheel)"
        print(f"   {p}: {mb} MB (du -sm); {ext}")
    print(f"   numba + llvmlite (what a numba daemon adds; RECORD sizes in this venv): "
          f"{dist_mb('numba', 'llvmlite'):.0f} MB; the Cython build needs Cython at build time only "
          f"(run time: the extension alone)")


READY_CFG = """[bus]
interface = "virtual"
channel = "ecu-startup"
[control]
mode = "FF_PID"
[telemetry]
listen = ["tcp/127.0.0.1:{port}"]
"""


def time_to_ready(prefix: Path, port: int, tmp: Path) -> float:
    """Seconds from spawning ``palsctl run`` to its READY=1 datagram (NaN if none within 60 s)."""
    cfg = tmp / "ready.toml"
    cfg.write_text(READY_CFG.format(port=port))
    addr = str(tmp / "notify.sock")
    if os.path.exists(addr):
        os.unlink(addr)
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    sock.bind(addr)
    sock.settimeout(60.0)
    env = dict(os.environ, NOTIFY_SOCKET=addr)
    t0 = time.monotonic()
    proc = subprocess.Popen([str(prefix / "bin" / "palsctl"), "run", "--config", str(cfg)], env=env, cwd=tmp,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    ready = math.nan
    try:
        deadline = t0 + 60.0
        while time.monotonic() < deadline:
            msg = sock.recv(4096).decode()
            if "READY=1" in msg:
                ready = time.monotonic() - t0
                break
    except TimeoutError:
        pass
    finally:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
        sock.close()
    return ready


NUMBA_PROBE = """
import json, sys, time
sys.path.insert(0, sys.argv[1])           # the tests' source_first: the kernels from their sources
from source_first import prefer_sources
prefer_sources()
t0 = time.perf_counter()
import numba
t1 = time.perf_counter()
from palsctl.control.feedforward import default_calibration_path, load_calibration
from palsctl.estimation.kalman import from_calibration
from helpers import measurements
cal = load_calibration(default_calibration_path(), "pals-suv")
t2 = time.perf_counter()
from_calibration(cal, compiled=True).update(measurements(vehicle_speed=27.0), 0.0)
print(json.dumps({"import": t1 - t0, "compile": time.perf_counter() - t2}))
"""


def startup(prefixes: list[Path], starts: int, tmp: Path) -> None:
    from palsctl.telemetry.zenoh_io import free_loopback_port
    print(f"3. start-up to READY=1 (palsctl run, FF_PID, virtual bus, zenoh on loopback), median of {starts}")
    for p in prefixes:
        if not (p / "bin" / "palsctl").exists():
            continue
        ts = [time_to_ready(p, free_loopback_port(), tmp) for _ in range(starts)]
        print(f"   {p}: {np.nanmedian(ts):.2f} s (each: {' '.join(f'{t:.2f}' for t in ts)})")
    try:
        import numba  # noqa: F401
    except ImportError:
        print("   numba not installed here: its import and compile times not measured")
        return
    cache = tmp / "numba-cache"
    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache), PYTHONPATH=str(REPO))
    for label in ("empty cache", "warm cache"):
        runs = []
        for _ in range(max(1, starts // 2) if label == "warm cache" else 1):
            r = subprocess.run([sys.executable, "-c", NUMBA_PROBE, str(REPO / "tests")], env=env, capture_output=True,
                               text=True, timeout=900, cwd=tmp)
            runs.append(json.loads(r.stdout.strip().splitlines()[-1]) if r.returncode == 0 else None)
        ok = [x for x in runs if x]
        if ok:
            print(f"   a numba daemon adds ({label}): import numba {np.median([x['import'] for x in ok]):.2f} s "
                  f"+ compiling the Kalman kernels {np.median([x['compile'] for x in ok]):.2f} s")


def exposure(unit: Path) -> str:
    r = subprocess.run(["systemd-analyze", "security", "--offline=yes", "--no-pager", str(unit)],
                       capture_output=True, text=True)
    m = re.search(r"Overall exposure level for [^:]*: ([0-9.]+)", r.stdout + r.stderr)
    return m.group(1) if m else "?"


def security(tmp: Path) -> None:
    if shutil.which("systemd-analyze") is None:
        print("4. systemd-analyze not installed: no security scores")
        return
    d = tmp / "units"
    shutil.copytree(REPO / "systemd", d)
    shipped = exposure(d / "palsctl.service")
    unit = (d / "palsctl.service").read_text()
    jit = unit.replace("MemoryDenyWriteExecute=yes", "MemoryDenyWriteExecute=no").replace(
        "StateDirectory=palsctl\n", "StateDirectory=palsctl\nCacheDirectory=palsctl\n"
        "Environment=NUMBA_CACHE_DIR=/var/cache/palsctl\n")
    (d / "palsctl.service").write_text(jit)
    print(f"4. systemd-analyze security palsctl.service: shipped (MemoryDenyWriteExecute=yes) {shipped}; "
          f"as numba's JIT needs it (MemoryDenyWriteExecute=no, CacheDirectory=) {exposure(d / 'palsctl.service')}"
          f" (threshold 1.9)")


def targets(tmp: Path) -> None:
    wheels = sorted((REPO / "dist").glob("pals-*.whl"))
    print(f"5. wheels in dist/: {', '.join(w.name for w in wheels) or 'none (make wheel)'}")
    cross = shutil.which("aarch64-linux-gnu-gcc")
    c = KERNEL_PY.with_suffix(".c")
    if cross is None or not c.exists():
        why = "aarch64-linux-gnu-gcc not installed" if cross is None else f"{c.name} not generated (build first)"
        print(f"   aarch64 cross-compile of the kernel: not tried ({why})")
        return
    import sysconfig
    obj = tmp / "kalman_kernel.aarch64.so"
    t0 = time.monotonic()
    # an extension links without libpython (the interpreter provides its symbols at import)
    r = subprocess.run([cross, "-O3", "-g0", "-fPIC", "-fwrapv", "-fno-strict-aliasing", "-shared",
                        "-I", sysconfig.get_paths()["include"], str(c), "-o", str(obj)], capture_output=True, text=True)
    if r.returncode == 0:
        kind = subprocess.run(["file", "-b", str(obj)], capture_output=True, text=True).stdout.strip() \
            if shutil.which("file") else "object file"
        print(f"   {c.name} cross-compiled and linked for aarch64 in {time.monotonic() - t0:.1f} s: {kind} "
              f"({obj.stat().st_size / 1024:.0f} kB; the host's Python headers -- a wheel needs the target's)")
    else:
        print(f"   aarch64 cross-compile failed: {r.stderr.strip()[-400:]}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--daemon-venv", type=Path, action="append", default=[],
                    help="a make install-daemon PREFIX (repeat to compare; default /tmp/palsctl-check)")
    ap.add_argument("--baseline", default="7b4a7c8", help="git revision with the numpy-form estimator")
    ap.add_argument("--build-venv", type=Path, help="a venv with Cython: adds the numpy form compiled as it is")
    ap.add_argument("--blocks", type=int, default=7)
    ap.add_argument("--cycles", type=int, default=1500, help="cycles per block (interpreted loops: 1/50)")
    ap.add_argument("--starts", type=int, default=5)
    args = ap.parse_args()
    prefixes = args.daemon_venv or [Path("/tmp/palsctl-check")]
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        # numba's cache of its own (read when numba is first imported): the kernel's source is
        # loaded here under another module name than the package's, which must not share a cache
        os.environ["NUMBA_CACHE_DIR"] = str(tmp / "numba-cache-bench")
        cycle_cost(candidates(args, tmp), args.blocks, args.cycles)
        install_size(prefixes)
        startup(prefixes, args.starts, tmp)
        security(tmp)
        targets(tmp)


if __name__ == "__main__":
    main()
