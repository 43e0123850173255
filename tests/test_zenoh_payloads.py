"""Zenoh payloads: struct-packed hot-path messages equal rosbags' CDR, round trips, validation
on receipt (size, header, version, NaN, range, old / stale / future stamps), configuration,
key space, telemetry encoders. No sessions here (tests/test_zenoh_backend.py has them)."""

import math
import struct

import numpy as np
import pytest

from auvmission.service.zenoh import payloads as P
from auvmission.service.zenoh.actuator_backend import NavStateReceiver
from auvmission.service.zenoh.config import ZENOH_DEFAULTS, merged, validate
from auvmission.service.zenoh.keys import Keys

rosbags = pytest.importorskip("rosbags")


def _rng_states(n=20, seed=3):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        eta = rng.uniform(-100, 100, 6)
        eta[3], eta[4], eta[5] = rng.uniform(-math.pi, math.pi), rng.uniform(-1.5, 1.5), rng.uniform(-math.pi, math.pi)
        yield int(rng.integers(0, 2**63)), float(rng.uniform(0, 1e5)), eta, rng.normal(size=6)


def _ros(type_name, **fields):
    ts = P.typestore()
    return bytes(ts.serialize_cdr(ts.types[type_name](**fields), type_name))


def test_nav_state_equals_rosbags_and_round_trips():
    for step, stamp, eta, nu in _rng_states():
        b = P.encode_nav_state(step, stamp, eta, nu, True, 1, 1)
        assert len(b) == 124 and b[:4] == P.CDR_LE_HEADER
        assert b == _ros(P.NAV_STATE_TYPE, version=1, valid=1, source=1, flags=1, step=step, stamp=stamp,
                         eta=np.asarray(eta), nu=np.asarray(nu))
        m = P.decode_nav_state(b)
        assert (m.step, m.stamp, m.valid, m.source, m.flags) == (step, stamp, True, 1, 1)
        assert m.eta == tuple(eta) and m.nu == tuple(nu)  # float64: exact
        d = P.typestore().deserialize_cdr(b, P.NAV_STATE_TYPE)
        assert d.step == step and np.array_equal(d.eta, eta)


def test_actuator_cmd_equals_rosbags_and_round_trips():
    rng = np.random.default_rng(5)
    for n in (0, 3, 4, 8):
        norm = rng.uniform(-1, 1, n)
        cmd = rng.normal(size=n) * 100
        tau = rng.normal(size=6)
        sat = [bool(i % 2) for i in range(n)]
        b = P.encode_actuator_cmd(42, 1.25, tau, norm, cmd, mode=3, saturated=sat, dt=0.02)
        assert len(b) == 212
        pad = np.zeros(8)
        want = _ros(P.ACTUATOR_CMD_TYPE, version=1, mode=3, n_actuators=n, saturated=sum(1 << i for i in range(n) if sat[i]),
                    step=42, stamp=1.25, dt=0.02, tau=tau, normalised=np.r_[norm, pad[n:]], command=np.r_[cmd, pad[n:]])
        assert b == want
        m = P.decode_actuator_cmd(b)
        assert m.normalised == tuple(norm) and m.command == tuple(cmd) and m.tau == tuple(tau)
        assert (m.step, m.stamp, m.dt, m.mode) == (42, 1.25, 0.02, 3)


def test_sim_clock_equals_rosbags_and_round_trips():
    b = P.encode_sim_clock(7, 0.14, 0.02, True, True, 6, 2)
    assert len(b) == 44
    assert b == _ros(P.SIM_CLOCK_TYPE, version=1, lockstep=1, nav=1, rejected=2, step=7, time=0.14, dt=0.02, nav_step=6)
    m = P.decode_sim_clock(b)
    assert (m.step, m.time, m.dt, m.lockstep, m.nav, m.nav_step, m.rejected) == (7, 0.14, 0.02, True, True, 6, 2)


def test_rihs01_hashes_exist():
    for t in P.HOT_PATH_TYPES:
        assert P.schema_hash(t).startswith("RIHS01_")


GOOD = P.encode_nav_state(1, 1.0, [0, 0, 1, 0, 0, 0], [1, 0, 0, 0, 0, 0])


@pytest.mark.parametrize("data, reason", [
    (GOOD[:-1], "size"), (GOOD + b"\0", "size"), (b"", "size"),
    (b"\x00\x00\x00\x00" + GOOD[4:], "header"),  # big-endian CDR
    (GOOD[:4] + struct.pack("<H", 2) + GOOD[6:], "version"),
    (P.encode_nav_state(1, math.nan, [0] * 6, [0] * 6), "nan"),
    (P.encode_nav_state(1, 1.0, [0, 0, math.inf, 0, 0, 0], [0] * 6), "nan"),
    (P.encode_nav_state(1, 1.0, [0] * 6, [0, 0, 0, 0, math.nan, 0]), "nan"),
    (P.encode_nav_state(1, 1.0, [0, 0, 0, 0, 2.0, 0], [0] * 6), "range"),
    (P.encode_nav_state(1, 1.0, [0, 0, 0, 4.0, 0, 0], [0] * 6), "range"),
])
def test_malformed_nav_state_rejected_with_reason(data, reason):
    with pytest.raises(P.PayloadError) as e:
        P.decode_nav_state(data)
    assert e.value.reason == reason


def test_malformed_actuator_cmd_rejected():
    ok = P.encode_actuator_cmd(1, 0.0, [0] * 6, [0.5, -0.5], [1, 2])
    P.decode_actuator_cmd(ok)
    bad = {"range": [P.encode_actuator_cmd(1, 0.0, [0] * 6, [1.5], [1]),
                     ok[:4 + 3] + b"\x09" + ok[8:],  # n_actuators 9
                     ok[:4 + 3] + b"\x01" + ok[8:]],  # entry beyond n_actuators non-zero
           "nan": [P.encode_actuator_cmd(1, 0.0, [math.nan] + [0] * 5, [0.0], [0])],
           "size": [ok[:100]], "version": [ok[:4] + b"\x00\x00" + ok[6:]]}
    for reason, items in bad.items():
        for b in items:
            with pytest.raises(P.PayloadError) as e:
                P.decode_actuator_cmd(b)
            assert e.value.reason == reason


def test_receiver_stamp_checks_and_counters():
    rx = NavStateReceiver(max_age=0.25, reset_after=0.5)
    nav = lambda step, stamp: P.encode_nav_state(step, stamp, [step, 0, 0, 0, 0, 0], [0] * 6)
    assert rx.offer(nav(0, 10.0), now=100.0)  # offset 90
    assert rx.offer(nav(1, 10.1), now=100.101)
    assert not rx.offer(nav(2, 10.05), now=100.11)  # older than the latest: old
    assert not rx.offer(nav(1, 10.1), now=100.12)  # same stamp: duplicate, not a rejection
    assert not rx.offer(nav(3, 10.15), now=100.45)  # arrives 0.3 s later than the fastest path: stale
    assert not rx.offer(nav(4, 11.0), now=100.5)  # 0.5 s ahead of the fastest path: future
    assert rx.latest[0].step == 1  # none of them replaced the state
    assert rx.offer(nav(5, 10.3), now=100.4)
    c = rx.counters()
    assert c["rejected"]["old"] == 1 and c["rejected"]["stale"] == 1 and c["rejected"]["future"] == 1
    assert c["duplicates"] == 1 and c["accepted"] == 3 and c["received"] == 7
    # silent for longer than reset_after: a restarted source (clock from 0) is accepted again
    assert rx.offer(nav(0, 0.0), now=101.0)
    assert rx.latest[0].step == 0


def test_receiver_flood_of_garbage_keeps_the_state():
    rx = NavStateReceiver(max_age=0.25, reset_after=0.5)
    rx.offer(GOOD, now=0.0)
    rng = np.random.default_rng(0)
    for i in range(5000):
        rx.offer(rng.bytes(int(rng.integers(0, 300))), now=1e-5 * i)
    rx.offer(P.encode_nav_state(2, math.nan, [0] * 6, [0] * 6), now=0.06)
    assert rx.latest[0] == P.decode_nav_state(GOOD)
    c = rx.counters()
    assert c["rejected_total"] == 5001 and c["accepted"] == 1


def test_config_defaults_and_errors_name_the_key():
    c = merged(None)
    assert c == ZENOH_DEFAULTS
    assert c["connect"] == "tcp/127.0.0.1:7447" and not c["multicast_scouting"] and not c["gossip_scouting"]
    for section, key in [({"mode": "mesh"}, "zenoh.mode"), ({"backend": "x"}, "zenoh.backend"),
                         ({"prefix": "/fleet/auv1"}, "zenoh.prefix"), ({"prefix": "fleet/*"}, "zenoh.prefix"),
                         ({"state_timeout": 0}, "zenoh.state_timeout"), ({"listen": "127.0.0.1:7447"}, "zenoh.listen"),
                         ({"user": "u"}, "zenoh.user"), ({"telemetry": {"odom": -1}}, "zenoh.telemetry.odom"),
                         ({"telemetry": {"imu": 1}}, "zenoh.telemetry.imu"), ({"nope": 1}, "zenoh.nope"),
                         ({"nav": "ideal"}, "zenoh.nav"), ({"multicast_scouting": 1}, "zenoh.multicast_scouting")]:
        with pytest.raises(ValueError, match=key.replace(".", r"\.")):
            merged(section)
    validate(ZENOH_DEFAULTS)


def test_keys():
    k = Keys("fleet/auv1/")
    assert k.actuator_cmd == "fleet/auv1/ctl/actuator_cmd" and k.nav_state == "fleet/auv1/ctl/nav_state"
    assert k.clock == "fleet/auv1/sim/clock" and k.alive("sim") == "fleet/auv1/alive/sim"
    assert k.odom == "fleet/auv1/tel/odom" and k.state_query == "fleet/auv1/srv/state"
    for bad in ("", "/fleet", "fleet//x", "fleet/**", "@ros2_lv/x"):
        with pytest.raises(ValueError):
            Keys(bad)


def test_telemetry_encoders_decode_with_rosbags():
    from auvmission.service.zenoh.telemetry import (TelemetrySnapshot, encode_controller, encode_mission,
                                                    encode_odometry, encode_wrench, euler_to_quaternion)

    ts = P.typestore()
    s = TelemetrySnapshot(t=12.5, eta=np.array([1, 2, 3, 0.1, -0.2, 1.0]), nu=np.arange(6.0), tau=np.arange(6.0) + 1,
                          step=625, mode=3, d_e=0.4, gamma=17.0, text="way-point 2 reached", current=2, count=9)
    o = ts.deserialize_cdr(encode_odometry(s), "nav_msgs/msg/Odometry")
    assert (o.header.stamp.sec, o.header.stamp.nanosec) == (12, 500_000_000)
    assert o.pose.pose.position.z == 3 and o.twist.twist.angular.z == 5
    q = euler_to_quaternion(0.1, -0.2, 1.0)
    assert math.isclose(sum(x * x for x in q), 1.0)
    assert o.pose.pose.orientation.w == q[3]
    w = ts.deserialize_cdr(encode_wrench(s), "geometry_msgs/msg/WrenchStamped")
    assert w.wrench.force.x == 1 and w.wrench.torque.z == 6
    c = ts.deserialize_cdr(encode_controller(s), P.CONTROLLER_STATE_TYPE)
    assert c.step == 625 and c.d_e == 0.4 and c.version == 1
    m = ts.deserialize_cdr(encode_mission(s), P.MISSION_STATE_TYPE)
    assert m.text == "way-point 2 reached" and m.current == 2 and m.count == 9


def test_simulator_process_rejects_commands_for_another_actuator_set():
    """An actuator_cmd with the wrong number of actuators for the simulated preset (remus100: 3) is
    counted as rejected and never stepped; a right one is taken (real-time path)."""
    from types import SimpleNamespace

    from auvmission.service.config import load_config
    from auvmission.service.zenoh.payloads import encode_actuator_cmd
    from auvmission.service.zenoh.sim_process import SimProcess

    sp = SimProcess(load_config(None, ["vehicle.preset=remus100"]))
    sample = lambda data: SimpleNamespace(payload=SimpleNamespace(to_bytes=lambda: data))  # noqa: E731
    sp._on_cmd(sample(encode_actuator_cmd(1, 0.0, [0.0] * 6, [0.1, 0.2], [0.01, 0.02], dt=0.02)))
    assert sp.rejected == 1 and sp._latest is None
    sp._on_cmd(sample(encode_actuator_cmd(2, 0.0, [0.0] * 6, [0.1, 0.2, 0.5], [0.01, 0.02, 700.0], dt=0.02)))
    assert sp.rejected == 1 and sp._latest is not None and sp._latest[0].command[2] == 700.0
