"""loop.realtime: true degrades with a warning, "required" refuses to start."""

import logging
import os
import shutil
import subprocess

import pytest

from helpers import PALSCTL
from palsctl import cli
from palsctl.config import parse
from palsctl.errors import ConfigError, RealtimeError
from palsctl.runtime import realtime



def deny_sched_fifo(monkeypatch):
    def refuse(*_):
        raise PermissionError(1, "Operation not permitted")
    monkeypatch.setattr(realtime.os, "sched_setscheduler", refuse)


def test_best_effort_warns_and_goes_on(monkeypatch, caplog):
    deny_sched_fifo(monkeypatch)
    with caplog.at_level(logging.WARNING, logger="palsctl.realtime"):
        assert realtime.apply(True, 50, -1, False) == []
    assert "SCHED_FIFO 50 not applied" in caplog.text and "LimitRTPRIO" in caplog.text


def test_required_refuses_without_sched_fifo(monkeypatch):
    deny_sched_fifo(monkeypatch)
    with pytest.raises(RealtimeError, match=r'loop.realtime = "required": SCHED_FIFO 50 not permitted.*LimitRTPRIO'):
        realtime.apply("required", 50, -1, True)


def test_required_refuses_without_mlockall(monkeypatch):
    monkeypatch.setattr(realtime.os, "sched_setscheduler", lambda *_: None)

    class NoLock:
        def mlockall(self, flags):
            return -1

    monkeypatch.setattr(realtime.ctypes, "CDLL", lambda *a, **k: NoLock())
    monkeypatch.setattr(realtime.ctypes, "get_errno", lambda: 12)
    with pytest.raises(RealtimeError, match="mlockall not permitted.*LimitMEMLOCK"):
        realtime.apply("required", 50, -1, True)


def test_required_is_a_config_value_and_needs_lock_memory():
    assert parse({"loop": {"realtime": "required", "lock_memory": True}}).loop.realtime == "required"
    with pytest.raises(ConfigError, match="loop.lock_memory"):
        parse({"loop": {"realtime": "required"}})
    for bad in ("yes", 1, "REQUIRED"):
        with pytest.raises(ConfigError, match="loop.realtime"):
            parse({"loop": {"realtime": bad}})


def test_palsctl_run_exits_non_zero_with_one_line(monkeypatch, tmp_path, capsys):
    deny_sched_fifo(monkeypatch)
    cfg = tmp_path / "c.toml"
    cfg.write_text('[bus]\nchannel = "rt-required"\n[telemetry]\nenabled = false\n'
                   '[loop]\nrealtime = "required"\nlock_memory = true\n')
    assert cli.main(["run", "--config", str(cfg), "--cycles", "10"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith('palsctl: error: loop.realtime = "required": SCHED_FIFO')


@pytest.mark.slow
@pytest.mark.skipif(os.geteuid() != 0 or not shutil.which("setpriv"), reason="needs root and setpriv to drop "
                    "CAP_SYS_NICE/CAP_IPC_LOCK for a process that really is not permitted")
def test_unprivileged_process_refuses_to_start(tmp_path):
    """The console script, really without the privilege: no CAP_SYS_NICE or
    CAP_IPC_LOCK, RLIMIT_RTPRIO 0. Exit 2, one line on stderr, the loop never runs."""
    import resource
    cfg = tmp_path / "c.toml"
    cfg.write_text('[bus]\nchannel = "rt-unpriv"\n[telemetry]\nenabled = false\n'
                   '[loop]\nrealtime = "required"\nlock_memory = true\n')
    r = subprocess.run(["setpriv", "--bounding-set=-sys_nice,-ipc_lock", "--inh-caps=-sys_nice,-ipc_lock",
                        PALSCTL, "run", "--config", str(cfg), "--cycles", "10"], capture_output=True, text=True,
                       timeout=60, preexec_fn=lambda: resource.setrlimit(resource.RLIMIT_RTPRIO, (0, 0)))
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 2, r.stderr
    assert [line for line in lines if line.startswith("palsctl: error:")] == [lines[-1]]
    assert lines[-1].startswith('palsctl: error: loop.realtime = "required": SCHED_FIFO 50 not permitted')
    assert "Traceback" not in r.stderr and "palsctl running" not in r.stderr
