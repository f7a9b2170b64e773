"""One campaign run: its inputs from (campaign, index), the closed loop, its row.

``run_one(campaign, index)`` is the Dask task. Everything in its row except
``TIMING_COLUMNS`` is a function of (campaign, index) alone. The parameter
values of sample ``i`` come from the campaign's design:

* ``iid``: each parameter from its own stream, ``SeedSequence(seed,
  spawn_key=(i, crc32(name)))`` (adding a parameter to a campaign leaves the
  others' draws alone);
* ``lhs`` / ``sobol``: row ``i`` of a Latin hypercube / scrambled Sobol' point
  set in the unit cube of the varied parameters (``scipy.stats.qmc``, seeded
  from the campaign's seed), each coordinate through its distribution's
  inverse CDF.

With ``stratify`` every cell (a value of that parameter) has its own point set
(or, i.i.d., the cell is the sample's only fixed value), and a seeded
permutation interleaves the cells along the sample numbers. The sensor-noise
seed is ``SeedSequence(seed, spawn_key=(i, crc32("sensor-seed")))``. The
controller comes from the study's factory
(``plant_sim.controllers.make_controller``): the daemon's ControlStep
(``palsctl.runtime.batch.BatchController``) with the palsctl configuration the
campaign names, wrapped in ``LadderLog`` for the degradation ladder's columns.
"""

from __future__ import annotations

import dataclasses
import json
import math
import time
import warnings
import zlib
from collections import Counter
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy.special import ndtr, ndtri

from palsctl.safety import LADDER, State

from ..errors import CampaignError, DivergenceError, InputError
from ..vehicle.events import Outcome, classify_result
from .provenance import check_task
from .spec import Campaign, ControllerSpec, Distribution, ManoeuvreSpec
from ..study.summary import actuator_use

DEG = 180.0 / math.pi
MPH = 0.44704
# wall and CPU time of the closed loop (the CPU time is this process's: a figure
# that another process on the same core does not inflate)
TIMING_COLUMNS = ("wall_s", "cpu_s", "realtime_factor")
# sensor bias channels and the column each goes to (the unit in the name)
BIAS_COLUMNS = {"accel_x": "bias.accel_x_m_s2", "accel_y": "bias.accel_y_m_s2", "accel_z": "bias.accel_z_m_s2",
                "roll_rate": "bias.roll_rate_rad_s", "pitch_rate": "bias.pitch_rate_rad_s",
                "yaw_rate": "bias.yaw_rate_rad_s"}
ERRORED = "errored"
# worst first: a run's outcome is the worst thing that happened in it
# (plant_sim.vehicle.events.Outcome); "errored" is the campaign's own: the run
# raised (after its retries) and has no outcome
OUTCOMES = tuple(o.value for o in Outcome)
INDETERMINATE = Outcome.INDETERMINATE.value
# the drive's peak LSS torque under control and in its fail-safes [N m] (study.summary.actuator_use)
ACTUATOR_COLUMNS = ("torque_peak_controlled_nm", "torque_peak_fail_safe_nm")


@dataclass(frozen=True)
class RunInputs:
    index: int
    sample: int
    manoeuvre: ManoeuvreSpec
    controller: ControllerSpec
    values: tuple                  # ((parameter, value), ...) in the campaign file's order
    sensor_seed: int


# ------------------------------------------------------------------------------------
# inputs
# ------------------------------------------------------------------------------------

def _stream(seed: int, sample: int, name: str) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(sample, zlib.crc32(name.encode()))))


def draw(dist: Distribution, rng: np.random.Generator):
    """One value of ``dist`` from ``rng`` (the i.i.d. design)."""
    if dist.kind == "constant":
        return dist.args[0]
    if dist.kind == "uniform":
        return float(rng.uniform(*dist.args))
    if dist.kind == "normal":
        mean, sd = dist.args
        lo, hi = dist.truncate
        a, b = ndtr((lo - mean) / sd), ndtr((hi - mean) / sd)      # truncated by inverting the CDF
        return float(min(max(mean + sd * ndtri(rng.uniform(a, b)), lo), hi))
    return dist.args[int(rng.choice(len(dist.args), p=dist.weights))]


def quantile(dist: Distribution, u: float):
    """The value of ``dist`` at probability ``u`` in [0, 1) (its inverse CDF)."""
    if dist.kind == "constant":
        return dist.args[0]
    if dist.kind == "uniform":
        lo, hi = dist.args
        return float(lo + u * (hi - lo))
    if dist.kind == "normal":
        mean, sd = dist.args
        lo, hi = dist.truncate
        a, b = ndtr((lo - mean) / sd), ndtr((hi - mean) / sd)
        return float(min(max(mean + sd * ndtri(a + u * (b - a)), lo), hi))
    k = int(np.searchsorted(np.cumsum(dist.weights), u, side="right"))
    return dist.args[min(k, len(dist.args) - 1)]


def _design_rng(campaign: Campaign, what: str) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence(campaign.seed, spawn_key=(zlib.crc32(what.encode()),)))


def designed(campaign: Campaign) -> list[str]:
    """The parameters a point set places (varied, not the stratified one), in file order."""
    return [n for n, d in campaign.parameters if d.varies and n != campaign.stratify]


def unit_design(campaign: Campaign, n: int, cell=None) -> np.ndarray:
    """[n, len(designed)] points in the unit cube: a Latin hypercube or the first n
    scrambled Sobol' points, seeded by (campaign seed, cell)."""
    d = len(designed(campaign))
    if d == 0 or n == 0:
        return np.zeros((n, d))
    rng = _design_rng(campaign, f"design/{campaign.design}/{cell}")
    if campaign.design == "lhs":
        return qmc_engine("LatinHypercube", d, rng).random(n)
    with warnings.catch_warnings():     # Sobol' balance wants n = 2^m; any n is still a low-discrepancy prefix
        warnings.filterwarnings("ignore", message="The balance properties of Sobol")
        return qmc_engine("Sobol", d, rng).random(n)


def qmc_engine(kind: str, d: int, rng: np.random.Generator):
    from scipy.stats import qmc

    return getattr(qmc, kind)(d, rng=rng)


def strata(campaign: Campaign) -> tuple[list, list[int]]:
    """(cell value, rank within its cell) of every sample: the cells' samples
    interleaved by a permutation seeded from the campaign's seed."""
    order = [v for v, count in campaign.cells() for _ in range(count)]
    perm = _design_rng(campaign, "strata").permutation(len(order))
    cell_of = [order[k] for k in perm]
    seen: Counter = Counter()
    rank = []
    for v in cell_of:
        rank.append(seen[v])
        seen[v] += 1
    return cell_of, rank


_DESIGNS: dict = {}


def _points(campaign: Campaign):
    """The campaign's designed points and strata, computed once per process:
    ({cell: [n_cell, d] unit points} (empty for i.i.d.), (cell, rank) of every
    sample or None unstratified)."""
    key = (campaign.fingerprint, campaign.samples)
    if key not in _DESIGNS:
        if len(_DESIGNS) > 8:
            _DESIGNS.clear()
        iid = campaign.design == "iid"
        if campaign.stratify is None:
            _DESIGNS[key] = ({} if iid else {None: unit_design(campaign, campaign.samples)}, None)
        else:
            _DESIGNS[key] = ({} if iid else {v: unit_design(campaign, count, v) for v, count in campaign.cells()},
                             strata(campaign))
    return _DESIGNS[key]


def sample_values(campaign: Campaign, sample: int) -> tuple:
    """((parameter, value), ...) of ``sample`` under the campaign's design."""
    points, cells = _points(campaign)
    cell = cells[0][sample] if cells else None
    if campaign.design == "iid":
        return tuple((name, cell if name == campaign.stratify else draw(dist, _stream(campaign.seed, sample, name)))
                     for name, dist in campaign.parameters)
    u = points[cell][cells[1][sample] if cells else sample]
    col = {name: k for k, name in enumerate(designed(campaign))}
    return tuple((name, cell if name == campaign.stratify else
                  quantile(dist, float(u[col[name]])) if name in col else dist.args[0])
                 for name, dist in campaign.parameters)


def inputs_for(campaign: Campaign, index: int) -> RunInputs:
    sample, manoeuvre, controller = campaign.locate(index)
    values = sample_values(campaign, sample)
    seed = int(np.random.SeedSequence(campaign.seed, spawn_key=(sample, zlib.crc32(b"sensor-seed"))).generate_state(1)[0])
    return RunInputs(index, sample, manoeuvre, controller, values, seed)


# ------------------------------------------------------------------------------------
# building the run
# ------------------------------------------------------------------------------------

def _base_manoeuvre(name: str, delta_ini: float | None):
    from ..scenarios.manoeuvres import calibrate_delta_ini, get_manoeuvre, make_fishhook

    if name == "fishhook":
        # one delta_ini for every car: the nominal passive car's (as the study)
        return make_fishhook(delta_ini=delta_ini or calibrate_delta_ini("nominal"))
    return get_manoeuvre(name)


def speed_field(name: str) -> str | None:
    """The manoeuvre's speed field that ``speed_mph`` sets (None: it has none)."""
    fields = {f.name for f in dataclasses.fields(_base_manoeuvre(name, 1.0))}
    return "mes" if "mes" in fields else "speed" if "speed" in fields else None


def build_manoeuvre(spec: ManoeuvreSpec, speed_mph: float | None, delta_ini: float | None = None):
    """The manoeuvre with the campaign's fields (SI) and speed; ``delta_ini``
    replaces the fishhook's calibration (for checking a file without simulating)."""
    base = _base_manoeuvre(spec.name, delta_ini)
    known = {f.name for f in dataclasses.fields(base)} - {"name"}
    changes = dict(spec.options)
    for k, v in changes.items():
        if k not in known:
            raise CampaignError(f"{spec.name}: unknown field {k!r}; known: {', '.join(sorted(known))}")
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise CampaignError(f"{spec.name}.{k}: expected a finite number, got {v!r}")
    if speed_mph is not None:
        changes[speed_field(spec.name)] = speed_mph * MPH
    try:
        return dataclasses.replace(base, **changes)
    except InputError as exc:
        raise CampaignError(f"{spec.name}: {exc}") from None


@lru_cache(maxsize=4)
def _nominal(configuration: str):
    from ..vehicle.params import load_vehicle

    return load_vehicle(configuration)


def vehicle_overrides(values: dict, configuration: str) -> dict:
    """``load_vehicle`` overrides for one run's parameter values."""
    base = _nominal(configuration).chassis
    out = {}
    for name, v in values.items():
        if name == "mass_factor":
            out["chassis.sprung_mass"] = base.sprung_mass * v
        elif name == "cg_x_shift":
            out["chassis.a_front"], out["chassis.b_rear"] = base.a_front - v, base.b_rear + v
        elif "." in name:
            out[name] = v
    corner = values.get("derated_corner", "none")
    if corner != "none":
        out[f"actuator.torque_factor_{corner.lower()}"] = values["derated_torque_factor"]
    return out


class LadderLog:
    """Wraps a BatchController and counts, per control period, the rung the
    degradation ladder runs (``palsctl.safety``; "none": no rung, zero torque)
    and the supervisor's state, the trips (the running rung lost: down the
    requested mode's ladder or to none) and the latches (a cause latched out)."""

    def __init__(self, controller):
        self.controller = controller
        self.rungs: Counter = Counter()
        self.states: Counter = Counter()
        self.trips = 0
        self.latches = 0
        self._rung = None

    def update(self, m, t: float):
        torque = self.controller.update(m, t)
        step = self.controller.step
        rung = step.supervisor.rung
        self.rungs[rung or "none"] += 1
        self.states[step.decision.state.name] += 1
        self.latches += sum(e.kind == "latch" for e in step.decision.events)
        if self._rung is not None and rung != self._rung:
            chain = LADDER[step.supervisor.requested]
            if rung is None or (rung in chain and self._rung in chain and chain.index(rung) > chain.index(self._rung)):
                self.trips += 1
        self._rung = rung
        return torque


def simulate_run(campaign: Campaign, index: int):
    """(RunInputs, vehicle, Result or the DivergenceError that ended the run,
    LadderLog or None for the passive car)."""
    from ..sim import simulate
    from ..controllers import make_controller
    from ..vehicle.params import load_vehicle

    inputs = inputs_for(campaign, index)
    values = dict(inputs.values)
    ctrl = inputs.controller
    vehicle = load_vehicle(ctrl.vehicle, overrides=vehicle_overrides(values, ctrl.vehicle))
    man = build_manoeuvre(inputs.manoeuvre, values.get("speed_mph"))
    controller = make_controller(ctrl.mode, ctrl.config)
    ladder = LadderLog(controller) if controller is not None else None
    cpu0 = time.process_time()
    try:
        result = simulate(vehicle, man, controller=ladder, control_period=ctrl.control_period,
                          seed=inputs.sensor_seed)
    except DivergenceError as exc:
        return inputs, vehicle, exc, ladder
    result.meta["cpu_s"] = time.process_time() - cpu0
    return inputs, vehicle, result, ladder


# ------------------------------------------------------------------------------------
# the row
# ------------------------------------------------------------------------------------

RUNGS = tuple(dict.fromkeys(r for chain in LADDER.values() for r in chain)) + ("none",)
STATES = tuple(s.name for s in State)

# the unit of every column that has one ("1": a ratio or count; parameters take
# theirs from spec; bias.* from BIAS_COLUMNS' names)
UNITS = {
    "index": "1", "sample": "1", "sensor_seed": "1",
    "diverged_at_s": "s", "rollover_time_s": "s", "lift_s": "s", "duration_s": "s",
    "roll_rms_deg": "deg", "roll_peak_deg": "deg", "pitch_rms_deg": "deg", "pitch_peak_deg": "deg",
    "torque_cmd_peak_nm": "N m", "torque_lss_peak_nm": "N m", "torque_lss_rms_nm": "N m",
    "torque_delivered_peak_nm": "N m", "torque_absorbed_peak_nm": "N m",
    **dict.fromkeys(ACTUATOR_COLUMNS, "N m"), "spin_out_s": "s",
    "energy_drawn_j": "J", "energy_regenerated_j": "J", "energy_net_j": "J",
    "work_delivered_j": "J", "work_absorbed_j": "J",
    "ladder_trips": "1", "ladder_latches": "1",
    **{f"rung_share.{r}": "1" for r in RUNGS}, **{f"state_share.{s}": "1" for s in STATES},
    "wall_s": "s", "cpu_s": "s", "realtime_factor": "1",
    **{c: ("m/s^2" if c.endswith("_m_s2") else "rad/s") for c in BIAS_COLUMNS.values()},
}
# what the less obvious columns mean (the schema metadata carries it)
MEANINGS = {
    "torque_cmd_peak_nm": "peak |torque command| of the controller at the LSS (within its limits)",
    "torque_lss_peak_nm": "peak |actuator torque at the LSS|, whichever way power flows",
    "torque_delivered_peak_nm": "peak |LSS torque| while the actuator drives the linkage (mechanical power > 0)",
    "torque_absorbed_peak_nm": "peak |LSS torque| while the linkage back-drives the actuator (mechanical power < 0): "
                               "the suspension's reaction, not a command, so it can exceed the torque limit",
    "torque_peak_controlled_nm": "peak |LSS torque| while the inverter controlled its currents (running or stuck): "
                                 "bounded by the rating",
    "torque_peak_fail_safe_nm": "peak |LSS torque| while the inverter sat in a fail-safe (fault, command timeout, "
                                "over-current trip): the machine's own short- or open-circuit braking",
    "spin_out_s": "first time the car spun out (plant_sim.vehicle.events: body slip or travelling backwards)",
    "energy_drawn_j": "electrical energy the four actuators drew from the supply",
    "energy_regenerated_j": "electrical energy the four actuators returned to the supply while back-driven",
    "energy_net_j": "drawn - regenerated: negative when the actuators regenerated more than they drew",
    "work_delivered_j": "mechanical work the actuators did on the linkages",
    "work_absorbed_j": "mechanical work the linkages did on the actuators",
    "ladder_trips": "times the running rung of the degradation ladder was lost (down its ladder or to none)",
    "ladder_latches": "causes latched out by repeated trips (palsctl.safety)",
    "error": "an errored run's exception (empty otherwise)",
}


def _bias(vehicle, inputs: RunInputs) -> dict:
    """The constant sensor biases this run's seed drew (what the controller saw)."""
    from ..vehicle.sensors import CHANNELS, SensorModel

    bias = SensorModel(vehicle.sensors, inputs.controller.control_period, inputs.sensor_seed).bias
    return {col: float(bias[CHANNELS.index(c)]) for c, col in BIAS_COLUMNS.items()}


_PHYSICAL = ("rollover_time_s", "lift_s", "duration_s", "roll_rms_deg", "roll_peak_deg", "pitch_rms_deg",
             "pitch_peak_deg", "torque_cmd_peak_nm", "torque_lss_peak_nm", "torque_lss_rms_nm",
             "torque_delivered_peak_nm", "torque_absorbed_peak_nm", "energy_drawn_j", "energy_regenerated_j",
             "energy_net_j", "work_delivered_j", "work_absorbed_j", "spin_out_s") + ACTUATOR_COLUMNS + TIMING_COLUMNS


def _peak(x: np.ndarray) -> float:
    return float(np.max(np.abs(x))) if x.size else 0.0


def _unmeasured(outcome: str, t_end: float) -> dict:
    """The outcome columns of a run without measurements (diverged at ``t_end``, or errored)."""
    row = {"outcome": outcome, "survived": False, "diverged": outcome == INDETERMINATE,
           "diverged_at_s": t_end, "rolled_over": False, "tip_up": False, "two_wheel_lift": False,
           "spin_out": False}
    row.update(dict.fromkeys(_PHYSICAL, math.nan))
    row["duration_s"] = t_end
    return row


def outcome_columns(result) -> dict:
    """Outcome of a finished run (``result``) or of a diverged one (a DivergenceError)."""
    nan = math.nan
    if isinstance(result, DivergenceError):
        return _unmeasured(INDETERMINATE, float(result.t))
    t = result.t
    period = float(t[1] - t[0]) if len(t) > 1 else 0.0
    lifts = [e.duration for e in result.events if e.kind == "two-wheel-lift"]
    roll, pitch, torque = result["roll"] * DEG, result["pitch"] * DEG, result.corners("t_lss")
    p_mech, p_elec = result.corners("p_mech"), result.corners("p_elec")
    drawn = float(np.sum(np.clip(p_elec, 0.0, None)) * period)
    regenerated = float(np.sum(np.clip(-p_elec, 0.0, None)) * period)
    use = actuator_use(result)
    o = classify_result(result)
    return {"outcome": o.wheels.value, "survived": o.upright, "spin_out": o.spun,
            "spin_out_s": o.spin_out if o.spun else nan, "diverged": False,
            "diverged_at_s": nan, "rolled_over": bool(result.rolled_over),
            "rollover_time_s": float(result.rollover_time) if result.rolled_over else nan,
            "tip_up": any(e.kind == "tip-up" for e in result.events),
            "two_wheel_lift": bool(lifts), "lift_s": float(sum(lifts)),
            "duration_s": float(t[-1]),
            "roll_rms_deg": float(np.sqrt(np.mean(roll**2))), "roll_peak_deg": _peak(roll),
            "pitch_rms_deg": float(np.sqrt(np.mean(pitch**2))), "pitch_peak_deg": _peak(pitch),
            "torque_cmd_peak_nm": _peak(result.corners("t_cmd")),
            "torque_lss_peak_nm": _peak(torque), "torque_lss_rms_nm": float(np.sqrt(np.mean(torque**2))),
            **{k: float(use[k]) for k in ACTUATOR_COLUMNS},
            "torque_delivered_peak_nm": _peak(torque[p_mech > 0.0]),
            "torque_absorbed_peak_nm": _peak(torque[p_mech < 0.0]),
            "energy_drawn_j": drawn, "energy_regenerated_j": regenerated, "energy_net_j": drawn - regenerated,
            "work_delivered_j": float(np.sum(np.clip(p_mech, 0.0, None)) * period),
            "work_absorbed_j": float(np.sum(np.clip(-p_mech, 0.0, None)) * period),
            "wall_s": float(result.wall_time), "cpu_s": float(result.meta.get("cpu_s", math.nan)),
            "realtime_factor": float(result.realtime_factor)}


def ladder_columns(ladder: LadderLog | None) -> dict:
    """Rung and state time shares, trips and latches (NaN: the passive car has no controller)."""
    cycles = sum(ladder.rungs.values()) if ladder is not None else 0
    out = {}
    for r in RUNGS:
        out[f"rung_share.{r}"] = ladder.rungs[r] / cycles if cycles else math.nan
    for s in STATES:
        out[f"state_share.{s}"] = ladder.states[s] / cycles if cycles else math.nan
    out["ladder_trips"] = float(ladder.trips) if ladder is not None else math.nan
    out["ladder_latches"] = float(ladder.latches) if ladder is not None else math.nan
    return out


def _head(inputs: RunInputs) -> dict:
    row = {"index": inputs.index, "sample": inputs.sample, "manoeuvre": inputs.manoeuvre.name,
           "controller": inputs.controller.name}
    row.update({name: (float(v) if isinstance(v, (int, float)) else v) for name, v in inputs.values})
    row["sensor_seed"] = inputs.sensor_seed
    return row


def make_row(inputs: RunInputs, vehicle, result, ladder: LadderLog | None = None) -> dict:
    row = _head(inputs)
    row.update(_bias(vehicle, inputs))
    row.update(outcome_columns(result))
    row.update(ladder_columns(ladder))
    row["error"] = ""
    return row


def error_row(campaign: Campaign, index: int, exc: BaseException) -> dict:
    """The row of a run that raised ``exc`` (after its retries): its inputs,
    outcome "errored", no measurements."""
    row = _head(inputs_for(campaign, index))
    row.update(dict.fromkeys(BIAS_COLUMNS.values(), math.nan))
    row.update(_unmeasured(ERRORED, math.nan))
    row.update(ladder_columns(None))
    row["error"] = f"{type(exc).__name__}: {exc}"[:500]
    return row


def run_one(campaign: Campaign, index: int, code: str | None = None) -> dict:
    """The Dask task: run ``index`` of ``campaign``, its Parquet row. ``code``:
    the client's code version; a worker running other code refuses."""
    check_task(code)
    return make_row(*simulate_run(campaign, index))


def schema_metadata(campaign: Campaign, code: str) -> dict:
    """The Parquet schema metadata of a campaign's rows: units of every physical
    column, what the less obvious ones mean, and provenance (code version,
    campaign fingerprint, design and seed, the package set every worker was
    checked to have)."""
    from .provenance import package_set
    from .spec import _parameter_range

    units = dict(UNITS)
    for name, _ in campaign.parameters:
        units[name] = _parameter_range(name, f"parameters.{name}").unit
    provenance = {"campaign": campaign.name, "fingerprint": campaign.fingerprint, "code_version": code,
                  "design": campaign.design, "seed": campaign.seed, "samples": campaign.samples,
                  "stratify": campaign.stratify, "min_per_cell": campaign.min_per_cell,
                  "cells": [[v, n] for v, n in campaign.cells()], "packages": package_set()}
    return {"pals.units": json.dumps(units, sort_keys=True), "pals.meanings": json.dumps(MEANINGS, sort_keys=True),
            "pals.provenance": json.dumps(provenance, sort_keys=True, default=str)}
