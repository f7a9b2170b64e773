"""Configuration: bad values exit 2 naming the field; the example passes."""

from pathlib import Path

import pytest

from helpers import one_line
from palsctl.config import load, parse
from palsctl.errors import ConfigError

ROOT = Path(__file__).resolve().parent.parent


# A file palsctl cannot run -> the one line naming the problem (after "palsctl: error: ").
BAD = {
    "negative gain": ("[gains]\npid_roll = [-500.0, 5000.0, 4.0]\n", "gains.pid_roll.kp: -500.0 outside"),
    "torque beyond the actuator": ("[limits]\ntorque_nm = [300.0, 166.0, 165.0, 165.0]\n",
                                   "limits.torque_nm[0]: 300.0 outside [0.0, 273.0]"),
    "unknown mode": ("[control]\nmode = \"SPORT\"\n", "control.mode: 'SPORT' not one of OFF, PID, FF_PID, FF_SS_PID"),
    "feedforward without calibration": ("[control]\nmode = \"FF_PID\"\ncalibration = \"/nonexistent/cal.json\"\n",
                                        "control.calibration: mode FF_PID needs a valid calibration"),
    "loop rate": ("[loop]\nrate_hz = 5000\n", "loop.rate_hz: 5000 outside [50.0, 2000.0]"),
    "loop clock": ("[loop]\nclock = \"sundial\"\n", "loop.clock: 'sundial' not one of timer, frame"),
    "bus interface": ("[bus]\ninterface = \"pcan\"\n", "bus.interface: 'pcan' not one of socketcan"),
    "ramp time": ("[safety]\nramp_time_s = 0.5\n", "safety.ramp_time_s: 0.5 outside"),
    "unknown section": ("[loopp]\nrate_hz = 500\n", "unknown section(s): loopp"),
    "unknown field": ("[loop]\nrate = 500\n", "[loop] unknown field(s): rate"),
    "trigger not a PLANT message": ("[loop]\ntrigger = \"Rocker_Torque_Cmd\"\n",
                                    "loop.trigger: 'Rocker_Torque_Cmd' not one of IMU_Accel"),
    "unknown trigger message": ("[loop]\nclock = \"frame\"\ntrigger = \"Wheel_Speed\"\n",
                                "loop.trigger: 'Wheel_Speed' not one of IMU_Accel, "),
    "listen not an endpoint": ("[telemetry]\nlisten = [\"127.0.0.1\"]\n",
                               "telemetry.listen: '127.0.0.1' is not a zenoh endpoint"),
    "listen endpoint syntax": ("[telemetry]\nlisten = [\"127.0.0.1:7447\"]\n",
                               "telemetry.listen: '127.0.0.1:7447' is not a zenoh endpoint"),
    "listen port range": ("[telemetry]\nlisten = [\"tcp/127.0.0.1:70000\"]\n",
                          "telemetry.listen: 'tcp/127.0.0.1:70000': port 70000 outside [0, 65535]"),
    "zenoh config file missing": ("[telemetry]\nzenoh_config = \"/nonexistent/zenoh.json5\"\n",
                                  "telemetry.zenoh_config: /nonexistent/zenoh.json5: no such file"),
    "zenoh config names a missing TLS file": ("[telemetry]\nzenoh_config = \"{root}/systemd/zenoh-production.json5\"\n",
                                              "telemetry.zenoh_config: {root}/systemd/zenoh-production.json5: "
                                              "transport.link.tls.root_ca_certificate names "),
    "not TOML": ("[loop\n", "{path}: "),
}


@pytest.mark.parametrize("command", ["check-config", "run"])
@pytest.mark.parametrize("name", BAD)
def test_a_bad_config_is_one_line_naming_the_field_and_exit_2(name, command, tmp_path, palsctl_cli):
    """check-config refuses what run refuses, with the same one line (in process,
    through the CLI's entry point; test_daemon_process runs the console script)."""
    text, message = BAD[name]
    path = tmp_path / "palsctl.toml"
    bus = "" if "[bus]" in text else '[bus]\nchannel = "cfgerr"\n'       # run: never on another test's bus
    path.write_text(bus + text.format(root=ROOT))
    args = ("check-config", path) if command == "check-config" else ("run", "--config", path, "--cycles", 1)
    out = palsctl_cli(*args)
    assert out.returncode == 2, out.stdout + out.stderr
    assert one_line(out).startswith("palsctl: error: " + message.format(root=ROOT, path=path)), out.stderr


def test_example_config_is_valid(palsctl_cli):
    out = palsctl_cli("check-config", ROOT / "systemd" / "palsctl.toml")
    assert out.returncode == 0, out.stderr
    assert "mode FF_PID, calibration loaded" in out.stdout


def test_defaults_are_a_bench():
    c = parse({})
    assert (c.bus.interface, c.loop.rate_hz, c.control.mode) == ("virtual", 500.0, "PID")
    assert c.telemetry.multicast_scouting is False
    assert all(ep.startswith("tcp/127.0.0.1:") for ep in c.telemetry.listen)
    with pytest.raises(ConfigError, match="no such configuration file"):
        load("/nonexistent.toml")


def test_the_shipped_config_is_the_default():
    """One source of the limits, gains, safety thresholds and acceleration source:
    the defaults in palsctl.config (what the batch study runs) are what
    systemd/palsctl.toml ships. Only the mode differs (PID on a bench, FF_PID on
    the vehicle; a study names its mode)."""
    import dataclasses
    shipped, default = load(ROOT / "systemd" / "palsctl.toml"), parse({})
    for section in ("limits", "safety", "gains"):
        assert getattr(shipped, section) == getattr(default, section), section
    assert dataclasses.replace(shipped.control, mode="PID") == default.control


def test_batch_controller_runs_the_shipped_defaults():
    from palsctl.runtime.batch import BatchController
    b = BatchController(mode="FF_PID")
    assert b.step.limits.torque == tuple(load(ROOT / "systemd" / "palsctl.toml").limits.torque_nm)
    assert b.mode == "FF_PID" and "FF_PID" in b.step.laws


