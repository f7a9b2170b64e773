"""``plant-sim study`` (``make reproduce``): the paper's section IV on this plant.

Every manoeuvre for passive, PALS-PID and FF-PID-non (and FF-SS-PID, PALS-PID
with the paper's Table II gains and the strongest PID within the margins where
they add something), run in parallel processes with a progress bar; writes
``results/report.md`` and the figures (``report``).

One parameter set, the shipped controller defaults: the tuned gains
(``palsctl.control.gains.DEFAULT``) and torque limits (``TorqueLimits()``, the
daemon's default too). Steps whose inputs come from other runs are submitted when
those finish: the fixed-timing fishhooks take the passive car's reversal time,
the strongest-PID sinusoids the gains found on the identified loops.
"""

from __future__ import annotations

import math
import os
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass

import numpy as np

from . import actuator_audit, faults, loop, metrics
from ..errors import DivergenceError, InputError
from ..scenarios.manoeuvres import (AccelerationBraking, BrakeInTurn, SlowRampSteer, StepSteer, Sinusoid,
                                    calibrate_delta_ini, make_fishhook, make_j_turn, reversal_time)
from ..controllers import make_controller
from ..sim import simulate
from ..vehicle.events import Outcome, classify_result, indeterminate
from ..vehicle.params import load_vehicle

DEG = 180.0 / math.pi
# scheme -> (configuration, controller mode, gain set)
SCHEMES = {"passive": ("passive", None, None), "bar-less": ("pals", None, None),
           "PALS-PID": ("pals", "PID", "tuned"), "PALS-PID (Table II)": ("pals", "PID", "table-ii"),
           "FF-PID-non": ("pals", "FF_PID", "tuned"), "FF-SS-PID": ("pals", "FF_SS_PID", "tuned"),
           "strongest PID": ("pals", "PID", "strongest")}
MAIN = ("passive", "PALS-PID", "FF-PID-non")
FREQS = (0.2, 0.4, 0.6, 0.8, 1.0)
AMPLITUDES_DEG = (10.0, 20.0, 30.0, 40.0)
MES = (35, 40, 45, 50, 55, 60)
CONTINUOUS_LIMIT = load_vehicle("pals").front.lss_torque_continuous   # [N m] the front actuators' continuous LSS rating (suv.toml)
NHTSA_MAX_MES = 50                # [mph] the NHTSA fishhook's highest entrance speed: above it, beyond the procedure
BODE_SCHEMES = ("passive", "bar-less", "PALS-PID (Table II)", "PALS-PID", "FF-PID-non")
BODE_F0, BODE_HARMONICS, BODE_AMPLITUDE = 0.1, (1, 2, 3, 4, 5, 6, 8, 10, 12, 15, 20, 25, 30, 40), math.radians(3.0)
KEEP = ("t", "roll", "pitch", "ay", "ax", "vx", "vy", "yaw_rate", "psi", "steer")
# Where the feedforward pays and where it costs: FF-PID-non beside PALS-PID over
# manoeuvre x torque limit x loop delay x payload (the paper's question, asked of
# this plant). (label, manoeuvre, options); the limits [N m]: the shipped peak
# (None) and the continuous rating; the delays [s] added to every sensor's
# transport delay (the whole loop: IMU, attitude, steering, pedals).
PAY_MANOEUVRES = (("sinusoid 0.6 Hz, 20 deg", "sinusoid", (("f", 0.6), ("a", 20.0))),
                  ("step steer", "step-steer", ()), ("brake in a turn", "brake-in-turn", ()),
                  ("fishhook 50 mph", "fishhook", (("mes", 50),)), ("fishhook 55 mph", "fishhook", (("mes", 55),)))
PAY_LIMITS = (None, CONTINUOUS_LIMIT)
PAY_DELAYS = (0.0, 0.008)
PAY_PAYLOADS = ("nominal", "light", "heavy")
PAY_SCHEMES = ("PALS-PID", "FF-PID-non")
LOOP_DELAY_FIELDS = ("imu_delay", "attitude_delay", "steering_delay", "pedal_delay")


@dataclass(frozen=True)
class Case:
    key: str
    scheme: str
    manoeuvre: str
    options: tuple = ()
    payload: str = "nominal"
    tyre: str = "road"
    limit: float | None = None     # [N m] the controller's torque limit; None: the shipped default
    delay: float = 0.0             # [s] added to every sensor's transport delay (a slower loop)
    gains: tuple = ()              # for "strongest PID": ((kp, ki, kd, f_d) pitch, (...) roll)


def delay_overrides(configuration: str, delay: float) -> dict:
    """``load_vehicle`` overrides adding ``delay`` [s] to every sensor transport delay."""
    if not delay:
        return {}
    base = load_vehicle(configuration).sensors
    return {f"sensors.{f}": getattr(base, f) + delay for f in LOOP_DELAY_FIELDS}


def shipped_limits():
    from palsctl.config import Config
    from palsctl.control.controller import TorqueLimits
    lim = Config().limits
    return TorqueLimits(tuple(lim.torque_nm), lim.rate_nm_per_s)


def gains_of(case: Case) -> dict:
    from palsctl.control.gains import GAIN_SETS, PID, AttitudeGains, gain_set
    _, _, name = SCHEMES[case.scheme]
    if name == "strongest":
        g = AttitudeGains(PID(*case.gains[0]), PID(*case.gains[1]))
        return gain_set(pid=g, ff=g)
    return GAIN_SETS[name]


def study_controller(mode, config=None, gains=None, limit: float | None = None):
    """The study's controller for ``mode`` (None: none): ``make_controller``'s
    with ``limit`` [N m per corner] replacing the configuration's torque limits
    and ``gains`` (a gain set) its gains, for the study's comparisons."""
    if limit is not None:
        import dataclasses

        from palsctl.config import Config
        config = config or Config()
        config = dataclasses.replace(config, limits=dataclasses.replace(config.limits, torque_nm=(limit,) * 4))
    return make_controller(mode, config, gains)


class _Bode:
    """Steering multisine at 100 km/h: small amplitudes at harmonics of 0.1 Hz."""

    name = "bode"
    t_settle = 5.0

    def __init__(self):
        rng = np.random.default_rng(5)
        self.freqs = BODE_F0 * np.array(BODE_HARMONICS, float)
        self.phases = rng.uniform(0, 2 * math.pi, len(self.freqs))
        self.duration = self.t_settle + 2.0 / BODE_F0
        self.initial_speed = 100 / 3.6
        self.windows = {"analysis": (self.t_settle, self.duration)}

    def steer(self, t):
        return BODE_AMPLITUDE * float(np.sum(np.sin(2 * math.pi * self.freqs * t + self.phases)))

    def driver(self, vehicle, dt):
        from ..scenarios.driver import SteeringAtSpeed
        return SteeringAtSpeed(vehicle, dt, self.initial_speed, self.steer)


def build_manoeuvre(case: Case):
    name, opts = case.manoeuvre, dict(case.options)
    if name == "step-steer":
        return StepSteer()
    if name == "steady-state-cornering":
        return SlowRampSteer()
    if name == "brake-in-turn":
        return BrakeInTurn()
    if name == "accel-brake":
        return AccelerationBraking()
    if name == "fishhook":
        # one delta_ini for every configuration: the nominal passive car's on this tyre
        return make_fishhook(opts["mes"], delta_ini=calibrate_delta_ini("nominal", tyre=case.tyre),
                             reversal_time=opts.get("reversal"))
    if name == "j-turn":
        return make_j_turn(opts["mes"], delta_ini=calibrate_delta_ini("nominal", tyre=case.tyre))
    if name == "sinusoid":
        return Sinusoid(frequency=opts["f"], amplitude=math.radians(opts["a"]))
    if name == "bode":
        return _Bode()
    raise ValueError(name)


def _bode(r, man) -> dict:
    m = metrics.window_mask(r.t, man.windows["analysis"])
    t = r.t[m]
    basis = np.exp(-2j * math.pi * np.outer(man.freqs, t))
    h = (basis @ r["roll"][m]) / (basis @ r["ay"][m])
    return {"freqs": man.freqs, "roll_per_ay": h}


def run_case(case: Case) -> dict:
    if case.scheme == "fault":
        return faults.run_case(case)
    if case.manoeuvre.startswith("loop-"):
        plant = loop.identify(load_vehicle("pals"), case.manoeuvre[5:])
        return {"case": case, "plant": plant}
    config, mode, _ = SCHEMES[case.scheme]
    v = load_vehicle(config, case.payload, tyre=case.tyre, overrides=delay_overrides(config, case.delay))
    man = build_manoeuvre(case)
    controller = study_controller(mode, gains=gains_of(case) if mode else None, limit=case.limit)
    out = {"case": case, "windows": man.windows}
    try:
        r = simulate(v, man, controller=controller, seed=1)
    except DivergenceError as exc:
        if case.manoeuvre != "fishhook":
            raise
        # a fishhook can end in a landing that the fixed-step integrator does not
        # survive: reported as such (the report's tables say "indeterminate (solver)")
        out.update({"diverged_at": exc.t, "rolled_over": False, "rollover_time": None, "events": [],
                    "roll": np.array([np.nan]), "outcome": indeterminate(exc.t)})
        return out
    out.update({"rolled_over": r.rolled_over, "rollover_time": r.rollover_time, "outcome": classify_result(r),
                "events": [(e.kind, e.side, e.start, e.end) for e in r.events]})
    out.update({k: r[k] for k in KEEP})
    out["fz"] = r.corners("fz")
    out["t_lss"] = r.corners("t_lss")
    out["temp_max"] = float(np.max(r.corners("temp")))
    if v.configuration.actuators:
        out["actuator"] = actuator_audit.record(r)
    if case.manoeuvre == "bode":
        out["bode"] = _bode(r, man)
    if case.manoeuvre == "fishhook":
        try:
            out["reversal_time"] = reversal_time(r.t, r["steer"], man.delta_fh)
        except InputError:            # over (or still turning) before the first turn ended
            out["reversal_time"] = None
    return out


# ------------------------------------------------------------------------------------
# the cases
# ------------------------------------------------------------------------------------

FISHHOOK_VARIANTS = (("nhtsa", "nominal", "road"), ("fixed", "nominal", "road"),
                     ("nhtsa", "light", "road"), ("nhtsa", "heavy", "road"),
                     ("fixed", "light", "road"), ("fixed", "heavy", "road"),
                     ("nhtsa", "nominal", "high-grip"))


def fh_key(scheme, mes, procedure="nhtsa", payload="nominal", tyre="road"):
    return f"fh/{procedure}/{payload}/{tyre}/{scheme}/{mes}"


def cases() -> list[Case]:
    """Every case whose inputs are known before the study starts."""
    out = [Case("loop/roll", "PALS-PID", "loop-roll"), Case("loop/pitch", "PALS-PID", "loop-pitch")]
    for s in ("passive", "PALS-PID", "FF-PID-non", "FF-SS-PID", "PALS-PID (Table II)"):
        out += [Case(f"step/{s}", s, "step-steer"), Case(f"bit/{s}", s, "brake-in-turn")]
    for s in ("PALS-PID", "FF-PID-non"):
        out.append(Case(f"step/{s}/continuous", s, "step-steer", limit=CONTINUOUS_LIMIT))
        out.append(Case(f"fh/limit/{s}/50", s, "fishhook", (("mes", 50),), limit=CONTINUOUS_LIMIT))
    for s in MAIN:
        out += [Case(f"ssc/{s}", s, "steady-state-cornering"), Case(f"ab/{s}", s, "accel-brake"),
                Case(f"jturn/{s}", s, "j-turn", (("mes", 40),))]
        for procedure, payload, tyre in FISHHOOK_VARIANTS:
            if procedure == "fixed":
                continue      # submitted once the passive car's reversal time is known (its own run is the NHTSA one)
            for mes in MES:
                out.append(Case(fh_key(s, mes, procedure, payload, tyre), s, "fishhook", (("mes", mes),),
                                payload, tyre))
        for f in FREQS:
            for a in AMPLITUDES_DEG:
                out.append(Case(f"sin/{s}/{f}/{a}", s, "sinusoid", (("f", f), ("a", a))))
    out.append(Case("jturn/passive/high-grip", "passive", "j-turn", (("mes", 40),), tyre="high-grip"))
    for s in BODE_SCHEMES:
        out.append(Case(f"bode/{s}", s, "bode"))
    known = {c.key for c in out}
    return out + [c for c in pay_cases() if c.key not in known] + faults.cases()


def pay_key(label: str, scheme: str, limit=None, delay=0.0, payload="nominal") -> str:
    """The run of one cell of the feedforward grid: the study's own run where the
    cell is one (shipped limit or the continuous one's step steer and 50 mph
    fishhook, nominal loop), else its own. The passive car's reference ignores
    limit and delay."""
    _, man, opts = next(m for m in PAY_MANOEUVRES if m[0] == label)
    o = dict(opts)
    if scheme == "passive":
        limit, delay = None, 0.0
    if delay == 0.0 and limit is None:
        if man == "fishhook":
            return fh_key(scheme, o["mes"], "nhtsa", payload)
        if payload == "nominal":
            return {"sinusoid": f"sin/{scheme}/{o.get('f')}/{o.get('a')}", "step-steer": f"step/{scheme}",
                    "brake-in-turn": f"bit/{scheme}"}[man]
    if delay == 0.0 and limit == CONTINUOUS_LIMIT and payload == "nominal":
        if man == "step-steer":
            return f"step/{scheme}/continuous"
        if man == "fishhook" and o["mes"] == 50:
            return f"fh/limit/{scheme}/50"
    return f"pay/{label}/{limit or 'peak'}/{1e3 * delay:g} ms/{payload}/{scheme}"


def pay_cases() -> list[Case]:
    """Every run the feedforward grid reads (duplicates of the study's own runs
    are dropped by ``cases``)."""
    out = {}
    for label, man, opts in PAY_MANOEUVRES:
        for payload in PAY_PAYLOADS:
            key = pay_key(label, "passive", payload=payload)
            out[key] = Case(key, "passive", man, opts, payload)
            for limit in PAY_LIMITS:
                for delay in PAY_DELAYS:
                    for s in PAY_SCHEMES:
                        key = pay_key(label, s, limit, delay, payload)
                        out[key] = Case(key, s, man, opts, payload, limit=limit, delay=delay)
    return list(out.values())


def dependent_cases(result: dict, results: dict) -> list[Case]:
    """Cases that ``result`` (just finished) makes possible."""
    case = result["case"]
    out = []
    if case.manoeuvre == "fishhook" and case.scheme == "passive" and case.key.startswith("fh/nhtsa/"):
        _, _, payload, tyre, _, mes = case.key.split("/")
        if ("fixed", payload, tyre) in FISHHOOK_VARIANTS and result.get("reversal_time") is not None:
            for s in ("PALS-PID", "FF-PID-non"):
                out.append(Case(fh_key(s, int(mes), "fixed", payload, tyre), s, "fishhook",
                                (("mes", int(mes)), ("reversal", result["reversal_time"])), payload, tyre))
    if case.manoeuvre.startswith("loop-") and "loop/roll" in results and "loop/pitch" in results:
        strongest = strongest_pid(results["loop/roll"]["plant"], results["loop/pitch"]["plant"])
        gains = (strongest["pitch"], strongest["roll"])
        for f in FREQS:
            for a in AMPLITUDES_DEG:
                out.append(Case(f"sin/strongest PID/{f}/{a}", "strongest PID", "sinusoid", (("f", f), ("a", a)),
                                gains=gains))
    return out


STRONGEST_KP = (15000.0, 17500.0, 20000.0, 22500.0, 25000.0, 30000.0, 35000.0, 40000.0, 50000.0)


def strongest_pid(roll_plant, pitch_plant) -> dict:
    """Per axis, the highest Kp (with Ki = 2 Kp and the best Kd, D filter of a
    small grid) whose loop meets PM >= 45 deg, GM >= 6 dB, Ms <= 2: the strongest
    feedback the margins allow, for setting the feedforward beside it."""
    out = {}
    for axis, plant in (("roll", roll_plant), ("pitch", pitch_plant)):
        best = None
        for kp in STRONGEST_KP:
            for r in (0.04, 0.06, 0.08, 0.1):
                for fd in (100.0, 150.0, 200.0):
                    m = loop.margins(plant, kp, 2 * kp, r * kp, fd)
                    if m.meets() and (best is None or (kp, -m.peak_sensitivity) > (best[0], -best[4])):
                        best = (kp, 2 * kp, r * kp, fd, m.peak_sensitivity)
        if best is None:
            raise InputError(f"no gains on the strongest-PID grid meet the margins on the {axis} loop")
        out[axis] = best[:4]
    return out


def run_all(workers: int | None = None, progress=True) -> dict:
    """Run every case (dependent ones as their inputs arrive); refuse a shipped
    gain set that the identified loops say is unstable."""
    todo = cases()
    todo.sort(key=lambda c: not (c.manoeuvre.startswith("loop-") or c.manoeuvre == "steady-state-cornering"))
    results = {}
    workers = workers or min(2, os.cpu_count() or 1)
    calibrate_delta_ini("nominal")      # warm the cache (and numba) before forking
    from rich.progress import Progress
    with Progress(disable=not progress) as bar, ProcessPoolExecutor(workers) as pool:
        task = bar.add_task("paper study", total=len(todo))
        pending = {pool.submit(run_case, c) for c in todo}
        while pending:
            done, pending = wait(pending, return_when=FIRST_COMPLETED)
            for fut in sorted(done, key=lambda f: f.result()["case"].key):
                r = fut.result()
                results[r["case"].key] = r
                more = dependent_cases(r, results)
                bar.update(task, total=bar.tasks[0].total + len(more), advance=1)
                pending |= {pool.submit(run_case, c) for c in more}
                if r["case"].manoeuvre.startswith("loop-"):
                    try:
                        _refuse_unstable(results)
                    except InputError:
                        pool.shutdown(cancel_futures=True)
                        raise
    return results


def _refuse_unstable(results: dict) -> None:
    from palsctl.control.gains import DEFAULT
    for axis in ("roll", "pitch"):
        if f"loop/{axis}" not in results:
            continue
        plant = results[f"loop/{axis}"]["plant"]
        for mode, g in DEFAULT.items():
            a = getattr(g, axis)
            loop.check_stable(loop.margins(plant, a.kp, a.ki, a.kd, a.d_filter_hz), f"shipped {mode} gains")


# ------------------------------------------------------------------------------------
# figures of merit
# ------------------------------------------------------------------------------------

def _w(r, name):
    return metrics.window_mask(r["t"], r["windows"][name])


def step_metrics(res: dict) -> dict:
    base = res["step/passive"]
    m = _w(base, "response")
    out = {}
    keys = {s: f"step/{s}" for s in ("PALS-PID", "FF-PID-non", "FF-SS-PID", "PALS-PID (Table II)")}
    keys.update({f"{s}, continuous": f"step/{s}/continuous" for s in ("PALS-PID", "FF-PID-non")})
    for label, key in keys.items():
        if key not in res:
            continue
        r = res[key]
        mit = 1 - metrics.rms(r["roll"][m]) / metrics.rms(base["roll"][m])
        roll = r["roll"][m] * DEG
        k = int(np.argmax(roll))
        rebound = float(np.max(roll[k:] - np.minimum.accumulate(roll[k:]))) if k < len(roll) - 1 else 0.0
        out[label] = {"mitigation": 100 * mit, "rebound_deg": rebound, "temp_max": r["temp_max"]}
    return out


def ssc_metrics(res: dict) -> dict:
    out = {}
    for s in MAIN:
        r = res[f"ssc/{s}"]
        ay, roll = r["ay"], np.abs(r["roll"]) * DEG
        held = np.nonzero(roll > 0.1)[0]
        ay_held = float(ay[held[0]]) if len(held) else float(np.max(ay))
        tsat = np.nonzero(np.max(np.abs(r["t_lss"]), axis=1) >= 0.99 * np.max(np.abs(r["t_lss"]) + 1e-9))[0]
        out[s] = {"ay_level_limit": ay_held,
                  "ay_at_max_torque": float(ay[tsat[0]]) if s != "passive" and len(tsat) else float("nan"),
                  "rolled_over": r["rolled_over"], "ay_max": float(np.max(ay))}
    return out


def bit_metrics(res: dict) -> dict:
    out = {}
    for s in ("passive", "PALS-PID", "FF-PID-non", "FF-SS-PID", "PALS-PID (Table II)"):
        if f"bit/{s}" not in res:
            continue
        r = res[f"bit/{s}"]
        t, pitch = r["t"], r["pitch"] * DEG
        t0, t1 = r["windows"]["braking"]
        m = (t >= t0) & (t <= t1)
        after = t >= t0
        stop = t1
        spike = float(np.max(pitch[(t > stop - 0.2) & (t < stop + 1.5)]))
        out[s] = {"pitch_mean": float(np.mean(pitch[m])),
                  "pitch_settling_s": metrics.settling_time(t[after], pitch[after], t0, band=0.02),
                  "roll_settling_s": metrics.settling_time(t[after], r["roll"][after] * DEG, t0, band=0.02),
                  "standstill_spike_deg": spike - float(np.mean(pitch[t > stop + 2.0]))}
    return out


def ab_metrics(res: dict) -> dict:
    out = {}
    base = res["ab/passive"]
    for s in MAIN:
        r = res[f"ab/{s}"]
        acc = _w(r, "acceleration")
        stop = _w(r, "stop")
        out[s] = {"pitch_accel_mean": float(np.mean(r["pitch"][acc] * DEG)),
                  "pitch_stop_mean": float(np.mean(r["pitch"][stop] * DEG)),
                  "stop_correction": 100 * (1 - np.mean(r["pitch"][stop]) / np.mean(base["pitch"][_w(base, "stop")]))}
    return out


def fishhook_run(r: dict) -> dict:
    """One fishhook's figures: outcome (``events.classify``: wheels and spin-out),
    lift and tip-up intervals, peak |roll|."""
    lifts = [(round(a, 2), round(b, 2)) for k, side, a, b in r["events"] if k == "two-wheel-lift"]
    tips = [(round(a, 2), round(b, 2)) for k, side, a, b in r["events"] if k == "tip-up"]
    return {"rolled_over": r["rolled_over"], "lifts": lifts, "tip_ups": tips, "diverged_at": r.get("diverged_at"),
            "outcome": r["outcome"],
            "roll_peak": float(np.nanmax(np.abs(r["roll"])) * DEG) if "diverged_at" not in r else float("nan"),
            "reversal_time": r.get("reversal_time")}


def fishhook_metrics(res: dict, procedure="nhtsa", payload="nominal", tyre="road") -> dict:
    """Per scheme: each speed's figures and the first two-wheel-lift, tip-up,
    rollover and spin-out speeds of the sweep (None: not up to the sweep's top)."""
    out = {}
    for s in MAIN:
        runs = {}
        for mes in MES:
            key = fh_key("passive" if procedure == "fixed" and s == "passive" else s, mes,
                         "nhtsa" if s == "passive" else procedure, payload, tyre)
            if key in res:
                runs[mes] = fishhook_run(res[key])

        def first(pred):
            return next((mes for mes, f in runs.items() if pred(f)), None)

        out[s] = {"runs": runs, "first_lift": first(lambda f: bool(f["lifts"]) or f["rolled_over"]),
                  "first_tip_up": first(lambda f: bool(f["tip_ups"]) or f["rolled_over"]),
                  "first_rollover": first(lambda f: f["rolled_over"]),
                  "first_spin_out": first(lambda f: f["outcome"].spun)}
    return out


def sinusoid_metrics(res: dict) -> dict:
    out = {}
    for s in ("PALS-PID", "FF-PID-non", "strongest PID"):
        grid = {}
        for f in FREQS:
            for a in AMPLITUDES_DEG:
                key = f"sin/{s}/{f}/{a}"
                if key not in res:
                    continue
                r, b = res[key], res[f"sin/passive/{f}/{a}"]
                m = _w(b, "sine")
                grid[(f, a)] = 100 * metrics.rms(r["roll"][m]) / metrics.rms(b["roll"][m])
        if grid:
            out[s] = grid
    return out


def loop_table(res: dict) -> list[dict]:
    """Margins of the gain sets on the identified loops."""
    from palsctl.control.gains import PER_DEG, TABLE_II, TUNED
    rows = []
    sets = [("PALS-PID, tuned (shipped; FF-PID-non's PID too)", TUNED["PID"]),
            ("PALS-PID, Table II (SI)", TABLE_II["PID"]), ("FF-PID-non, Table II (SI)", TABLE_II["FF_PID"])]
    strongest = strongest_pid(res["loop/roll"]["plant"], res["loop/pitch"]["plant"])
    for label, g in sets:
        for axis in ("roll", "pitch"):
            a = getattr(g, axis)
            rows.append({"set": label, "axis": axis, "gains": (a.kp, a.ki, a.kd, a.d_filter_hz),
                         "m": loop.margins(res[f"loop/{axis}"]["plant"], a.kp, a.ki, a.kd, a.d_filter_hz)})
    for axis in ("roll", "pitch"):
        g = strongest[axis]
        rows.append({"set": "strongest PID within the margins", "axis": axis, "gains": g,
                     "m": loop.margins(res[f"loop/{axis}"]["plant"], *g)})
    a = TABLE_II["PID"].roll
    g = (a.kp * PER_DEG, a.ki * PER_DEG, a.kd * PER_DEG, a.d_filter_hz)
    rows.append({"set": "PALS-PID, Table II read per degree", "axis": "roll", "gains": g,
                 "m": loop.margins(res["loop/roll"]["plant"], *g)})
    return rows


def jturn_metrics(res: dict) -> dict:
    out = {}
    for key in [k for k in res if k.startswith("jturn/")]:
        r = res[key]
        out[key[len("jturn/"):]] = fishhook_run(r) | {"ay_peak": float(np.max(r["ay"]))}
    return out


def fit_accuracy(res: dict) -> dict:
    """dF_tz RMSE of the two compensation models against the plant, on steady-state
    cornering and brake in a turn (the PALS-PID runs), as the paper's Figs. 20-21."""
    from palsctl.control.feedforward import default_calibration_path, load_calibration
    cal = load_calibration(default_calibration_path(), "pals-suv")
    out = {}
    for key, label in (("ssc/PALS-PID", "steady-state cornering"), ("bit/PALS-PID", "brake in a turn")):
        r = res[key]
        t = r["t"]
        base = r["fz"][(t > 0.2) & (t < 0.9)].mean(axis=0)
        m = t > 1.0
        if key.startswith("ssc"):
            m &= r["ay"] <= 8.0
        actual = r["fz"][m] - base
        row = {}
        for name, model in (("fitted", cal.fitted), ("steady-state", cal.steady_state)):
            pred = np.array([model.delta_fz(ax, ay, 0.0) for ax, ay in zip(r["ax"][m], r["ay"][m])])
            row[name] = float(np.sqrt(np.mean((pred - actual) ** 2)))
        out[label] = row
    return out



PAY_MARGIN = 2.0    # [points of the passive car's figure] a smaller difference is a tie


def _severity(o) -> tuple:
    """Worse outcomes sort higher: what the wheels did, then a spin-out."""
    return (len(Outcome) - list(Outcome).index(o.wheels), o.spun)


def pay_cell(label: str, res: dict, limit, delay, payload) -> dict:
    """One cell of the feedforward grid: each scheme's figure in % of the passive
    car's (RMS roll for the sinusoid and the step steer, mean pitch while braking
    in a turn, peak |roll| in the fishhook, beside its outcome) and the verdict:
    "pays" (FF-PID-non lower by more than ``PAY_MARGIN`` points, or a milder
    fishhook outcome), "costs" (the reverse) or "even"."""
    _, man, _ = next(m for m in PAY_MANOEUVRES if m[0] == label)
    base = res[pay_key(label, "passive", payload=payload)]
    cell = {}
    for s in PAY_SCHEMES:
        r = res[pay_key(label, s, limit, delay, payload)]
        if man == "fishhook":
            peak = float(np.max(np.abs(r["roll"]))) if "diverged_at" not in r else math.nan
            fig = 100 * peak / float(np.max(np.abs(base["roll"])))
        elif man == "brake-in-turn":
            m = _w(base, "braking")
            fig = 100 * float(np.mean(r["pitch"][m])) / float(np.mean(base["pitch"][m]))
        else:
            m = _w(base, "sine" if man == "sinusoid" else "response")
            fig = 100 * metrics.rms(r["roll"][m]) / metrics.rms(base["roll"][m])
        cell[s] = {"figure": fig, "outcome": r["outcome"]}
    pid, ff = cell["PALS-PID"], cell["FF-PID-non"]
    if Outcome.INDETERMINATE in (pid["outcome"].wheels, ff["outcome"].wheels):
        verdict = "indeterminate"
    elif man == "fishhook" and _severity(ff["outcome"]) != _severity(pid["outcome"]):
        verdict = "pays" if _severity(ff["outcome"]) < _severity(pid["outcome"]) else "costs"
    else:
        d = ff["figure"] - pid["figure"]
        verdict = "pays" if d < -PAY_MARGIN else "costs" if d > PAY_MARGIN else "even"
    return {"manoeuvre": label, "limit": limit, "delay": delay, "payload": payload, "fishhook": man == "fishhook",
            "PALS-PID": pid, "FF-PID-non": ff, "verdict": verdict}


def feedforward_grid(res: dict) -> list[dict]:
    """Every cell of manoeuvre x torque limit x loop delay x payload (``pay_cell``)."""
    return [pay_cell(label, res, limit, delay, payload) for label, _, _ in PAY_MANOEUVRES
            for limit in PAY_LIMITS for delay in PAY_DELAYS for payload in PAY_PAYLOADS]
