"""plant-sim fit --from: the compensation fit from recorded drives.

* From what a vehicle records (the default): the daemon's telemetry on the
  bench -- ride heights, measured torques, IMU and attitude -- with the plant's
  truth stripped from the recordings, against the fit on that truth.
* From the plant's truth (``--source truth``): agrees with the batch fit of the
  same runs, through the recorder's file format and the plant node's 50 Hz rate.
"""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from palsctl.telemetry.recorder import McapFile, read_messages
from palsctl.telemetry.schemas import schema_for, stamp
from palsctl.telemetry.zenoh_io import dumps, free_loopback_port
from plant_sim.bench.node import manoeuvre_doc
from plant_sim.errors import InputError
from plant_sim.scenarios.manoeuvres import ConstantDeceleration, SlowRampSteer
from plant_sim.sim import simulate
from plant_sim.study.fit import (TRUTH_KEYS, _controller, braking_point, compare_fits, cornering_samples,
                                 fit_compensation, fit_recordings)

PLANT_SIM = str(Path(sys.executable).with_name("plant-sim"))
TRUTH_EVERY = 10          # the node publishes truth every 20 ms; simulate() logs every 2 ms


def record(path, runs):
    """A recording of bench runs as the recorder writes them: plant/manoeuvre at
    each run's start, then its plant/truth samples."""
    f = McapFile(path, 32 * 1024)
    wall = 1_765_000_000_000_000_000
    for n, (man, r) in enumerate(runs):
        f.write("/pals/pals-suv/plant/manoeuvre", schema_for("plant/manoeuvre"),
                dumps(stamp("plant/manoeuvre", manoeuvre_doc(man), wall, n)).encode(), wall, wall)
        fz = r.corners("fz")
        for k in range(0, len(r.t), TRUTH_EVERY):
            wall += 20_000_000
            doc = {"t_ns": int(round(r.t[k] * 1e9)), "roll": r["roll"][k], "pitch": r["pitch"][k], "ax": r["ax"][k],
                   "ay": r["ay"][k], "vx": r["vx"][k], "yaw_rate": 0.0, "steer": r["steer"][k],
                   "fz": [float(x) for x in fz[k]], "torque_applied": [0.0] * 4}
            f.write("/pals/pals-suv/plant/truth", schema_for("plant/truth"),
                    dumps(stamp("plant/truth", doc, wall, k)).encode(), wall, wall)
    f.close()


@pytest.fixture(scope="module")
def drives(pals):
    corner = SlowRampSteer(ramp_time=60.0)       # shorter than ISO 4138's 400 s: the same run feeds both fits
    brakes = [ConstantDeceleration(decel=d) for d in (2.0, 4.0, 6.0)]
    return [(m, simulate(pals, m, controller=_controller(pals), sensors=False)) for m in (corner, *brakes)]


@pytest.mark.slow
def test_recorded_fit_matches_the_batch_fit(drives, tmp_path):
    (corner, rc), *brakes = drives
    ay, dfy = cornering_samples(rc.t, rc.corners("fz"), rc["ay"], corner.t_start)
    points = [braking_point(r.t, r.corners("fz"), r["ax"], m.t_brake, m.windows["braking"]) for m, r in brakes]
    batch = fit_compensation(ay, dfy, np.array([p[0] for p in points]), np.array([p[1] for p in points]))
    path = tmp_path / "bench.mcap"
    record(path, drives)
    rec = fit_recordings([path], source="truth")
    assert len(rec["runs"]) == 4
    diff = compare_fits(rec, batch)
    print("\nrecorded vs batch fit, relative model difference:",
          {a: {c: f"{100 * v:.2f} %" for c, v in d.items()} for a, d in diff.items()})
    assert max(max(d.values()) for d in diff.values()) < 0.05
    out = subprocess.run([PLANT_SIM, "fit", "--from", str(path), "--source", "truth"], capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0, out.stderr
    assert "largest difference" in out.stdout and "steady-state-cornering" in out.stdout


@pytest.mark.slow
def test_fit_from_a_recording_without_the_runs_says_what_it_found(drives, tmp_path):
    path = tmp_path / "brakes-only.mcap"
    record(path, drives[1:2])
    out = subprocess.run([PLANT_SIM, "fit", "--from", str(path), "--source", "truth"], capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 2
    assert out.stderr.strip() == ("plant-sim: error: fit --from needs a recorded steady-state-cornering run and at "
                                  "least two constant-deceleration runs with the plant's truth (plant/truth); "
                                  "found: constant-deceleration")


# --- from what a vehicle records: the daemon's telemetry on the bench ---------------

TOLERANCE = 0.05
"""Largest model difference [1] (RMS over the fitted range, relative: ``compare_fits``)
allowed between the fit on the telemetry target and the fit on the plant's true
tyre loads. Measured on this bench: 2.56 % (ay, FL; at most 0.11 % on ax) with this
test's 40 s ramp and 3, 6 m/s^2; 2.51 % with a 60 s ramp and 2, 4, 6 m/s^2. The target leaves out the unsprung masses' inertia and the tyre's
damping, splits each axle's lateral force by load (the tyres' real split is
not measured), and sees the sensors' noise, bias and DBC quantisation; 5 %
of the 8 m/s^2 load transfer (about 270 N) is 25 N m of feedforward at
beta = 11, which the PID closes. The coefficients one by one are not compared:
c2 and c3 trade off against each other within the same curve."""


def strip(src: Path, dst: Path, keys=TRUTH_KEYS) -> None:
    """Copy a recording without the topics ``pals/<vid>/<key>`` (what only a bench has)."""
    f = McapFile(dst, 32 * 1024)
    for topic, schema, log_time, data in read_messages(src):
        if not any(topic.endswith("/" + k) for k in keys):
            f.write(topic, schema, data, log_time, log_time)
    f.close()


@pytest.fixture(scope="module")
def bench_recordings(pals, tmp_path_factory):
    """The daemon on the in-process bench (virtual CAN bus, lockstep, PALS-PID with
    the shipped gains) driving a steady-state cornering ramp and two constant
    decelerations, each recorded by palsctl's recorder: the telemetry a vehicle
    records, and the plant's truth beside it."""
    from plant_sim.bench.run import _virtual

    out = tmp_path_factory.mktemp("bench")
    files = []
    for k, man in enumerate((SlowRampSteer(ramp_time=40.0), ConstantDeceleration(decel=3.0),
                             ConstantDeceleration(decel=6.0))):
        d = out / f"{k}-{man.name}"
        d.mkdir()
        _virtual(man, "PID", pals, d, None, free_loopback_port())
        files += sorted(d.glob("*.mcap"))
    return files


@pytest.mark.slow
def test_fit_from_the_daemons_telemetry_matches_the_truth_fit(bench_recordings, tmp_path):
    stripped = []
    for k, f in enumerate(bench_recordings):
        stripped.append(tmp_path / f"vehicle-{k}.mcap")
        strip(f, stripped[-1])
    topics = {t.split("/", 3)[-1] for f in stripped for t, *_ in read_messages(f)}
    assert {"telemetry/estimate", "telemetry/torque", "plant/manoeuvre"} <= topics
    assert not topics & set(TRUTH_KEYS)
    with pytest.raises(InputError, match="plant/truth"):
        fit_recordings(stripped, source="truth")          # nothing of the truth is left to fit
    rec = fit_recordings(stripped)
    truth = fit_recordings(bench_recordings, source="truth")
    diff = compare_fits(rec, truth)
    print("\ntelemetry vs truth fit, relative model difference:",
          {a: {c: f"{100 * v:.2f} %" for c, v in d.items()} for a, d in diff.items()})
    assert max(max(d.values()) for d in diff.values()) < TOLERANCE
    full = fit_recordings(bench_recordings)               # the same target, measured against the truth beside it
    assert compare_fits(full, full["truth_fit"]) == diff
    out = subprocess.run([PLANT_SIM, "fit", "--from", *map(str, stripped)], capture_output=True, text=True,
                         timeout=300)
    assert out.returncode == 0, out.stderr
    assert "target: tyre-load changes from the daemon's telemetry" in out.stdout
