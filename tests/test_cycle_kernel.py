"""The control step's cycle kernel (palsctl.runtime.cycle_kernel: the steady
cycle as one compiled call) against the Python path it short-cuts
(``InputReader.read`` then ``ControlStep.__call__``, which runs whenever the
kernel hands a cycle back), in one process on the same kernels: over the
random input sequences of tests/test_step_compiled.py -- stale and absurd
inputs, stalls, overruns, CAN error states, mode requests (some refused),
corner reports and open, derated or stuck drives -- the torques are the same
bit for bit, and so are the states, rungs, fault bits and events, cycle by
cycle. Also: the kernel runs every cycle (not the Python path throughout),
mode requests from the loop and from the bus included."""

from __future__ import annotations

from unittest import mock

import numpy as np
from hypothesis import HealthCheck, given, settings

from palsctl.runtime.step import CK, ControlStep
from helpers import python_path
from step_reference import drive
from test_step_compiled import build, scripts


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(scripts())
def test_the_cycle_kernel_is_the_python_path(script):
    mode = script["mode"]
    cycles, measured = build(script)
    got = drive(mode, cycles, measured)          # the kernel where it can; fills in the measured torques
    with python_path():
        ref = drive(mode, cycles)
    t_got, t_ref = np.array(got["torque"]), np.array(ref["torque"])
    bad = np.flatnonzero((t_got != t_ref).any(axis=1))
    assert not len(bad), f"cycle {bad[0]}: {t_got[bad[0]]} against {t_ref[bad[0]]}"
    for key in ("state", "mode", "faults", "events"):
        assert got[key] == ref[key], next((k, a, b) for k, (a, b) in enumerate(zip(got[key], ref[key])) if a != b)


def test_the_kernel_runs_every_cycle_mode_requests_included():
    """Counted on a fishhook window with one mode request from the loop and,
    later, a Controller_Mode_Request frame and one out of range: every cycle is
    the kernel's, none handed back (no corner lost), and the requests took
    effect in it (the mode, the refusal's event)."""
    cycles, measured = build({"mode": "FF_PID", "n": 300, "start": 100, "seed": 1, "drive": ("healthy", 0, 0, 0.0),
                              "events": [("request", "PID", 200, 200)]})
    answers = []

    def bind(self, reader, _bind=ControlStep._bind):
        kernel = _bind(self, reader)

        class Counted:
            valid = property(lambda s: kernel.valid)
            finite = property(lambda s: kernel.finite)
            ax = property(lambda s: kernel.ax)
            ay = property(lambda s: kernel.ay)

            def run(s, *args):
                a = kernel.run(*args)
                answers.append(a >> CK.SHIFT)
                return a
        self._cycle = Counted()
        return self._cycle

    with mock.patch.object(ControlStep, "_bind", bind):
        got = drive("FF_PID", cycles, measured)
    assert len(answers) == 300 and not any(a & CK.CONTINUE for a in answers)
    assert got["mode"][199] == "FF_PID" and got["mode"][-1] == "PID"
    # a Controller_Mode_Request frame (accepted, then one out of range), on the bus's receive states
    answers[:] = []
    from palsctl.config import Config
    from palsctl.contract import contract
    from palsctl.control.inputs import ControllerInputs
    from palsctl.runtime.batch import BatchController
    from palsctl.safety import Fault
    with mock.patch.object(ControlStep, "_bind", bind):
        batch = BatchController(Config(), mode="FF_PID")
        rx, values = batch.reader.rx, contract().mode_values
        for k, c in enumerate(cycles[:200]):
            t = (k + 1) * batch.period
            if k in (150, 170):
                rx.on_values("Controller_Mode_Request", {"RequestedMode": values["PID"] if k == 150 else 99.0}, t)
            batch.update(ControllerInputs(*c["row"]), t)
            events = [e.message for e in batch.step.decision.events]
            if k == 150:
                assert batch.step.decision.mode == "PID" and any("requested by CAN" in e for e in events), events
            if k == 170:
                assert any("rejected" in e for e in events), events
                assert batch.step.decision.faults & Fault.MODE_REJECTED, "the refusal's fault bit"
    assert len(answers) == 200
