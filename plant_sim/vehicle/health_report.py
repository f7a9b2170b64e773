"""What the actuators report on ``Actuator_Health``, from the plant's actuator
state: the one home of the rule the DBC's FaultFL comment states, shared by the
bench node (frames on a bus) and the batch simulator (the daemon's step without
one), so a study's daemon sees the faults the bench's daemon sees.

Per corner: OVERTEMP while the drive derates (winding above the derating start),
OVERCURRENT when the drive tripped since the previous frame (a trip it has
already restarted from included) or is still held in its fail-safe by one,
CMD_TIMEOUT while the command is lost (the caller knows: the bench node's
receive timeout; the batch has no bus, so never); winding temperatures [degC].
"""

from __future__ import annotations

from . import layout as L


class ActuatorHealthReport:
    """The next Actuator_Health frame's values, each call one frame: it
    remembers the trip counts of the previous one."""

    def __init__(self, plant, contract):
        self.plant = plant
        self.corners = contract.corners
        self.bits = contract.actuator_fault_bits
        self.derate_start = plant.vehicle.actuator.derate_start_temperature
        self._trips_reported = plant.act[:, L.A_TRIPS].copy()

    def __call__(self, timed_out: bool = False) -> dict:
        act, bits = self.plant.act, self.bits
        out = {}
        for i, c in enumerate(self.corners):
            tripped = act[i, L.A_TRIPPED] != 0.0 or act[i, L.A_TRIPS] > self._trips_reported[i]
            out[f"Fault{c}"] = ((bits["OVERTEMP"] if act[i, L.A_TEMP] > self.derate_start else 0)
                                | (bits["OVERCURRENT"] if tripped else 0)
                                | (bits["CMD_TIMEOUT"] if timed_out else 0))
            out[f"WindingTemp{c}"] = float(act[i, L.A_TEMP])
        self._trips_reported = act[:, L.A_TRIPS].copy()
        return out
