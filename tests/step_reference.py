"""The interpreted reference of the daemon's step, as a process, and the harness
both sides of tests/test_step_compiled.py run.

``python tests/step_reference.py`` imports palsctl with every kernel from its
``.py`` source (``source_first.prefer_sources``; numba off: ``NUMBA_DISABLE_JIT``
set by the caller), then answers one JSON line per request on stdout: a
sequence of cycles in, what the step decided each cycle out. ``drive`` is the
one harness: the test runs it in its own process on the compiled kernels (the
wheel's Cython extensions, else numba) and sends the same cycles here.

A cycle is a dict: ``row`` (the ControllerInputs fields, SI; NaN allowed),
``can`` (the CAN state), ``overruns``, ``requests`` (modes), ``withheld``
({message: from t [s]}: messages not delivered), ``reports`` ({corner:
[from t [s], Actuator_Health fault bits]}) and ``skip`` (periods the loop
stalls for before this cycle: the cycle's time moves on by them)."""

from __future__ import annotations

import json
import sys
from pathlib import Path

MEAS = ("meas_torque_fl", "meas_torque_fr", "meas_torque_rl", "meas_torque_rr")


def drive(mode: str, cycles: list, measured=None) -> dict:
    """Run ``cycles`` through a fresh BatchController in ``mode`` (the shipped
    configuration otherwise). ``measured(k, last_command)``, if given, writes
    cycle ``k``'s measured torques into its row first (a drive answering the
    commands: the caller's model) -- so the rows that ran are the ones to send
    to the reference. Returns per cycle: torque, state, rung, fault bits, the
    events' messages."""
    from palsctl.config import Config
    from palsctl.control.inputs import FIELDS, ControllerInputs
    from palsctl.runtime.batch import BatchController

    batch = BatchController(Config(), mode=mode)
    out = {"torque": [], "state": [], "mode": [], "faults": [], "events": []}
    last = (0.0, 0.0, 0.0, 0.0)
    k_time = 0
    for k, c in enumerate(cycles):
        k_time += 1 + c.get("skip", 0)
        t = k_time * batch.period
        if measured is not None:
            row = dict(zip(FIELDS, c["row"]))
            row.update(zip(MEAS, measured(k, last)))
            c["row"] = [row[f] for f in FIELDS]
        batch.withheld = dict(c.get("withheld", {}))
        batch.reports = {corner: tuple(v) for corner, v in c.get("reports", {}).items()}
        requests = tuple((m, "test") for m in c.get("requests", ()))
        last = batch.update(ControllerInputs(*c["row"]), t, c.get("can", "error-active"), c.get("overruns", 0),
                            requests)
        d = batch.step.decision
        out["torque"].append(list(last))
        out["state"].append(int(d.state))
        out["mode"].append(d.mode)
        out["faults"].append(int(d.faults))
        out["events"].append([e.message for e in d.events])
    return out


def main() -> None:
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from source_first import kernel_kinds, prefer_sources
    prefer_sources()
    for line in sys.stdin:
        req = json.loads(line)
        print(json.dumps(dict(drive(req["mode"], req["cycles"]), kernels=kernel_kinds())), flush=True)


if __name__ == "__main__":
    main()
