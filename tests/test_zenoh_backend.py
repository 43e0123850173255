"""Zenoh backends over real sessions on loopback (tcp/127.0.0.1, scouting off).

The simulator runs as a subprocess (a fresh interpreter: never fork after zenoh.open);
every session is closed explicitly; every test process exits within a few seconds."""

import math
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

zenoh = pytest.importorskip("zenoh")
pytest.importorskip("rosbags")

from auvmission.service.backend import ActuatorCommand  # noqa: E402
from auvmission.service.config import DEFAULTS  # noqa: E402
from auvmission.service.sitl import SitlBackend  # noqa: E402
from auvmission.service.zenoh import payloads as P  # noqa: E402
from auvmission.service.zenoh.actuator_backend import ZenohActuatorBackend  # noqa: E402
from auvmission.service.zenoh.keys import Keys  # noqa: E402
from auvmission.service.zenoh.session import open_session  # noqa: E402
from auvmission.service.zenoh.sim_process import ZenohSimBackend  # noqa: E402
from auvmission.vehicle_sim import Allocation, load_preset  # noqa: E402
from auvmission.vehicle_sim.navigation import NavModel  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
KEYS = Keys("fleet/auv1")


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def spawn_sim(tmp_path, port, lockstep=False, nav="ideal", extra=""):
    cfg = tmp_path / f"sim-{port}.toml"
    cfg.write_text(f'[zenoh]\nsim_listen = "tcp/127.0.0.1:{port}"\n{extra}\n')
    cmd = [sys.executable, "-m", "auvmission.service.cli", "--log-level", "warning", "vehicle-sim", "--zenoh",
           "--config", str(cfg), "--nav", nav] + (["--lockstep"] if lockstep else [])
    return subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)


def stop(p, sig=signal.SIGTERM):
    if p.poll() is None:
        p.send_signal(sig)
        try:
            p.wait(5)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait(5)
    return p.returncode


def wait_until(pred, timeout, step=0.005):
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        if pred():
            return time.monotonic() - t0
        time.sleep(step)
    return None


def commands(n, alloc, dt):
    for k in range(n):
        tau = np.array([25 + 5 * math.sin(k / 10), 0, 4 * math.cos(k / 7), 0, 3 * math.sin(k / 13),
                        2 * math.sin(k / 5)])
        r = alloc.allocate(tau)
        yield ActuatorCommand(r.tau, r.command, r.normalised, r.saturated, k, k * dt, 3)


@pytest.mark.parametrize("nav", ["ideal", "dvl-ins"])
def test_lockstep_two_processes_equal_in_process_bit_for_bit(tmp_path, nav):
    port = free_port()
    sim = spawn_sim(tmp_path, port, lockstep=True, nav=nav)
    s = DEFAULTS["sitl"]
    params = load_preset(DEFAULTS["vehicle"]["preset"])
    alloc = Allocation.from_params(params)
    ref = SitlBackend(params, s["integrator"], s["plant_step"], s["disturbance"], s["current"], s["start"],
                      nav=None if nav == "ideal" else NavModel(nav, 0))
    dt, n = 1.0 / DEFAULTS["control"]["rate_hz"], 300
    try:
        b = ZenohSimBackend({"connect": f"tcp/127.0.0.1:{port}"}, start_timeout=10.0)
        try:
            compared = 0
            for cmd in commands(n, alloc, dt):
                a, r = b.read(), ref.read()
                assert a.valid == r.valid
                if r.valid:
                    assert a.t == r.t and np.array_equal(a.eta, r.eta) and np.array_equal(a.nu, r.nu)
                    compared += 1
                b.apply(cmd), ref.apply(cmd)
                b.advance(dt), ref.advance(dt)
            a, r = b.read(), ref.read()
            assert np.array_equal(a.eta, r.eta) and a.t == r.t
            assert compared >= n - 2 and b.steps == n
            assert b.counters["rejected_total"] == 0 and b.counters["sim_rejected"] == 0
        finally:
            b.close()
    finally:
        assert stop(sim) == 0


def test_sim_killed_state_invalid_within_timeout_and_back_after_restart(tmp_path):
    port = free_port()
    sim = spawn_sim(tmp_path, port)
    params = load_preset("torpedo-2.3m")
    alloc = Allocation.from_params(params)
    b = ZenohActuatorBackend({"connect": f"tcp/127.0.0.1:{port}", "state_timeout": 0.5})
    try:
        assert wait_until(lambda: b.read().valid, 8.0) is not None, sim.stderr.read1(2000) if sim.poll() else ""
        b.apply(next(commands(1, alloc, 0.02)))
        # frozen simulator (SIGSTOP: the link and its liveliness token stay up): the stamp timeout trips
        sim.send_signal(signal.SIGSTOP)
        t_frozen = wait_until(lambda: not b.read().valid, 2.0)
        sim.send_signal(signal.SIGCONT)
        assert t_frozen is not None and 0.4 <= t_frozen <= 0.5 + 0.15, t_frozen
        assert "timeout" in b.invalid_reason
        assert wait_until(lambda: b.read().valid, 3.0) is not None
        # killed: its token alive/actuators goes (DELETE in ms on loopback), at the latest the timeout trips
        sim.send_signal(signal.SIGKILL)
        sim.wait(5)
        t_dead = wait_until(lambda: not b.read().valid, 2.0)
        assert t_dead is not None and t_dead <= 0.5 + 0.1, t_dead
        dead_reason = b.invalid_reason
        assert b.counters["stale"] == 2
        st = b.read()
        assert not st.valid and st.age > 0
        # restarted (same endpoint; the backend's peer reconnects every connect_retry_ms)
        sim = spawn_sim(tmp_path, port)
        t_back = wait_until(lambda: b.read().valid, 8.0)
        assert t_back is not None, b.counters
        assert b.read().t < 1.0 + t_back  # the restarted simulator's clock from 0 was accepted
        print(f"frozen -> invalid {t_frozen * 1e3:.0f} ms, killed -> invalid {t_dead * 1e3:.0f} ms "
              f"({dead_reason}), restart -> valid {t_back:.2f} s")
    finally:
        b.close()
        stop(sim)


def test_malformed_nav_state_rejected_counted_state_unaffected():
    port = free_port()
    src = open_session({"listen": f"tcp/127.0.0.1:{port}", "connect": ""})
    objs = []
    b = None
    try:
        objs.append(src.liveliness().declare_token(KEYS.alive("actuators")))
        pub = src.declare_publisher(KEYS.nav_state, congestion_control=zenoh.CongestionControl.BLOCK)
        objs.append(pub)
        b = ZenohActuatorBackend({"connect": f"tcp/127.0.0.1:{port}"})
        eta = [1.0, 2.0, 3.0, 0.0, 0.1, 0.2]
        good = P.encode_nav_state(1, 100.0, eta, [0.5, 0, 0, 0, 0, 0])
        assert wait_until(lambda: pub.put(good) or b.read().valid, 5.0, 0.02) is not None
        ref = b.read()
        acc0 = b.counters["accepted"]
        bad = [good[:-8], good + b"\0" * 8, good[:4] + b"\x07\x00" + good[6:],
               P.encode_nav_state(2, 100.01, [math.nan] + eta[1:], [0] * 6),
               P.encode_nav_state(3, 50.0, [9.0] * 3 + [0] * 3, [0] * 6)]  # an old stamp
        for x in bad:
            pub.put(x)
        rng = np.random.default_rng(1)
        flood = 2000
        for _ in range(flood):
            pub.put(rng.bytes(124))
        assert wait_until(lambda: b.counters["received"] >= b.counters["accepted"] + len(bad) + flood, 3.0)
        c = b.counters
        assert c["accepted"] - acc0 <= 1  # none of the bad ones; at most the good sample's last copy, in flight
        r = c["rejected"]
        assert r["size"] >= 2 and r["version"] >= 1 and r["nan"] >= 1 and r["old"] == 1
        assert c["rejected_total"] == len(bad) + flood
        st = b.read()
        assert st.valid and np.array_equal(st.eta, ref.eta) and st.t == ref.t
        # the next good sample goes through
        pub.put(P.encode_nav_state(4, 100.05, [5.0] + eta[1:], [0] * 6))
        assert wait_until(lambda: b.read().eta[0] == 5.0, 2.0) is not None
    finally:
        if b is not None:
            b.close()
        for o in objs:
            o.undeclare()
        src.close()


def _start_router(tmp_path, port):
    users = tmp_path / "users.txt"
    users.write_text("mission:mission-pw\nactuators:actuators-pw\nrogue:rogue-pw\n")
    cmd = [sys.executable, "-m", "auvmission.service.zenoh.router", "--config",
           str(ROOT / "deploy" / "zenoh" / "vehicle-router.json5"),
           "--set", f'listen/endpoints=["tcp/127.0.0.1:{port}"]',
           "--set", f'transport/auth/usrpwd/dictionary_file="{users}"',
           "--set", "transport/link/tls={}"]  # no certificates in the test: loopback TCP only
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    line = p.stdout.readline()
    if line.strip() != "ready":
        stop(p)
        pytest.skip(f"the zenoh Python package cannot run the router with the ACL config: {p.stderr.read()[:300]}")
    return p


def test_router_acl_rogue_cannot_put_actuator_cmd(tmp_path):
    """A real router process (no zenohd here: a Python session in router mode with the shipped
    vehicle-router.json5); every process is a client with a usrpwd identity."""
    port = free_port()
    router = _start_router(tmp_path, port)
    sessions, objs = [], []

    def client(user, pw):
        s = open_session({"mode": "client", "connect": f"tcp/127.0.0.1:{port}", "user": user, "password": pw})
        sessions.append(s)
        return s

    try:
        drv, rogue, spy = client("actuators", "actuators-pw"), client("rogue", "rogue-pw"), client("rogue", "rogue-pw")
        got, spied = [], []
        objs.append(drv.declare_subscriber(KEYS.actuator_cmd, lambda s: got.append(P.decode_actuator_cmd(s.payload.to_bytes()).step)))
        objs.append(spy.declare_subscriber(KEYS.actuator_cmd, lambda s: spied.append(1)))
        objs.append(drv.liveliness().declare_token(KEYS.alive("actuators")))
        mission = ZenohActuatorBackend({"mode": "client", "connect": f"tcp/127.0.0.1:{port}", "user": "mission",
                                        "password": "mission-pw"})
        sessions.append(mission)
        # the mission service sees the driver's token through the router
        assert wait_until(lambda: mission.actuators_alive, 3.0) is not None
        rpub = rogue.declare_publisher(KEYS.actuator_cmd)
        objs.append(rpub)
        params = load_preset("torpedo-2.3m")
        cmds = list(commands(20, Allocation.from_params(params), 0.02))
        for c in cmds:
            mission.apply(c)
            rpub.put(P.encode_actuator_cmd(10_000 + c.step, c.t, [0] * 6, [1.0] * 4, [0] * 4))
            time.sleep(0.005)
        assert wait_until(lambda: len(got) >= 20, 2.0) is not None
        time.sleep(0.2)
        assert got == list(range(20))  # only the mission service's commands reached the driver
        assert spied == []  # and no other identity may subscribe to them
        for user, pw in (("mission", "wrong"), ("", "")):
            with pytest.raises(zenoh.ZError):
                client(user, pw)
    finally:
        for o in objs:
            o.undeclare()
        for s in reversed(sessions):
            s.close()
        stop(router)


def test_telemetry_decoded_by_a_separate_subscriber_at_the_configured_rates():
    import json

    from auvmission.service.zenoh.telemetry import TelemetryPublisher, TelemetrySnapshot

    port = free_port()
    a = open_session({"listen": f"tcp/127.0.0.1:{port}", "connect": ""})
    bsess = open_session({"connect": f"tcp/127.0.0.1:{port}"})
    ts = P.typestore()
    got: dict = {}
    types = {"odom": "nav_msgs/msg/Odometry", "wrench": "geometry_msgs/msg/WrenchStamped",
             "controller": P.CONTROLLER_STATE_TYPE, "mission": P.MISSION_STATE_TYPE}

    def on(s):
        name = str(s.key_expr).rsplit("/", 1)[1]
        assert str(s.encoding) == f"application/cdr;{types[name]}"
        got.setdefault(name, []).append(ts.deserialize_cdr(s.payload.to_bytes(), types[name]))

    sub = bsess.declare_subscriber(KEYS.telemetry, on)
    rates = {"odom": 10.0, "wrench": 5.0, "controller": 2.0, "mission": 1.0}
    tel = TelemetryPublisher(a, {"telemetry": rates})
    try:
        time.sleep(0.3)
        dt, n = 0.02, 150  # 3 s of vehicle time
        for k in range(n):
            tel.publish(TelemetrySnapshot(t=k * dt, eta=np.array([k * 0.01, 0, 1, 0, 0, 0.5]), nu=np.ones(6),
                                          tau=np.full(6, float(k)), step=k, mode=3, d_e=0.1, text=f"tick {k}"))
            time.sleep(0.001)
        assert wait_until(lambda: sum(map(len, got.values())) >= sum(int(3 * r) for r in rates.values()), 2.0)
        for name, hz in rates.items():
            assert len(got[name]) == int(3 * hz), (name, len(got[name]))
        stamps = [m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 for m in got["odom"]]
        assert np.allclose(np.diff(stamps), 0.1)
        assert got["odom"][0].header.frame_id == "fleet/auv1/ned"
        assert got["controller"][-1].step == 125 and got["wrench"][1].wrench.force.x == 10.0
        # the state queryable, answered from the loop (publish / poll)
        replies = bsess.get(KEYS.state_query, timeout=2.0)
        deadline = time.monotonic() + 2.0
        body = None
        while body is None and time.monotonic() < deadline:
            tel.poll()
            r = replies.try_recv()
            if r is not None and r.ok is not None:
                body = json.loads(r.ok.payload.to_bytes())
            time.sleep(0.01)
        assert body is not None and body["state"]["step"] == n - 1
    finally:
        tel.close()
        sub.undeclare()
        bsess.close()
        a.close()
