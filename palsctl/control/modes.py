"""The mode table: for every mode of the DBC's ``Controller_Status.Mode`` table,
what its law reads, what it needs besides, and the rungs a requested mode falls
back to (the degradation ladder, ``palsctl.safety``).

``reads`` are ``ControllerInputs`` fields; the messages a rung needs valid in
the health report follow from them through the contract (the DBC's signal of
each field), so adding a signal to a law's inputs adds its message to the rung's
needs. ``estimator``: the rung needs the acceleration estimator healthy (the
feedforward's ax, ay); ``calibration``: it cannot run without a valid
calibration (the feedforward's model, the virtual bar's vehicle facts).
"""

from __future__ import annotations

from typing import NamedTuple

from ..contract import contract
from .inputs import FIELDS

_C = contract()
ESTIMATOR = "ESTIMATOR"             # the need for a healthy acceleration estimator, beside the messages

ATTITUDE = frozenset({"roll", "pitch", "roll_rate", "pitch_rate"})          # the attitude PID's inputs
HEIGHTS = frozenset({"height_fl", "height_fr", "height_rl", "height_rr"})   # the virtual bar's
MEASURED = frozenset({"meas_torque_fl", "meas_torque_fr", "meas_torque_rl", "meas_torque_rr"})  # telemetry only
FEEDFORWARD = frozenset(FIELDS) - MEASURED     # the feedforward PIDs: every sensor (accel, steering, pedals...)


class Mode(NamedTuple):
    name: str
    reads: frozenset           # ControllerInputs fields its law reads
    estimator: bool            # needs the acceleration estimator healthy
    calibration: bool          # needs a valid calibration
    ladder: tuple = ()         # requested: itself and the rungs below, best first (empty: a rung only)

    @property
    def needs(self) -> frozenset:
        """Messages valid in the health report (and ``ESTIMATOR``) the rung needs."""
        messages = {s.message for s in _C.inputs if s.field in self.reads}
        return frozenset(messages | ({ESTIMATOR} if self.estimator else set()))


TABLE = {m.name: m for m in (
    Mode("OFF", frozenset(), False, False, ("OFF",)),
    Mode("PID", ATTITUDE, False, False, ("PID", "VIRTUAL_ARB")),
    Mode("FF_PID", FEEDFORWARD, True, True, ("FF_PID", "PID", "VIRTUAL_ARB")),
    Mode("FF_SS_PID", FEEDFORWARD, True, True, ("FF_SS_PID", "PID", "VIRTUAL_ARB")),
    Mode("VIRTUAL_ARB", HEIGHTS, False, True),
)}
if tuple(TABLE) != _C.modes or tuple(m for m in TABLE if TABLE[m].ladder) != _C.requestable_modes:
    raise ImportError(f"mode table {tuple(TABLE)} does not match the DBC's modes {_C.modes} "
                      f"(requestable {_C.requestable_modes})")
FEEDFORWARD_MODES = tuple(m for m in TABLE if TABLE[m].estimator)    # the modes the shared estimator serves
