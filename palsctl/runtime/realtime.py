"""Optional real-time settings, each degrading gracefully with a log line when
the process is not permitted (no CAP_SYS_NICE, RLIMIT_MEMLOCK, ...)."""

from __future__ import annotations

import ctypes
import gc
import logging
import os

log = logging.getLogger("palsctl.realtime")
MCL_CURRENT, MCL_FUTURE = 1, 2


def apply(realtime: bool, priority: int, cpu: int, lock_memory: bool) -> list[str]:
    """Apply what is asked; return what took effect."""
    done = []
    if cpu >= 0:
        try:
            os.sched_setaffinity(0, {cpu})
            done.append(f"affinity cpu {cpu}")
        except OSError as exc:
            log.warning("CPU affinity %d not applied: %s", cpu, exc)
    if realtime:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
            done.append(f"SCHED_FIFO {priority}")
        except (OSError, AttributeError) as exc:
            log.warning("SCHED_FIFO %d not permitted, running SCHED_OTHER: %s", priority, exc)
    if lock_memory:
        try:
            libc = ctypes.CDLL(None, use_errno=True)
            if libc.mlockall(MCL_CURRENT | MCL_FUTURE) != 0:
                raise OSError(ctypes.get_errno(), os.strerror(ctypes.get_errno()))
            done.append("mlockall")
        except OSError as exc:
            log.warning("mlockall not permitted (raise LimitMEMLOCK): %s", exc)
    return done


def freeze_gc() -> None:
    """Move everything allocated at start-up out of the collector's way and stop
    automatic collection in the loop (the loop allocates little and briefly)."""
    gc.collect()
    gc.freeze()
    gc.disable()
