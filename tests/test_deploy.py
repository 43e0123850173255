"""Deployment: the systemd unit (systemd-analyze verify / security), the sd_notify watchdog client, the Containerfile."""

from __future__ import annotations

import os
import re
import shutil
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from auvmission.service.watchdog import Watchdog

DEPLOY = Path(__file__).resolve().parent.parent / "deploy"
UNIT = DEPLOY / "auvmission.service"


def _analyze():
    tool = shutil.which("systemd-analyze") or ("/usr/bin/systemd-analyze" if os.path.exists("/usr/bin/systemd-analyze")
                                               else None)
    if tool is None:
        pytest.skip("systemd-analyze is not installed here (apt-get install systemd to run this check)")
    return tool


def _unit_copy(tmp_path) -> Path:
    """The unit with ExecStart pointing at an executable that exists here (verify checks the binary)."""
    text = UNIT.read_text()
    text = re.sub(r"^ExecStart=/opt/auvmission/bin/auvmission", f"ExecStart={sys.executable} -m auvmission.service.cli",
                  text, flags=re.M)
    p = tmp_path / "auvmission.service"
    p.write_text(text)
    return p


def test_unit_has_the_hardening_the_deployment_relies_on():
    d = {}
    for line in UNIT.read_text().splitlines():
        if "=" in line and not line.lstrip().startswith(("#", "[")):
            k, v = line.split("=", 1)
            d.setdefault(k.strip(), []).append(v.strip())
    one = {k: v[-1] for k, v in d.items()}
    assert one["DynamicUser"] == "yes" and one["ProtectSystem"] == "strict" and one["NoNewPrivileges"] == "yes"
    assert one["CapabilityBoundingSet"] == "" and one["StateDirectory"] == "auvmission"
    assert one["ReadWritePaths"] == "/var/log/auvmission"
    assert one["Restart"] == "on-failure" and int(one["StartLimitBurst"]) > 0 and one["StartLimitIntervalSec"]
    assert one["Type"] == "notify" and one["WatchdogSec"] and one["NotifyAccess"] == "main"
    assert one["LoadCredential"].startswith("signing.key:")


def test_systemd_analyze_verify(tmp_path):
    tool = _analyze()
    r = subprocess.run([tool, "verify", str(_unit_copy(tmp_path))], capture_output=True, text=True, timeout=60)
    if r.returncode != 0 and ("Failed to " in r.stderr and "bus" in r.stderr.lower()):
        pytest.skip(f"systemd-analyze cannot run here: {r.stderr.strip()[:200]}")
    assert r.returncode == 0, r.stderr
    assert "auvmission.service" not in r.stderr, r.stderr  # no warnings about the unit itself


def test_systemd_analyze_security_exposure(tmp_path):
    tool = _analyze()
    r = subprocess.run([tool, "security", "--offline=true", str(_unit_copy(tmp_path))], capture_output=True,
                       text=True, timeout=60)
    m = re.search(r"Overall exposure level for auvmission\.service: ([\d.]+)", r.stdout)
    if m is None:
        pytest.skip(f"systemd-analyze security --offline is not available here: {r.stderr.strip()[:200]}")
    assert float(m.group(1)) <= 2.0, r.stdout


# -- watchdog ------------------------------------------------------------------------------------------------

@pytest.fixture
def notify_socket(tmp_path):
    path = str(tmp_path / "notify")
    s = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    s.bind(path)
    s.settimeout(0.01)
    yield s, path
    s.close()


def _datagrams(s):
    out = []
    while True:
        try:
            out.append(s.recv(4096).decode())
        except (socket.timeout, BlockingIOError):
            return out


def test_watchdog_sends_ready_watchdog_stopping(notify_socket):
    s, path = notify_socket
    wd = Watchdog({"NOTIFY_SOCKET": path, "WATCHDOG_USEC": "2000000"})
    assert wd.enabled and wd.interval == 1.0
    assert wd.ready("link up")
    assert wd.ping()
    assert not wd.ping()  # rate-limited to half the watchdog period
    assert wd.status("AUTO item 3")
    assert wd.stopping()
    time.sleep(0.02)
    assert _datagrams(s) == ["READY=1\nSTATUS=link up", "WATCHDOG=1", "STATUS=AUTO item 3", "STOPPING=1"]
    wd.close()


def test_watchdog_abstract_socket_and_disabled_cases(notify_socket):
    name = f"auvmission-test-{os.getpid()}-{time.monotonic_ns()}"
    a = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    a.bind("\0" + name)
    a.settimeout(0.5)
    try:
        wd = Watchdog({"NOTIFY_SOCKET": "@" + name})
        assert wd.ready()
        assert a.recv(100) == b"READY=1"
        assert not wd.ping()  # no WatchdogSec: no pings
    finally:
        a.close()
    off = Watchdog({})
    assert not off.enabled and not off.ready() and not off.ping() and not off.stopping()
    s, path = notify_socket
    other = Watchdog({"NOTIFY_SOCKET": path, "WATCHDOG_USEC": "100000", "WATCHDOG_PID": str(os.getpid() + 1)})
    assert not other.ping()  # the watchdog is meant for another process


def test_a_stalled_control_loop_stops_notifying(notify_socket):
    s, path = notify_socket
    wd = Watchdog({"NOTIFY_SOCKET": path, "WATCHDOG_USEC": "100000"})  # WatchdogSec=100ms: ping every 50 ms
    stall = threading.Event()
    stop = threading.Event()
    times = []

    def control_loop():
        while not stop.is_set():
            if stall.is_set():
                time.sleep(0.6)  # stuck (e.g. a blocking call inside a tick): no ping
                continue
            wd.ping()
            time.sleep(0.01)  # one 100 Hz tick

    def listen(until):
        while time.monotonic() < until:
            for d in _datagrams(s):
                times.append((time.monotonic(), d))

    t = threading.Thread(target=control_loop, daemon=True)
    t.start()
    t0 = time.monotonic()
    listen(t0 + 0.5)
    healthy = [x for x in times if x[1] == "WATCHDOG=1"]
    assert len(healthy) >= 6  # ~ every 50 ms
    stall.set()
    time.sleep(0.02)  # a ping may be in flight
    _datagrams(s)
    times.clear()
    listen(time.monotonic() + 0.5)
    assert times == []  # systemd would see no WATCHDOG=1 for > WatchdogSec and restart the service
    stop.set()
    t.join(2)
    wd.close()


# -- container -----------------------------------------------------------------------------------------------

def test_containerfile_runs_serve_unprivileged_with_config_and_state_mounted():
    text = (DEPLOY / "Containerfile").read_text()
    assert re.search(r'^ENTRYPOINT \[.*"serve", "--config", "/etc/auvmission/config.toml"\]', text, re.M)
    assert re.search(r"^USER 10001", text, re.M) and 'VOLUME ["/var/lib/auvmission"]' in text
    assert "EXPOSE 14550/udp" in text


def test_container_builds_where_a_builder_is_available():
    for tool in ("podman", "docker"):
        exe = shutil.which(tool)
        if exe and subprocess.run([exe, "info"], capture_output=True, timeout=20).returncode == 0:
            break
    else:
        pytest.skip("no working podman/docker here (build by hand: podman build -f deploy/Containerfile .)")
    if not os.environ.get("AUVMISSION_BUILD_CONTAINER"):
        pytest.skip("set AUVMISSION_BUILD_CONTAINER=1 to build the image (minutes, network)")
    r = subprocess.run([exe, "build", "-f", str(DEPLOY / "Containerfile"), "-t", "auvmission-test",
                        str(DEPLOY.parent)], capture_output=True, text=True, timeout=1800)
    assert r.returncode == 0, r.stderr[-2000:]
