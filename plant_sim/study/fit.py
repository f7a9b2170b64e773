"""``plant-sim fit``: the paper's nonlinear-simulation fit of the compensation model.

Two calibration runs on the PALS car under PALS-PID control with the paper's
Table II gains (the levelled car the feedforward will act on; pinned to Table II
so that retuning the shipped gains never moves the fit):

* ISO 4138 steady-state cornering (100 km/h, 0 -> 60 deg in 400 s): per corner,
  dF_tz = c1 ay + c2 ay^2 + c3 ay^3 (least squares through the origin; dF is
  relative to straight running at the same speed), over the paper's
  0 <= ay <= 8 m/s^2;
* straight-line constant decelerations from 100 km/h at 1..6 m/s^2 (one steady
  point each, as the paper's Fig. 5): dF_tz = k ax through the origin.

The file also carries the vehicle facts the steady-state model (eqs. 1-5), the
beta conversion and the virtual anti-roll bar need, copied from the one parameter source (plant_sim/data/suv.toml)
with its SHA-256, so palsctl never reads plant_sim. Runs are deterministic
(truth signals, no sensor noise): refitting reproduces the shipped file.
"""

from __future__ import annotations

import hashlib
import json
import math
from importlib import resources
from pathlib import Path

import numpy as np

from palsctl.control.feedforward import FORMAT, VERSION

from ..scenarios.manoeuvres import ConstantDeceleration, Sinusoid, SlowRampSteer, StepSteer
from ..vehicle.tyre import cornering_stiffness
from ..vehicle.params import Vehicle, load_vehicle
from ..vehicle.layout import P_IZZ, P_M
from ..vehicle.layout import CORNERS
from ..vehicle.plant import G, pack
from ..sim import simulate

VEHICLE_ID = "pals-suv"
SIGNIFICANT = 9        # digits written: platform float noise stays below them


def _round(x: float) -> float:
    return float(f"{x:.{SIGNIFICANT}g}")


def vehicle_facts(v: Vehicle) -> dict:
    c, a = v.chassis, v.actuator
    return {
        "sprung_mass": v.sprung_mass, "cg_height": c.cg_height,
        "unsprung_mass_front": v.front.unsprung_mass, "unsprung_mass_rear": v.rear.unsprung_mass,
        "wheel_radius_front": v.front.wheel_radius, "wheel_radius_rear": v.rear.wheel_radius,
        "a_front": c.a_front, "b_rear": c.b_rear,
        "track_front": v.front.track, "track_rear": v.rear.track,
        "ocd_rear": c.ocd_rear,
        "downforce_front": v.aero.downforce_front, "downforce_rear": v.aero.downforce_rear,
        "beta0": a.beta0, "beta1": a.beta1, "beta2": a.beta2,
        "torque_continuous": [v.front.lss_torque_continuous] * 2 + [v.rear.lss_torque_continuous] * 2,
        "torque_peak": [v.front.lss_torque_peak] * 2 + [v.rear.lss_torque_peak] * 2,
        # the bars PALS replaces (the passive configuration's): the virtual anti-roll bar's stiffness
        "anti_roll_bar_front": v.front.anti_roll_bar, "anti_roll_bar_rear": v.rear.anti_roll_bar,
    }


def estimator_facts(v: Vehicle, understeer: float) -> dict:
    """The Kalman estimator's single-track model, from the plant's own figures:
    mass and yaw inertia as the model integrates them, the rear axle's cornering
    stiffness at its static loads (the tyre model's K_y(Fz)), the front axle's
    effective one -- the value that gives the single-track model the ``understeer``
    gradient [rad per m/s^2] fitted on the cornering run (K = m_f / C_f - m_r / C_r;
    it carries the steering compliance and load transfer the single track lacks)
    -- the lateral relaxation length and the IMU's lag (first-order output filter
    time constant plus transport delay)."""
    t, s, c = v.tyre, v.sensors, v.chassis
    p = pack(v)
    mass, L = p[P_M], v.wheelbase
    c_rear = 2.0 * cornering_stiffness(t.cornering_p1, t.cornering_p2, t.nominal_load,
                                       mass * G * c.a_front / L / 2.0)
    m_front, m_rear = mass * c.b_rear / L, mass * c.a_front / L
    c_front = m_front / (understeer + m_rear / c_rear)
    return {"mass": mass, "yaw_inertia": p[P_IZZ], "a_front": c.a_front, "b_rear": c.b_rear,
            "cornering_stiffness_front": c_front, "cornering_stiffness_rear": c_rear,
            "relaxation_length": t.relaxation_y,
            "imu_lag": 1.0 / (2.0 * math.pi * s.imu_filter_cutoff) + s.imu_delay}


def _controller(v: Vehicle):
    """PALS-PID with the paper's Table II gains and the vehicle's peak torques as
    its limits: the fit is pinned to them, so retuning the shipped gains or limits
    never moves the compensation model (nor does a calibration written before a
    change of the ratings bound them)."""
    from palsctl.control.controller import Controller, TorqueLimits
    from palsctl.control.gate import GatedLaw
    from palsctl.control.gains import TABLE_II
    peak = tuple(vehicle_facts(v)["torque_peak"])
    return GatedLaw(Controller("PID", gains=TABLE_II), TorqueLimits(peak, peak=peak))


AY_MAX = 8.0                       # [m/s^2] the paper fits 0..8 (Fig. 20)
DECELERATIONS = (1.0, 2.0, 3.0, 4.0, 5.0, 6.0)


def cornering_samples(t, fz, ay, t_start: float):
    """(ay [n], dF [n, 4]) of a steady-state cornering run: loads relative to
    straight running before ``t_start`` [s], from 1 s after it up to the first
    ay > AY_MAX (any sample rate: a batch run or a recording)."""
    base = fz[(t > 0.5) & (t < t_start)].mean(axis=0)
    m = (t > t_start + 1.0) & (np.cumsum(ay > AY_MAX) == 0)
    return ay[m], fz[m] - base


def braking_point(t, fz, ax, t_brake: float, window):
    """(ax, dF [4]): the steady mean of a constant-deceleration run over its
    braking ``window`` (from 1 s in), relative to the loads before ``t_brake``."""
    base = fz[(t > 0.5) & (t < t_brake)].mean(axis=0)
    t0, t1 = window
    m = (t >= t0 + 1.0) & (t <= t1)
    return float(ax[m].mean()), fz[m].mean(axis=0) - base


def cornering_data(v: Vehicle):
    """(ay [n], dF [n, 4]) from the steady-state cornering run, ay <= AY_MAX."""
    man = SlowRampSteer()
    r = simulate(v, man, controller=_controller(v), sensors=False)
    ay, df = cornering_samples(r.t, r.corners("fz"), r["ay"], man.t_start)
    return ay, df, r


def braking_points(v: Vehicle):
    """(ax [k], dF [k, 4]): the steady mean of each constant-deceleration run."""
    axs, dfs = [], []
    for d in DECELERATIONS:
        man = ConstantDeceleration(decel=d)
        r = simulate(v, man, controller=_controller(v), sensors=False)
        ax, df = braking_point(r.t, r.corners("fz"), r["ax"], man.t_brake, man.windows["braking"])
        axs.append(ax)
        dfs.append(df)
    return np.array(axs), np.array(dfs)


def fit_compensation(ay, dfy, ax, dfx) -> dict:
    """Least squares per corner: dF = c1 ay + c2 ay^2 + c3 ay^3 and dF = k ax
    (through the origin), with the RMSE [N] of each and the ranges covered."""
    A = np.column_stack([ay, ay**2, ay**3])
    out = {"ay": {"coefficients": {}, "rmse_N": {}, "valid_range": [0.0, _round(float(np.max(ay)))]},
           "ax": {"coefficients": {}, "rmse_N": {},
                  "valid_range": [_round(float(np.min(ax))), _round(float(np.max(ax)))]}}
    for i, name in enumerate(CORNERS):
        c, *_ = np.linalg.lstsq(A, dfy[:, i], rcond=None)
        out["ay"]["coefficients"][name] = [_round(x) for x in c]
        out["ay"]["rmse_N"][name] = _round(float(np.sqrt(np.mean((A @ c - dfy[:, i]) ** 2))))
        k = float(np.dot(ax, dfx[:, i]) / np.dot(ax, ax))
        out["ax"]["coefficients"][name] = _round(k)
        out["ax"]["rmse_N"][name] = _round(float(np.sqrt(np.mean((k * ax - dfx[:, i]) ** 2))))
    return out


LAG_GRID = np.round(np.arange(0.0, 0.601, 0.01), 2)


def lateral_lag(v: Vehicle, facts: dict) -> float:
    """The first-order lag [s] that makes the steady-state lateral estimate best
    follow the car's lateral acceleration (least summed RMSE over a step steer and
    a 0.6 Hz sinusoid on the PALS-PID car)."""
    from palsctl.control.input_model import DriverInputModel, InputModelFacts
    model = DriverInputModel(InputModelFacts(**facts, lateral_lag=0.0))
    runs = []
    for man in (StepSteer(), Sinusoid(frequency=0.6, amplitude=0.35)):
        r = simulate(v, man, controller=_controller(v), sensors=False)
        ss = np.array([model.lateral(s, vx) for s, vx in zip(r["steer"], r["vx"])])
        runs.append((r.t[1] - r.t[0], ss, r["ay"]))
    cost = []
    for tau in LAG_GRID:
        total = 0.0
        for dt, ss, ay in runs:
            a = 1.0 - np.exp(-dt / tau) if tau > 0 else 1.0
            y = np.empty_like(ss)
            y[0] = ss[0]
            for k in range(1, len(ss)):
                y[k] = y[k - 1] + a * (ss[k] - y[k - 1])
            total += float(np.sqrt(np.mean((y - ay) ** 2)))
        cost.append(total)
    return float(LAG_GRID[int(np.argmin(cost))])


def input_model(v: Vehicle, r) -> dict:
    """The driver-input acceleration model: understeer curve fitted on the
    cornering run (delta = (L/v^2 + K) ay + K3 ay^3), pedal maps from the
    drivetrain parameters, lateral lag fitted on transient runs."""
    t = r.t
    m = (t > 2.0) & (r["ay"] <= AY_MAX) & (r["ay"] > 0.2)
    a, vx = r["ay"][m], r["vx"][m]
    delta = r["steer"][m] / v.steering.ratio
    A = np.column_stack([a, a**3])
    (k1, k3), *_ = np.linalg.lstsq(A, delta - v.wheelbase * a / vx**2, rcond=None)
    mass, rw = v.total_mass, v.front.wheel_radius
    brake = 2 * (v.front.brake_torque_max + v.rear.brake_torque_max) / (rw * mass)
    facts = {"steering_ratio": v.steering.ratio, "wheelbase": v.wheelbase,
             "understeer": float(k1), "understeer_cubic": float(k3),
             "ay_max": 0.9 * v.tyre.mu_y * 9.81,
             "drive_accel_max": v.powertrain.drive_torque_max / (rw * mass),
             "drive_power_per_mass": v.powertrain.drive_power_max / mass,
             "brake_accel_max": min(brake, v.tyre.mu_x * 9.81),
             "drag_per_mass": 0.5 * v.aero.air_density * v.aero.drag_coefficient * v.aero.frontal_area / mass,
             "rolling_resistance": v.tyre.rolling_resistance}
    facts["lateral_lag"] = lateral_lag(v, facts)
    return facts


def fit(v: Vehicle | None = None) -> dict:
    v = v or load_vehicle("pals")
    ay, dfy, r_ssc = cornering_data(v)
    ax, dfx = braking_points(v)
    comp = fit_compensation(ay, dfy, ax, dfx)
    inputs = input_model(v, r_ssc)
    src = resources.files("plant_sim").joinpath("data", "suv.toml").read_bytes()
    return {
        "format": FORMAT,
        "version": VERSION,
        "generated_by": "plant-sim fit",
        "vehicle": {"id": VEHICLE_ID, "configuration": v.configuration.name, "payload": v.payload,
                    "parameter_file_sha256": hashlib.sha256(src).hexdigest(),
                    "facts": {k: ([_round(e) for e in x] if isinstance(x, list) else _round(x))
                              for k, x in vehicle_facts(v).items()}},
        "input_model": {k: _round(x) for k, x in inputs.items()},
        "estimator": {k: _round(x) for k, x in estimator_facts(v, inputs["understeer"]).items()},
        "fit": {
            "ay": {"model": "dF = c1 ay + c2 ay^2 + c3 ay^3 (left turn; mirrored for right)",
                   "source": "ISO 4138 steady-state cornering, 100 km/h, PALS-PID", **comp["ay"]},
            "ax": {"model": "dF = k ax",
                   "source": "constant decelerations 1..6 m/s^2 from 100 km/h, PALS-PID (steady means)",
                   **comp["ax"]},
        },
    }


def default_path() -> Path:
    return Path(__file__).resolve().parents[2] / "palsctl" / "data" / "calibration.json"


def write(doc: dict, path: Path) -> None:
    path.write_text(json.dumps(doc, indent=2) + "\n")


# --- refit from recorded drives (plant-sim fit --from) -------------------------------

CORNERING, BRAKING = "steady-state-cornering", "constant-deceleration"
SOURCES = ("telemetry", "truth")
TRUTH_KEYS = ("plant/truth",)       # what only a bench records: fit --source truth needs it


def tyre_loads(v: Vehicle, t, s, torque, ay):
    """The four tyre vertical loads [N] of a drive from what a vehicle records: the
    ride heights ``s`` [n, 4] (compression from design height [m]), the measured
    rocker torques ``torque`` [n, 4] [N m] and the lateral acceleration ``ay`` [n]
    [m/s^2] at times ``t`` [s]. Per corner, the quasi-static balance of the
    unsprung mass:

        F_z = F_strut(s, ds/dt) + beta(s) T + F_link + m_u g

    * ``F_strut``: the suspension's own characteristic from the vehicle's design
      data (suv.toml: wheel-rate spring with its design-height preload, the
      damper curve on the ride-height rate, bump and rebound stops, the
      anti-roll bar where the configuration has one): the plant's ``strut_force``;
    * ``beta(s) T``: the rocker torque through the daemon's own leverage curve
      (``palsctl.control.feedforward.VehicleFacts.beta``, the calibration's facts);
    * ``F_link``: the vertical force the suspension links pass from the lateral tyre
      force through the roll centre (geometric load transfer, -(F_y h_rc + M/2) / y),
      with each axle's lateral force m ay (its static weight share: yaw balance in
      steady cornering) split between its wheels in proportion to their loads, and
      the axle's overturning couple M = sum F_z F_y / k_lat of the contact patches'
      lateral shift (k_lat: the tyre's lateral carcass stiffness, its cornering
      stiffness over its relaxation length).

    Left out (the fit's steady windows keep them small; ``plant-sim fit --from``
    prints the target's measured error when the recording also holds the plant's
    truth): the unsprung masses' vertical inertia and the tyre's damping (zero
    mean in a steady window), aero forces on the wheels (the body's downforce is
    in the springs), and anti-dive / anti-lift geometry (this car has none:
    ``chassis.pitch_centre_height`` = 0; a car with it needs the brake balance)."""
    from palsctl.control.feedforward import VehicleFacts

    from ..vehicle.layout import C_HRC, C_MU, C_Y, P_HPC
    from ..vehicle.suspension import strut_force
    from ..vehicle.tyre import lateral_carcass_stiffness

    p = pack(v)
    if p[P_HPC] != 0.0:
        raise ValueError(f"tyre_loads has no anti-dive term; this vehicle's pitch centre is {p[P_HPC]} m high")
    beta = VehicleFacts(**vehicle_facts(v)).beta
    sdot = np.gradient(s, t, axis=0) if len(t) > 1 else np.zeros_like(s)
    other = (1, 0, 3, 2)
    f = np.empty_like(s)
    for k in range(len(t)):
        for i in range(4):
            f[k, i] = (strut_force(p, i, s[k, i], sdot[k, i], s[k, other[i]]) + beta(s[k, i]) * torque[k, i]
                       + p[C_MU + i] * G)
    c = v.chassis
    share = np.array([c.b_rear, c.b_rear, c.a_front, c.a_front]) / v.wheelbase
    f_axle = v.total_mass * share * ay[:, None]           # [n, 4]: each corner's axle lateral force
    y, h = p[C_Y:C_Y + 4], p[C_HRC:C_HRC + 4]
    k_lat = lateral_carcass_stiffness(p)
    fz = f
    for _ in range(3):                                     # the split depends on the loads it changes
        load = np.clip(fz, 0.0, None)
        axle = np.repeat(load[:, 0::2] + load[:, 1::2], 2, axis=1)
        fy = f_axle * load / np.where(axle > 0.0, axle, 1.0)
        couple = np.repeat((load * fy)[:, 0::2] + (load * fy)[:, 1::2], 2, axis=1) / k_lat
        fz = f - (fy * h + 0.5 * couple) / y
    return fz


def _series(rows, width: int) -> np.ndarray:
    return np.array(rows, dtype=float).reshape(-1, width)


def recorded_runs(paths, v: Vehicle | None = None) -> list[dict]:
    """The runs in MCAP recordings: each ``plant/manoeuvre`` message starts a run
    (its name, windows and parameters: how a vehicle's test driver would log the
    manoeuvre); the samples that follow it belong to it. Per run, one dict with
    the manoeuvre document and two sources of t [s] (from the run's start), fz
    [n, 4] [N], ax, ay [m/s^2]:

    * ``telemetry``: what the daemon publishes, as any vehicle records it --
      ax, ay from the IMU with gravity removed by the attitude
      (``palsctl.control.inputs.kinematic_accelerations``, the daemon's own),
      fz from ``tyre_loads`` on the ride heights (``telemetry/estimate``) and the
      measured torques (``telemetry/torque``), joined on t_ns;
    * ``truth``: the plant's true tyre loads and CG accelerations
      (``plant/truth``, a bench only), or None when the file has none."""
    from types import SimpleNamespace

    from palsctl.control.inputs import kinematic_accelerations
    from palsctl.telemetry.recorder import read_messages

    v = v or load_vehicle("pals")
    runs: list = []
    for path in paths:
        for topic, _, _, data in read_messages(path):
            key = topic.split("/", 3)[-1] if topic.count("/") >= 3 else topic
            if key == "plant/manoeuvre":
                doc = json.loads(data)
                runs.append({"manoeuvre": doc, "t0": doc.get("t_ns", 0), "file": str(path),
                             "truth": [], "estimate": {}, "torque": {}})
            elif not runs:
                continue
            elif key == "plant/truth":
                d = json.loads(data)
                runs[-1]["truth"].append((d["t_ns"], *d["fz"], d["ax"], d["ay"]))
            elif key == "telemetry/estimate":
                d = json.loads(data)
                if d.get("ride_height") is not None:
                    runs[-1]["estimate"][d["t_ns"]] = d
            elif key == "telemetry/torque":
                d = json.loads(data)
                runs[-1]["torque"][d["t_ns"]] = d["measured"]
    out = []
    for r in runs:
        truth = None
        if r["truth"]:
            a = _series(r["truth"], 7)
            truth = {"t": (a[:, 0] - r["t0"]) / 1e9, "fz": a[:, 1:5], "ax": a[:, 5], "ay": a[:, 6]}
        rows = []
        for t_ns in sorted(set(r["estimate"]) & set(r["torque"])):
            e, tq = r["estimate"][t_ns], r["torque"][t_ns]
            vals = [e.get("ax_meas"), e.get("ay_meas"), e.get("roll"), e.get("pitch"), *e["ride_height"], *tq]
            if all(isinstance(x, (int, float)) for x in vals):
                rows.append((t_ns, *vals))
        a = _series(rows, 13)
        t = (a[:, 0] - r["t0"]) / 1e9
        acc = np.array([kinematic_accelerations(SimpleNamespace(accel_x=x, accel_y=y, roll=ro, pitch=pi))
                        for x, y, ro, pi in a[:, 1:5]]).reshape(-1, 2)
        telemetry = {"t": t, "ax": acc[:, 0], "ay": acc[:, 1],
                     "fz": tyre_loads(v, t, a[:, 5:9], a[:, 9:13], acc[:, 1]) if len(t) else np.zeros((0, 4))}
        out.append({"manoeuvre": r["manoeuvre"], "file": r["file"], "telemetry": telemetry, "truth": truth})
    return out


def _fit_runs(corner, brake, source: str) -> dict:
    samples = [cornering_samples(r[source]["t"], r[source]["fz"], r[source]["ay"],
                                 r["manoeuvre"]["parameters"]["t_start"]) for r in corner]
    points = [braking_point(r[source]["t"], r[source]["fz"], r[source]["ax"], r["manoeuvre"]["parameters"]["t_brake"],
                            r["manoeuvre"]["windows"]["braking"]) for r in brake]
    fit = fit_compensation(np.concatenate([s[0] for s in samples]), np.concatenate([s[1] for s in samples]),
                           np.array([p[0] for p in points]), np.array([p[1] for p in points]))
    return {"samples": samples, "points": points, **fit}


def fit_recordings(paths, source: str = "telemetry") -> dict:
    """The compensation fit (``fit_compensation``) on recorded drives -- the
    steady-state cornering run(s) and the constant-deceleration runs -- from the
    daemon's telemetry (``source="telemetry"``: what a vehicle records) or the
    bench's plant truth (``"truth"``). When the recording also holds the truth,
    ``target_error`` gives the telemetry target's error against it over the same
    samples (per axis and corner, RMS and largest [N]) and ``truth_fit`` the fit
    on the truth."""
    from ..errors import InputError

    if source not in SOURCES:
        raise InputError(f"--source: {source!r} not one of {', '.join(SOURCES)}")
    runs = recorded_runs(paths)

    def usable(r, name):
        return r["manoeuvre"]["name"] == name and r[source] is not None and len(r[source]["t"]) > 0

    corner = [r for r in runs if usable(r, CORNERING)]
    brake = [r for r in runs if usable(r, BRAKING)]
    if not corner or len(brake) < 2:
        found = ", ".join(sorted({r["manoeuvre"]["name"] for r in runs})) or "no plant/manoeuvre message"
        what = ("the daemon's telemetry (telemetry/estimate with ride_height, telemetry/torque)"
                if source == "telemetry" else "the plant's truth (plant/truth)")
        raise InputError(f"fit --from needs a recorded {CORNERING} run and at least two {BRAKING} runs "
                         f"with {what}; found: {found}")
    out = {"source": source,
           "runs": [f"{r['manoeuvre']['name']} ({len(r[source]['t'])} samples, {r['file']})" for r in corner + brake]}
    fit = _fit_runs(corner, brake, source)
    out.update({k: fit[k] for k in ("ay", "ax")})
    if source == "telemetry" and all(r["truth"] is not None for r in corner + brake):
        truth = _fit_runs(corner, brake, "truth")
        out["truth_fit"] = {k: truth[k] for k in ("ay", "ax")}
        out["target_error"] = target_error(corner, fit, truth)
    return out


def target_error(corner, fit: dict, truth: dict) -> dict:
    """The telemetry target against the plant's truth on the same drives, per
    axis and corner [N]: the cornering samples' load changes compared at the
    truth's times (the truth binned onto the telemetry's ay by interpolation in
    time), and the braking points' steady means."""
    out = {"ay": {}, "ax": {}}
    errs = []
    for r, (ay_t, df_t) in zip(corner, fit["samples"]):
        tt, tr = r["telemetry"], r["truth"]
        t_start = r["manoeuvre"]["parameters"]["t_start"]
        m = (tt["t"] > t_start + 1.0) & (np.cumsum(tt["ay"] > AY_MAX) == 0)
        base = tr["fz"][(tr["t"] > 0.5) & (tr["t"] < t_start)].mean(axis=0)
        ref = np.column_stack([np.interp(tt["t"][m], tr["t"], tr["fz"][:, i]) for i in range(4)]) - base
        errs.append(df_t - ref)
    e = np.concatenate(errs)
    dp = np.array([p[1] for p in fit["points"]]) - np.array([p[1] for p in truth["points"]])
    for i, c in enumerate(CORNERS):
        out["ay"][c] = {"rms_N": float(np.sqrt(np.mean(e[:, i] ** 2))), "max_N": float(np.max(np.abs(e[:, i])))}
        out["ax"][c] = {"rms_N": float(np.sqrt(np.mean(dp[:, i] ** 2))), "max_N": float(np.max(np.abs(dp[:, i])))}
    return out


def compare_fits(recorded: dict, batch: dict, points: int = 200) -> dict:
    """Per corner and axis: RMS difference of the two fitted models over the
    batch fit's valid range, relative to the RMS of the batch model [1]."""
    out = {}
    for axis in ("ay", "ax"):
        lo, hi = batch[axis]["valid_range"]
        a = np.linspace(lo, hi, points)
        out[axis] = {}
        for c in CORNERS:
            def model(f):
                k = f[axis]["coefficients"][c]
                return (k[0] * a + k[1] * a**2 + k[2] * a**3) if axis == "ay" else k * a
            ref = model(batch)
            out[axis][c] = float(np.sqrt(np.mean((model(recorded) - ref) ** 2)) / np.sqrt(np.mean(ref**2)))
    return out
