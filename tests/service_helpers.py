"""Start the real service as a subprocess on a free loopback UDP port."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time

from auvmission.service.tools.gcs import GroundStation


def free_udp_port() -> int:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


class ServiceProcess:
    def __init__(self, tmp_path, *extra, speedup: float = 1.0, port: int | None = None, store=None):
        self.port = port or free_udp_port()
        self.store = store or tmp_path / "mission.json"
        self.log = open(tmp_path / f"service-{self.port}-{time.monotonic_ns()}.log", "w")
        cmd = [sys.executable, "-m", "auvmission.service.cli", "--log-level", "info", "sitl",
               "--listen", f"127.0.0.1:{self.port}", "--store", str(self.store), "--speedup", str(speedup), *extra]
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        self.proc = subprocess.Popen(cmd, stdout=self.log, stderr=subprocess.STDOUT, env=env)
        self.address = f"127.0.0.1:{self.port}"

    def gcs(self, **kw) -> GroundStation:
        g = GroundStation(self.address, **kw)
        assert g.wait_heartbeat(20.0) is not None, "service did not come up"
        return g

    def kill(self) -> None:
        self.proc.send_signal(signal.SIGKILL)
        self.proc.wait(10)

    def stop(self) -> int:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                return self.proc.wait(15)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                return self.proc.wait(5)
        return self.proc.returncode

    def output(self) -> str:
        self.log.flush()
        return open(self.log.name).read()
