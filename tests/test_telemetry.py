"""Telemetry: payloads follow their schemas; zenoh never slows the loop."""

import json
import math
import socket
import time

import jsonschema
import pytest
import zenoh

from palsctl.config import parse
from palsctl.runtime.daemon import Daemon
from palsctl.telemetry.schemas import SCHEMAS
from palsctl.telemetry.sink import QueueSink
from palsctl.telemetry.zenoh_io import _finite


class Capture(QueueSink):
    def __init__(self):
        super().__init__(100000)
        self.all = []

    def offer(self, key, payload):
        self.all.append((key, payload))
        super().offer(key, payload)


def test_every_payload_validates_against_its_schema():
    from test_daemon_node import step, DT  # noqa: F401 (same rig)
    import can
    from palsctl.bus.codec import BusCodec
    from palsctl.control.feedforward import default_calibration_path, load_calibration
    from palsctl.runtime.node import ControlNode
    from helpers import ScriptedPlant, measurements
    cfg = parse({"bus": {"channel": "schema"}, "control": {"mode": "FF_PID"}})
    a, b = can.Bus(interface="virtual", channel="schema"), can.Bus(interface="virtual", channel="schema")
    sink = Capture()
    node = ControlNode(cfg, BusCodec(), a, sink, load_calibration(default_calibration_path(), "pals-suv"))
    plant = ScriptedPlant(b)
    for k in range(400):
        if k == 300:
            plant.drop = {"IMU_Accel"}
        plant.send(measurements(roll=0.01))
        node.drain(k * DT)
        node.cycle(k * DT, DT)
    a.shutdown()
    b.shutdown()
    keys = {k for k, _ in sink.all}
    assert keys == set(SCHEMAS)
    for n, (key, payload) in enumerate(sink.all):
        jsonschema.validate(json.loads(json.dumps(_finite(dict(payload, seq=n)))), SCHEMAS[key])


def _port():
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    p = s.getsockname()[1]
    s.close()
    return p


def test_slow_and_many_subscribers_drop_instead_of_slowing_the_loop():
    """A subscriber that sleeps in its callback and 20 more subscribers: the loop
    completes every cycle it was asked for and the bounded queue drops instead
    (counters, not wall time)."""
    port = _port()
    cfg = parse({"bus": {"channel": "flood"}, "loop": {"freeze_gc": False},
                 "telemetry": {"listen": [f"tcp/127.0.0.1:{port}"], "queue_size": 4, "rate_hz": 500}})
    d = Daemon(cfg)
    conf = zenoh.Config()
    conf.insert_json5("mode", '"client"')
    conf.insert_json5("connect/endpoints", json.dumps([f"tcp/127.0.0.1:{port}"]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    session = zenoh.open(conf)
    got = []
    subs = [session.declare_subscriber("pals/**", lambda s: (got.append(1), time.sleep(0.02)))]
    subs += [session.declare_subscriber("pals/**", lambda s: None) for _ in range(20)]
    try:
        d.run(max_cycles=1500)
    finally:
        for s in subs:
            s.undeclare()
        session.close()
    node = d.node
    assert node.cycles >= 1500
    assert d.sink.dropped > 0
    assert d.sink.offered > 0 and got, "the subscribers did receive telemetry"
