"""The daemon's step on its compiled kernels against the same sources
interpreted, over random input sequences: the torques agree to 1e-9 N m and
the states, rungs and fault bits exactly (issue 19's property test).

The compiled side runs here: the wheel's Cython extensions where they are built
(``make test``'s editable install builds them), else numba's compilation of the
same sources (the batch's fallback). The interpreted side is a process started
once (tests/step_reference.py: every kernel from its ``.py``, numba off). Each
example is a window of the recorded 45 mph fishhook's sensor rows
(tests/data/step_golden.npz: saturation, load transfer) with, drawn at random,
sensor noise, messages withheld (stale inputs, the degradation ladder down and
back), absurd values (refused by the range checks), stalls of the loop, overruns, CAN error states, mode
requests (some refused), a corner's OVERCURRENT or SENSOR report, and a corner
whose drive is open, derated or stuck (the corner health and re-allocation)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from palsctl.contract import contract
from palsctl.control.inputs import FIELDS
from source_first import kernel_kinds
from step_reference import drive

pytestmark = [pytest.mark.slow, pytest.mark.xdist_group("step_reference")]

HERE = Path(__file__).resolve().parent
ROWS = np.load(HERE / "data" / "step_golden.npz")["rows"]
C = contract()
MESSAGES = C.input_messages + ("Actuator_Health",)
BITS = (C.actuator_fault_bits["OVERCURRENT"], C.actuator_fault_bits["SENSOR"])


class Reference:
    """The interpreted step in its own process (one JSON line each way)."""

    def __init__(self):
        env = dict(os.environ, NUMBA_DISABLE_JIT="1")
        self.proc = subprocess.Popen([sys.executable, str(HERE / "step_reference.py")], stdin=subprocess.PIPE,
                                     stdout=subprocess.PIPE, text=True, env=env, cwd=HERE.parent)

    def drive(self, mode: str, cycles: list) -> dict:
        self.proc.stdin.write(json.dumps({"mode": mode, "cycles": cycles}) + "\n")
        self.proc.stdin.flush()
        line = self.proc.stdout.readline()       # bounded by pytest-timeout; EOF: the process died
        assert line, f"the reference step's process ended (exit {self.proc.poll()})"
        return json.loads(line)

    def close(self):
        self.proc.stdin.close()
        self.proc.wait(timeout=30)


@pytest.fixture(scope="module")
def reference():
    ref = Reference()
    yield ref
    ref.close()


@st.composite
def scripts(draw):
    """One random example, compact (hypothesis prints it on a failure): the rows'
    window and seeds, and the events as (kind, what, from cycle, to cycle)."""
    n = draw(st.integers(200, 450))
    spans = st.integers(0, n - 1).flatmap(lambda a: st.tuples(st.just(a), st.integers(a + 1, min(n, a + 120))))
    events = []
    events += [("withheld", m, *ab) for m, ab in draw(st.lists(st.tuples(st.sampled_from(MESSAGES), spans),
                                                               max_size=3))]       # stale: the ladder down/up
    events += [("garbage", f, a, min(b, a + 5)) for f, (a, b) in     # an absurd value: range-checked, refused
               draw(st.lists(st.tuples(st.integers(0, len(FIELDS) - 5), spans), max_size=2))]
    events += [("skip", p, k, k) for k, p in draw(st.lists(st.tuples(st.integers(1, n - 1), st.integers(1, 30)),
                                                           max_size=2))]          # a stall of the loop
    events += [("overruns", p, k, k) for k, p in draw(st.lists(st.tuples(st.integers(0, n - 1),
                                                                         st.integers(1, 80)), max_size=1))]
    events += [("can", s, *ab) for s, ab in draw(st.lists(st.tuples(st.sampled_from(("error-passive", "bus-off")),
                                                                    spans), max_size=1))]
    events += [("request", m, k, k) for m, k in draw(st.lists(st.tuples(
        st.sampled_from(("OFF", "PID", "FF_PID", "FF_SS_PID", "SPORT")), st.integers(0, n - 1)), max_size=3))]
    events += [("report", (c, bits), *ab) for c, bits, ab in draw(st.lists(st.tuples(
        st.sampled_from(C.corners), st.sampled_from(BITS), spans), max_size=1))]
    drive_fault = draw(st.tuples(st.sampled_from(("healthy", "open", "derated", "stuck")), st.integers(0, 3),
                                 st.integers(0, n - 1), st.floats(-250.0, 250.0)))
    return {"mode": draw(st.sampled_from(("FF_PID", "PID", "FF_SS_PID"))), "n": n,
            "start": draw(st.integers(0, len(ROWS) - n - 1)), "seed": draw(st.integers(0, 2**32 - 1)),
            "events": events, "drive": drive_fault}


def build(script: dict) -> tuple[list, object]:
    """The cycles (step_reference's form) of ``script`` and its drives' model
    (``measured(k, last_command)``: noise, and the faulty corner from its onset)."""
    n, rng = script["n"], np.random.default_rng(script["seed"])
    rows = ROWS[script["start"]:script["start"] + n].copy()
    rows += rng.normal(0.0, 1e-3, rows.shape) * np.maximum(np.abs(rows), 1e-2)     # sensor noise, relative
    cycles = [{"row": [float(x) for x in r]} for r in rows]
    for kind, what, a, b in script["events"]:
        for k in range(a, max(b, a + 1)):
            c = cycles[k]
            if kind == "withheld":
                c.setdefault("withheld", {})[what] = 0.0
            elif kind == "garbage":
                c["row"][what] = 1e4
            elif kind in ("skip", "overruns"):
                c[kind] = what
            elif kind == "can":
                c["can"] = what
            elif kind == "request":
                c.setdefault("requests", []).append(what)
            elif kind == "report":
                c.setdefault("reports", {})[what[0]] = [0.0, what[1]]
    fault, bad, onset, stuck = script["drive"]

    def measured(k, last):
        out = [x + rng.normal(0.0, 0.3) for x in last]
        if fault != "healthy" and k >= onset:
            out[bad] = {"open": 0.0, "derated": 0.5 * last[bad], "stuck": stuck}[fault]
        return out

    return cycles, measured


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(scripts())
def test_compiled_and_interpreted_steps_agree(reference, script):
    mode = script["mode"]
    cycles, measured = build(script)
    got = drive(mode, cycles, measured)              # compiled, here; fills in the measured torques
    ref = reference.drive(mode, cycles)              # the same rows, interpreted
    assert set(ref["kernels"].values()) == {"interpreted"}, ref["kernels"]
    diff = np.abs(np.array(got["torque"]) - np.array(ref["torque"]))
    assert diff.max() <= 1e-9, f"cycle {int(diff.max(axis=1).argmax())}: {diff.max():.3g} N m apart"
    for k in ("state", "mode", "faults"):
        assert got[k] == ref[k], k


def test_this_side_runs_compiled_kernels():
    """The comparison means something only if this side is compiled: the Cython
    extensions, or numba for the kernels the batch compiles."""
    import palsctl.runtime.batch  # noqa: F401
    drive("FF_PID", [{"row": [float(x) for x in ROWS[100]]}] * 3)
    kinds = kernel_kinds()
    assert kinds, "no kernel module imported"
    if "interpreted" in kinds.values():
        pytest.importorskip("numba", reason="kernels not built and numba not installed: nothing compiled here")
