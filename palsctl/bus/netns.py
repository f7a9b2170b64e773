"""Run processes together inside a private network namespace with udp_multicast
working on loopback only (``unshare -n``; lo up, multicast on, 224.0.0.0/4 via lo).

Nothing sent inside can reach the host's network. Used by the cross-process tests
and, where the bench may create a namespace, by the bench.
"""

from __future__ import annotations

import os
import shlex
import shutil
import signal
import subprocess
from dataclasses import dataclass

SETUP = "ip link set lo up && ip link set lo multicast on && ip route add 224.0.0.0/4 dev lo"


def netns_available() -> bool:
    """True when this process may create a network namespace with a working lo."""
    if not (shutil.which("unshare") and shutil.which("ip")):
        return False
    try:
        r = subprocess.run(["unshare", "-n", "sh", "-c", SETUP], capture_output=True, timeout=10)
    except (OSError, subprocess.TimeoutExpired):
        return False
    return r.returncode == 0


@dataclass(frozen=True)
class Completed:
    returncodes: list[int]
    stdout: list[str]
    stderr: list[str]


def run_in_netns(commands: list[list[str]], timeout: float, workdir) -> Completed:
    """Start every command (argv lists) at once in one fresh namespace, wait for all
    (at most ``timeout`` s, then kill), and return their exit codes and output."""
    from pathlib import Path

    workdir = Path(workdir)
    lines = [SETUP]
    for k, argv in enumerate(commands):
        lines.append(f"{shlex.join(argv)} > {workdir}/out{k}.txt 2> {workdir}/err{k}.txt & p{k}=$!")
    for k in range(len(commands)):
        lines.append(f"wait $p{k}; echo $? > {workdir}/rc{k}.txt")
    script = "\n".join(lines)
    # its own process group, which every command inherits (bash -c runs them without job control): at
    # the time limit the whole group is killed -- the commands and what they started -- not only bash
    proc = subprocess.Popen(["unshare", "-n", "--kill-child", "bash", "-c", script], start_new_session=True)
    try:
        proc.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    rcs, outs, errs = [], [], []
    for k in range(len(commands)):
        rc_file = workdir / f"rc{k}.txt"
        rcs.append(int(rc_file.read_text()) if rc_file.exists() else -9)
        outs.append((workdir / f"out{k}.txt").read_text() if (workdir / f"out{k}.txt").exists() else "")
        errs.append((workdir / f"err{k}.txt").read_text() if (workdir / f"err{k}.txt").exists() else "")
    return Completed(rcs, outs, errs)
