"""Start-up to READY=1 of `palsctl run` (prints figures; asserts nothing).

  .venv/bin/python benchmarks/startup_ready.py [--palsctl PATH] [--starts 5]

Starts the daemon (FF_PID, Kalman source, telemetry off, python-can's virtual
bus: no frames needed to be READY) with ``NOTIFY_SOCKET`` pointing at a
datagram socket of ours, as systemd's Type=notify does, and times each start
from the process's spawn to its READY=1; then stops it (SIGTERM). Give
``--palsctl`` of a daemon-only install (``make install-daemon``) to time the
ECU's venv."""

from __future__ import annotations

import argparse
import os
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--palsctl", default=str(Path(sys.executable).with_name("palsctl")))
    ap.add_argument("--starts", type=int, default=5)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        cfg = d / "c.toml"
        cfg.write_text('[bus]\ninterface = "virtual"\nchannel = "ready"\n[telemetry]\nenabled = false\n'
                       '[control]\nmode = "FF_PID"\naccel_source = "kalman"\n')
        took = []
        for k in range(args.starts):
            path = str(d / f"notify{k}")
            with socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM) as sock:
                sock.bind(path)
                sock.settimeout(60.0)
                t0 = time.monotonic()
                p = subprocess.Popen([args.palsctl, "run", "--config", str(cfg)],
                                     env=dict(os.environ, NOTIFY_SOCKET=path), stderr=subprocess.DEVNULL)
                try:
                    while "READY=1" not in sock.recv(4096).decode():
                        pass
                    took.append(time.monotonic() - t0)
                finally:
                    p.terminate()
                    p.wait(timeout=30)
    took.sort()
    print(f"{args.palsctl}: start-up to READY=1 over {len(took)} starts: median {took[len(took) // 2]:.2f} s, "
          f"{took[0]:.2f}-{took[-1]:.2f} s; load average {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
