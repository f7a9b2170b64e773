"""`cyclictest` (Debian rt-tests) beside a benchmark: the same period at the same
time, so a loop's wake latency can be quoted as a ratio to the machine's own."""

from __future__ import annotations

import ctypes
import os
import re
import shutil
import signal
import subprocess

import numpy as np


PR_SET_PDEATHSIG = 1      # linux/prctl.h


def die_with_parent() -> None:
    """``preexec_fn`` for a probe's children (cyclictest, CPU burners, a daemon):
    killed when the process that started them dies, even by SIGKILL -- a probe
    killed at its time limit must not leave burners spinning on the machine."""
    ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGKILL)


def normal_child() -> None:
    """``preexec_fn`` for a child that must not inherit a real-time parent's
    policy (a CPU burner started by a SCHED_FIFO probe would otherwise spin at
    the probe's priority and starve it): SCHED_OTHER, and killed with its parent."""
    os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    die_with_parent()


def start(seconds: float, period_us: int, priority: int | None = None) -> subprocess.Popen | None:
    """Run cyclictest for ``seconds`` at ``period_us`` (the loop's period; SCHED_FIFO
    ``priority`` if given) with a histogram up to 20 ms; None when it is not installed."""
    if not shutil.which("cyclictest"):
        return None
    loops = int(seconds * 1e6 / period_us)
    args = ["cyclictest", "-q", "-m", "-i", str(period_us), "-l", str(loops), "-h", "20000"]
    if priority is not None:
        args += ["-p", str(priority)]
    return subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            preexec_fn=die_with_parent)


def stop(proc: subprocess.Popen) -> str:
    """End a cyclictest started for longer than needed (SIGINT: it prints its
    histogram as at a normal end) and return its output."""
    proc.send_signal(signal.SIGINT)
    return proc.communicate(timeout=60)[0]


def latencies_us(output: str) -> np.ndarray:
    """Every sample's latency [us], expanded from cyclictest's histogram."""
    hist = {}
    for line in output.splitlines():
        m = re.match(r"^(\d+)\s+(\d+)$", line.strip())
        if m:
            hist[int(m.group(1))] = int(m.group(2))
    return np.repeat(np.array(list(hist.keys()), dtype=float), np.array(list(hist.values()), dtype=int))


def max_us(output: str) -> str:
    """The reported maximum (it can lie beyond the histogram), '?' if absent."""
    m = re.search(r"# Max Latencies:\s+(\d+)", output)
    return m.group(1) if m else "?"
