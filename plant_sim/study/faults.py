"""The single-actuator fault table of the study (issue 18): every corner x fault
kind x {ISO step steer, fishhook at 45 and 55 mph} on FF-PID-non (the shipped
mode, the daemon's control step with its corner health and re-allocation),
beside the passive car and the healthy PALS car; and the torque-limit sweep
that says what actuator the step steer needs to be at least as good as the
passive car.

Fault kinds (onset ``ONSET`` s, 0.3 s into the steering of both manoeuvres,
when the torques are building up; ``plant_sim.vehicle.faults`` for the plant):

* ``stuck``          -- the inverter holds the torque reference it had at onset;
* ``open``           -- open circuit (a blown phase), unreported;
* ``inverter-open``  -- the inverter faulted into an open-circuit fail-safe, unreported;
* ``inverter-short`` -- ... into an active short circuit (the default fail-safe), unreported;
* ``reported``       -- the drive reports OVERCURRENT on Actuator_Health and sits in its
  default fail-safe (what a drive that detects its own fault does);
* ``silent``         -- the drive stops answering: its inverter gets no commands (its
  fail-safe) and the controller sees its measured torque frozen at the onset value.

Cost: 72 fault runs + 3 passive + 3 healthy + the sweep, each a few seconds of
one core (a fishhook at 55 mph with FF-PID-non: ~2 s). No corner symmetry is
used: the step steer turns one way and the fishhook's two turns differ, so
FL/FR and RL/RR faults are different cases.

``cases()``, ``run_case(case)`` and ``report_lines(res)`` are the study's hooks
(``runs.cases``, ``runs.run_case``, ``report.write_report``).
"""

from __future__ import annotations

import math

import numpy as np

from ..vehicle.layout import CORNERS
from ..vehicle.params import load_vehicle

DEG = 180.0 / math.pi
KINDS = ("stuck", "open", "inverter-open", "inverter-short", "reported", "silent")
MANOEUVRES = ("step-steer", "fishhook-45", "fishhook-55")
ONSET = 1.3                   # [s] fault onset: 0.3 s after both manoeuvres start steering (t_start 1.0 s)
SCHEME = "FF-PID-non"
# the kinds whose loss the controller infers (late): their oracle twin knows it at the onset
ORACLE_KINDS = tuple(k for k in KINDS if k != "reported")
SHORTFALL = 0.05              # the delivered roll moment this far short of the law's is "not met"
_FRONT = load_vehicle("pals").front
# [N m] the step steer's torque-limit sweep: from the front actuators' continuous
# rating to their peak (suv.toml)
LIMITS = (_FRONT.lss_torque_continuous, 190.0, 210.0, 230.0, 250.0, _FRONT.lss_torque_peak)


def _key(man: str, what: str) -> str:
    return f"fault/{man}/{what}"


def cases() -> list:
    """The fault table's cases (``runs.Case``, scheme 'fault': dispatched here)."""
    from .runs import Case
    out = []
    for man in MANOEUVRES:
        out.append(Case(_key(man, "passive"), "fault", man))
        out.append(Case(_key(man, "healthy"), "fault", man))
        for corner in CORNERS:
            for kind in KINDS:
                out.append(Case(_key(man, f"{corner}/{kind}"), "fault", man, (("corner", corner), ("kind", kind))))
                if kind in ORACLE_KINDS:
                    out.append(Case(_key(man, f"{corner}/{kind}/oracle"), "fault", man,
                                    (("corner", corner), ("kind", kind), ("oracle", "onset"))))
                if kind == "stuck":
                    out.append(Case(_key(man, f"{corner}/{kind}/evidence"), "fault", man,
                                    (("corner", corner), ("kind", kind), ("oracle", "evidence"))))
    for lim in LIMITS:
        out.append(Case(_key("step-steer", f"limit/{lim:g}"), "fault", "step-steer", limit=lim))
    return out


def _manoeuvre(name: str):
    from ..scenarios.manoeuvres import StepSteer, make_fishhook
    return StepSteer() if name == "step-steer" else make_fishhook(float(name.split("-")[1]))


def _setup(corner: str | None, kind: str | None):
    """(plant ActuatorSetup, Actuator_Health report bits or 0) of a fault kind."""
    from ..vehicle.faults import HEALTHY, ActuatorFault, ActuatorSetup
    if corner is None:
        return HEALTHY, 0
    plant_kind = {"stuck": "stuck", "open": "open"}.get(kind, "inverter")
    fail_safe = {"inverter-open": {corner: "open-circuit"}, "inverter-short": {corner: "short-circuit"}}.get(kind, {})
    report = 0
    if kind == "reported":
        from palsctl.contract import contract
        report = contract().actuator_fault_bits["OVERCURRENT"]
    return ActuatorSetup((ActuatorFault(corner, plant_kind, ONSET),), fail_safe), report


class _Watched:
    """The daemon's control step (``BatchController``) as the plant drives it,
    noting when the first corner was lost; for a silent corner the measured
    torque the controller sees is frozen at its onset value. After a loss it
    notes, per cycle, the roll moment [N m] the law asked for, the one the
    corners gave (the healthy ones' gated commands, the lost one's measured
    torque: ``control.allocation.body_loads``) and whether a healthy corner had
    room left in the roll direction.

    ``oracle`` (a study device, not shipped): "onset", the corner is known
    lost at the onset, with its true torque (the measurement never frozen) --
    the best the re-allocation can do, whatever the corner health's detection
    time; "evidence", lost at the first frame its measured torque lies beyond
    the bound (``safety.DISAGREE_NM``) -- the best any detector reading the
    measured torque can do (a stuck corner gives what it is commanded until
    the command leaves its torque)."""

    def __init__(self, controller, corner: str | None, silent: bool, oracle: str | None = None):
        self.c = controller
        self.corner = None if corner is None else CORNERS.index(corner)
        self.field = f"meas_torque_{corner.lower()}" if silent and not oracle else None
        self.oracle = oracle
        self.frozen = None
        self.lost_at = None
        self.lost = {}
        self.lost_torque = {}   # corner -> its measured torque [N m] when it was lost
        self.off_at = None      # when the faulted corner's measured torque first lay beyond the bound [s]
        self.derated = {}       # corner -> (time [s], the limit [N m]) it was first derated to
        self.roll = []          # (t, law's roll moment, delivered roll moment, a healthy corner had room)

    def update(self, m, t):
        if self.field is not None and t >= ONSET:
            if self.frozen is None:
                self.frozen = getattr(m, self.field)
            m = m._replace(**{self.field: self.frozen})
        step = self.c.step
        mon = step.supervisor.corners
        if self.oracle and t >= ONSET and self.corner not in mon.lost and (
                self.oracle == "onset" or mon.disagreeing(self.corner)):
            mon.lose(self.corner, f"known at the {self.oracle} (oracle)")
        q = self.c.update(m, t)
        lost = step.supervisor.corners.lost
        for i, lim in step.supervisor.corners.derated.items():
            self.derated.setdefault(i, (t, lim))
        if self.off_at is None and self.corner is not None and t >= ONSET \
                and step.supervisor.corners.disagreeing(self.corner):
            self.off_at = t
        if lost and self.lost_at is None:
            self.lost_at, self.lost = t, dict(lost)
            self.lost_torque = {i: getattr(m, f"meas_torque_{CORNERS[i].lower()}") for i in lost}
        if lost and step.output is not None:
            self._note_roll(t, m, step, lost)
        return q

    def _note_roll(self, t, m, step, lost) -> None:
        from palsctl.control.allocation import body_loads
        heights = (m.height_fl, m.height_fr, m.height_rl, m.height_rr)
        meas = (m.meas_torque_fl, m.meas_torque_fr, m.meas_torque_rl, m.meas_torque_rr)
        gave = tuple(meas[i] if i in lost else step.torque[i] for i in range(4))
        want = body_loads(step.facts, heights, step.output.total)[1]
        got = body_loads(step.facts, heights, gave)[1]
        f = step.facts
        arm = (f.track_front, -f.track_front, f.track_rear, -f.track_rear)
        room = any(math.copysign(1.0, arm[i] * want) * step.torque[i] < step.limits.torque[i] - 0.5
                   for i in range(4) if i not in lost)
        self.roll.append((t, want, got, room))


def run_case(case) -> dict:
    """One run of the fault table: the figures ``report_lines`` needs."""
    from ..errors import DivergenceError
    from ..sim import simulate
    from ..vehicle.events import classify_result, indeterminate
    from . import actuator_audit
    from .runs import study_controller
    opts = dict(case.options)
    corner, kind, oracle = opts.get("corner"), opts.get("kind"), opts.get("oracle")
    passive = case.key.endswith("/passive")
    setup, report = _setup(corner, kind)
    watched = None
    if not passive:
        c = study_controller("FF_PID", limit=case.limit)
        if report:
            c.reports[corner] = (ONSET, report)
        watched = _Watched(c, corner, kind == "silent", oracle)
    out = {"case": case, "lost_at": None, "lost": {}, "saturated": None}
    try:
        r = simulate(load_vehicle("passive" if passive else "pals"), _manoeuvre(case.manoeuvre), watched,
                     seed=1, actuators=setup)
    except DivergenceError as exc:
        out.update({"diverged_at": exc.t, "rolled_over": False, "events": [], "roll": np.array([np.nan]),
                    "outcome": indeterminate(exc.t)})
        if watched is not None:
            out.update(lost_at=watched.lost_at, lost=watched.lost)
        return out
    out.update({"rolled_over": r.rolled_over, "events": [(e.kind, e.side, e.start, e.end) for e in r.events],
                "roll": r["roll"], "outcome": classify_result(r)})
    if not passive:
        out["actuator"] = actuator_audit.record(r)
    spin = out["outcome"].spin_out
    out["roll_before_spin"] = float(np.max(np.abs(r["roll"][r.t <= spin]), initial=0.0) * DEG) if spin else None
    if watched is not None:
        out.update(lost_at=watched.lost_at, lost=watched.lost, unmet=_unmet(watched.roll, spin),
                   lost_torque=watched.lost_torque, limit=c.step.limits.torque[watched.corner or 0],
                   off_at=watched.off_at, derated=watched.derated)
    if watched is not None and watched.lost_at is not None:
        # share of the time after the loss that every healthy corner was commanded at its limit
        cmd, lim = np.abs(r.corners("t_cmd")), c.step.limits.torque
        healthy = [i for i in range(4) if i not in watched.lost]
        after = r.t >= watched.lost_at
        at_limit = np.all([cmd[after, i] >= lim[i] - 0.5 for i in healthy], axis=0)
        out["saturated"] = float(np.mean(at_limit)) if at_limit.size else None
    return out


def _unmet(roll: list, spin: float | None) -> dict | None:
    """Of the cycles after the loss (up to the spin-out, if any): the share
    where the corners gave the law's roll moment short by more than
    ``SHORTFALL``, and the share where that was so while a healthy corner had
    room left in the roll direction (control, not physics, the limit); the
    largest shortfall [N m]."""
    rows = [(want, got, room) for t, want, got, room in roll if spin is None or t <= spin]
    if not rows:
        return None
    short = [abs(want) - got * math.copysign(1.0, want) for want, got, _ in rows]
    unmet = [s > SHORTFALL * abs(w) and s > 1.0 for s, (w, _, _) in zip(short, rows)]
    return {"unmet": sum(unmet) / len(rows),
            "unused": sum(u and room for u, (_, _, room) in zip(unmet, rows)) / len(rows),
            "largest": max(short)}


def _row(r: dict) -> dict:
    from .runs import fishhook_run
    return fishhook_run(r)


def _lift(row) -> str:
    lifts = row["lifts"] + row["tip_ups"]
    return "none" if not lifts else f"{sum(b - a for a, b in lifts):.2f} s"


def _facts():
    from palsctl.control.feedforward import default_calibration_path, load_calibration
    return load_calibration(default_calibration_path(), "pals-suv").facts


def _capacity(f, corner: int, stuck: float, lim: float) -> float:
    """[N m] the roll moment the three corners beside ``corner`` give at
    ``lim`` each, through beta at design height, less ``stuck`` [N m] of the
    lost corner's torque against them."""
    arm = (f.track_front, f.track_front, f.track_rear, f.track_rear)
    return f.beta(0.0) * (lim * sum(arm[i] / 2.0 for i in range(4) if i != corner) - abs(stuck) * arm[corner] / 2.0)


def report_lines(res: dict) -> list[str]:
    """The report's section: the fault tables, why each case worse than the
    passive car is so (in numbers), and the torque-limit sweep."""
    from .report import outcome
    if _key("step-steer", "passive") not in res:
        return []
    L = ["", "## One failed actuator (issue 18): every corner x fault kind", "",
         f"{SCHEME} (the shipped mode: the daemon's control step with its corner health and re-allocation, "
         "`palsctl.safety.CornerMonitor`, `palsctl.control.allocation`), fault onset "
         f"{ONSET:g} s (0.3 s into the steering). Kinds: `stuck` (the inverter holds its onset torque), `open` "
         "(open circuit), `inverter-open` / `inverter-short` (the inverter faulted into that fail-safe), all "
         "unreported; `reported` (OVERCURRENT on Actuator_Health, default fail-safe); `silent` (no commands "
         "reach it, its measured torque frozen). 'lost at': when the controller took the corner out (never: "
         "it ran the four-corner law throughout), and any corner it derated (kept in at what it gave: an active "
         "short circuit's braking torque in the command's direction looks so until it turns). Wheel lift: "
         "total time with two wheels or a tip-up off the ground. 'vs passive': roll peak minus the passive car's. 'before spin-out': the roll peak up to the "
         "spin-out, if the car spun. 'oracle': the same fault known to the allocator at its onset with the "
         "corner's true torque (a study device, not shipped: the best the re-allocation does whatever the "
         "detection time). 'unmet / room': the share of the cycles after the loss (up to the spin-out) the "
         f"corners gave the law's roll moment more than {100 * SHORTFALL:g} % short, and of those with a healthy "
         "corner's room left in the roll direction (the allocation's choice, not the limits). A stuck corner's "
         "reason also gives its 'first evidence' oracle: lost at the first frame its measured torque lies beyond "
         "the corner health's bound."]
    f = _facts()
    for man in MANOEUVRES:
        p = _row(res[_key(man, "passive")])
        pp = res[_key(man, "passive")]
        L += ["", f"### {man}", "", "| case | roll peak [deg] | vs passive [deg] | before spin-out [deg] | "
              "oracle [deg] | unmet / room [%] | wheel lift | outcome | lost at [s] (why) |",
              "|---|---|---|---|---|---|---|---|---|"]
        worse, diverged = [], []
        for what in ["passive", "healthy"] + [f"{c}/{k}" for c in CORNERS for k in KINDS]:
            r = res[_key(man, what)]
            row = _row(r)
            lost = ("-" if what == "passive" else "never" if r.get("lost_at") is None else
                    f"{r['lost_at']:.2f} (" + "; ".join(f"{CORNERS[i]} {why}" for i, why in r["lost"].items()) + ")")
            lost += "".join(f"; {CORNERS[i]} derated to {lim:.0f} N m at {t:.2f} s"
                            for i, (t, lim) in r.get("derated", {}).items())
            d = row["roll_peak"] - p["roll_peak"]
            o = res.get(_key(man, f"{what}/oracle"))
            ev = res.get(_key(man, f"{what}/evidence"))
            um = r.get("unmet")
            if what not in ("passive", "healthy") and r.get("diverged_at") is not None:
                diverged.append(what)
            elif what not in ("passive", "healthy") and d > 0.0:
                worse.append((what, d, r, o, ev))
            pre = f"{r['roll_before_spin']:.2f}" if r.get("roll_before_spin") is not None else "-"
            L.append(f"| {what} | {row['roll_peak']:.2f} | {d:+.2f} | {pre} | "
                     f"{_row(o)['roll_peak']:.2f} | " if o is not None else
                     f"| {what} | {row['roll_peak']:.2f} | {d:+.2f} | {pre} | - | ")
            L[-1] += (f"{100 * um['unmet']:.0f} / {100 * um['unused']:.0f} | " if um else "- | ") + \
                f"{_lift(row)} | {outcome(row)} | {lost} |"
        L += ["", f"Worse than passive: {len(worse)} of {len(CORNERS) * len(KINDS)}" + ("." if not worse else ":"), ""]
        L += [f"* {_why(f, what, d, r, o, ev, pp)}" for what, d, r, o, ev in worse]
        if diverged:
            L += ["", f"The plant diverged in {len(diverged)} ({', '.join(diverged)}): no figure to judge."]
    L += _limit_lines(res)
    return L


def _evidence(ev: dict, p_peak: float, r: dict) -> str:
    """The first-evidence oracle's verdict on a detection-limited case."""
    peak = _row(ev)["roll_peak"]
    out = f"; lost at the first evidence (oracle) {peak:.2f} deg"
    if peak > p_peak:
        return out + (", still above the passive car's: no detector reading the measured torque does better, "
                      "so this is the best achievable")
    return out + (f", the best a detector reading the measured torque can do: the "
                  f"{1000 * (r['lost_at'] - r['off_at']):.0f} ms the corner health takes after it "
                  "(the bound's time or impulse, against a healthy drive's transients) are the rest")


def _why(f, what: str, d: float, r: dict, o: dict | None, ev: dict | None, passive: dict) -> str:
    """Why one case is worse than the passive car, in numbers: a spinning car's
    roll, the detection time, or the three corners' roll-moment capacity."""
    p_peak = _row(passive)["roll_peak"]
    p_pre = passive.get("roll_before_spin") or p_peak
    out = f"{what} {d:+.2f} deg: "
    pre = r.get("roll_before_spin")
    if pre is not None and pre <= p_pre:
        return out + (f"a spinning car's roll: up to its spin-out at {r['outcome'].spin_out:.2f} s the roll peak was "
                      f"{pre:.2f} deg, the passive car's {p_pre:.2f} deg (up to its own"
                      + (f" at {passive['outcome'].spin_out:.2f} s)" if passive['outcome'].spin_out else ")")
                      + "; the peak comes later, with the car off its heading.")
    corner = CORNERS.index(what.split("/")[0])
    if o is not None and _row(o)["roll_peak"] <= p_peak:
        if r.get("lost_at") is None:
            return out + ("the detection: the corner was never taken out (its measured torque never lay beyond "
                          "the corner health's bound long enough); known at the onset (oracle) the same fault "
                          f"gives {_row(o)['roll_peak']:.2f} deg, below the passive car's.")
        off = (f"its measured torque first lay beyond the bound at {r['off_at']:.2f} s (before that it gave "
               "what it was commanded: no measurement tells it from a healthy one), "
               if r.get("off_at") is not None and r["off_at"] <= r["lost_at"] else "")
        return out + (f"the detection time: {off}lost at {r['lost_at']:.2f} s, {1000 * (r['lost_at'] - ONSET):.0f} ms "
                      f"after the onset; known at the onset (oracle) the same fault gives "
                      f"{_row(o)['roll_peak']:.2f} deg, below the passive car's"
                      + (_evidence(ev, p_peak, r) if ev is not None else "") + ".")
    lim = r["limit"]
    stuck = r["lost_torque"].get(corner, 0.0) if what.endswith("/stuck") else 0.0
    three, four = _capacity(f, corner, stuck, lim), _capacity(f, -1, 0.0, lim)
    roll = math.radians(p_peak)
    bars = (f.anti_roll_bar_front + f.anti_roll_bar_rear) * math.sin(roll)
    um = r.get("unmet") or {}
    return out + (("the oracle (the fault known at the onset) gives "
                   f"{_row(o)['roll_peak']:.2f} deg: the detection time is not the limit; " if o is not None else "")
                  + f"the corners gave the law's roll moment short in {100 * um.get('unmet', 0.0):.0f} % of the "
                  f"cycles after the loss, with a healthy corner's room left in {100 * um.get('unused', 0.0):.0f} %; "
                  f"the three corners at {lim:g} N m give {three:.0f} N m of roll moment through beta at design height"
                  + (f" (the stuck one's {abs(stuck):.0f} N m against them)" if stuck else "")
                  + f" against the {bars:.0f} N m the passive car's bars carry at its {p_peak:.2f} deg peak "
                  f"(four corners: {four:.0f} N m): {100 * (1 - three / bars):.0f} % short, physics.")


def _limit_lines(res: dict) -> list[str]:
    """The step steer's torque-limit sweep against the passive car."""
    p = _row(res[_key("step-steer", "passive")])
    peaks = {lim: _row(res[_key("step-steer", f"limit/{lim:g}")])["roll_peak"] for lim in LIMITS}
    enough = next((lim for lim in LIMITS if peaks[lim] <= p["roll_peak"]), None)
    # the torque per corner that rebuilds the passive car's bars at the passive car's roll peak
    f = _facts()
    roll = math.radians(p["roll_peak"])
    need = [f.anti_roll_bar_front * math.sin(roll) / f.track_front / f.beta(0.0),
            f.anti_roll_bar_rear * math.sin(roll) / f.track_rear / f.beta(0.0)]
    # the same roll moment from four equal corner torques (roll moment per corner torque: beta x track)
    even = (need[0] * f.track_front ** 2 + need[1] * f.track_rear ** 2) / (f.track_front ** 2 + f.track_rear ** 2)
    L = ["", "### What actuator the step steer needs", "",
         f"Healthy {SCHEME}, ISO step steer, roll peak by the controller's torque limit per corner (passive car: "
         f"{p['roll_peak']:.2f} deg):", "", "| limit [N m] | " + " | ".join(f"{lim:g}" for lim in LIMITS) + " |",
         "|---" * (len(LIMITS) + 1) + "|",
         "| roll peak [deg] | " + " | ".join(f"{peaks[lim]:.2f}" for lim in LIMITS) + " |", "",
         f"The bars the PALS car lacks carry, at the passive car's {p['roll_peak']:.2f} deg peak, what "
         f"{need[0]:.0f} N m per front and {need[1]:.0f} N m per rear corner give through beta at design height "
         "(bar roll stiffness x sin(roll) / track / beta), the same roll moment as "
         f"{even:.0f} N m at every corner: with less, the PALS car rolls more than the passive one once the "
         f"roll has built up, whatever the law. At the continuous {LIMITS[0]:g} N m it is "
         f"{100 * (1 - LIMITS[0] / even):.0f} % short. "
         + (f"Measured: the smallest limit of the sweep at least as good as passive is {enough:g} N m "
            f"({peaks[enough]:.2f} deg), i.e. an actuator rated for that continuously; the peak {LIMITS[-1]:g} N m gives "
            f"{peaks[LIMITS[-1]]:.2f} deg." if enough is not None else "Measured: no limit of the sweep is as good as passive.")]
    return L


def run_all(workers: int = 2, progress: bool = True) -> dict:
    """Only the fault table's cases, in ``workers`` processes (``python -m
    plant_sim.study.faults``: the section without the whole study)."""
    from concurrent.futures import ProcessPoolExecutor

    from ..scenarios.manoeuvres import calibrate_delta_ini
    calibrate_delta_ini("nominal")          # warm the cache (and numba) before forking
    todo = cases()
    with ProcessPoolExecutor(workers) as pool:
        out = {}
        for k, r in enumerate(pool.map(run_case, todo)):
            out[r["case"].key] = r
            if progress:
                print(f"\r{k + 1}/{len(todo)}", end="", flush=True)
    return out


if __name__ == "__main__":
    import sys
    import time
    t0 = time.perf_counter()
    res = run_all(int(sys.argv[1]) if len(sys.argv) > 1 else 2)
    print("\n".join(report_lines(res)))
    print(f"\n{len(res)} runs in {time.perf_counter() - t0:.0f} s wall")
