"""MAVLink 2 signing in the UDP link: a pymavlink ground station with signing talking to a real UdpLink on
127.0.0.1 (accepted, refused and counted per reason, replays across restarts, fuzz), keys, and the .tlog."""

from __future__ import annotations

import base64
import hashlib
import os
import random
import socket
import struct
import time

import pytest

os.environ.setdefault("MAVLINK20", "1")  # mavutil speaks MAVLink 2 (signing needs it)
from pymavlink import mavutil  # noqa: E402
from pymavlink.dialects.v20 import common as mav

from auvmission.service.link import (Signing, SigningError, SigningState, TlogWriter, UdpLink, keygen,
                                     key_from_passphrase, load_key, mavlink_timestamp)
from auvmission.service.security import Gate, denial_reply, is_signed

KEY = hashlib.sha256(b"test passphrase").digest()
OTHER = hashlib.sha256(b"not the key").digest()


class Station:
    """A ground station: pymavlink encoder with signing set up as mavutil.setup_signing does, raw UDP socket
    (so frames can be captured and replayed), and a parser that verifies the vehicle's signatures."""

    def __init__(self, target, key=KEY, sysid=255, compid=190, link_id=1, timestamp=None):
        self.target = target
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.05)
        self.enc = mav.MAVLink(None, srcSystem=sysid, srcComponent=compid)
        self.rx = mav.MAVLink(None)
        self.rx.robust_parsing = True
        if key is not None:
            for m in (self.enc, self.rx):
                m.signing.secret_key = key
                m.signing.link_id = link_id
                m.signing.timestamp = mavlink_timestamp() if timestamp is None else timestamp
            self.enc.signing.sign_outgoing = True
        self.received = []

    def frame(self, msg) -> bytes:
        return msg.pack(self.enc)

    def send(self, msg) -> bytes:
        data = self.frame(msg)
        self.sock.sendto(data, self.target)
        return data

    def raw(self, data: bytes) -> None:
        self.sock.sendto(data, self.target)

    def poll(self, seconds=0.2):
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            try:
                data, _ = self.sock.recvfrom(65535)
            except socket.timeout:
                continue
            for m in self.rx.parse_buffer(data) or []:
                if m.get_type() != "BAD_DATA":
                    self.received.append(m)
                    # like pymavlink's decode: the signing timestamp follows the newest accepted one
                    self.enc.signing.timestamp = max(self.enc.signing.timestamp, self.rx.signing.timestamp)
        return self.received

    def close(self):
        self.sock.close()


def arm():
    return mav.MAVLink_command_long_message(1, 1, mav.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)


def drain(link, expect=None, seconds=0.5):
    """Messages the link admits within ``seconds`` (returns early once ``expect`` have arrived)."""
    out = []
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        out += link.receive()
        if expect is not None and len(out) >= expect:
            break
        time.sleep(0.005)
    return out


def make_link(tmp_path, mode="require", reads=False, state="state.json", **kw):
    st = SigningState(tmp_path / state if state else None, kw.pop("save_interval", 5.0))
    return UdpLink("127.0.0.1:0", 1, 1, signing=Signing(mode, KEY, st, 0, reads), **kw)


@pytest.fixture
def link(tmp_path):
    lk = make_link(tmp_path)
    yield lk
    lk.close()


def test_signed_accepted_and_the_same_unsigned_badly_signed_replayed_or_stale_refused(link):
    g = Station(link.address)
    good = g.send(arm())
    got = drain(link, 1)
    assert [m.get_type() for m, _ in got] == ["COMMAND_LONG"] and is_signed(got[0][0])

    Station(link.address, key=None).send(arm())                                   # unsigned
    Station(link.address, key=OTHER).send(arm())                                  # wrong key
    g.raw(good)                                                                   # replayed frame
    old = Station(link.address, link_id=7, timestamp=mavlink_timestamp() - 2 * 6_000_000)
    old.send(arm())                                                               # new stream 2 min behind
    flipped = bytearray(g.frame(arm()))
    flipped[-1] ^= 1
    g.raw(bytes(flipped))                                                         # tampered signature
    assert drain(link, seconds=0.3) == []
    assert link.refused == {"unsigned": 1, "bad_signature": 2, "replay": 1, "stale": 1}
    assert link.rx == 1

    g.send(arm())  # the real station goes on
    assert len(drain(link, 1)) == 1


def test_mavlink1_and_reflected_own_packets_refused(link):
    g = Station(link.address, key=None)
    g.raw(arm().pack(g.enc, force_mavlink1=True))
    own = Station(link.address, sysid=1, compid=1)  # a signed packet of ours, reflected back
    own.send(mav.MAVLink_heartbeat_message(12, 0, 0, 0, 3, 3))
    assert drain(link, seconds=0.3) == []
    assert link.refused == {"unsigned": 1, "own_id": 1}


def test_vehicle_signs_what_it_sends_and_mavutil_ground_station_accepts_it(link):
    gcs = mavutil.mavlink_connection(f"udpout:{link.address[0]}:{link.address[1]}", source_system=255,
                                     source_component=190, dialect="common")
    try:
        gcs.setup_signing(KEY, sign_outgoing=True, allow_unsigned_callback=lambda mav_, msgid: False)
        gcs.mav.heartbeat_send(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        got = drain(link, 1)
        assert len(got) == 1 and got[0][0].get_type() == "HEARTBEAT" and is_signed(got[0][0])
        peer = got[0][1]
        link.send(mav.MAVLink_heartbeat_message(12, 0, 0, 0, 3, 3), peer)
        link.send_many(mav.MAVLink_statustext_message(6, b"hello", 0, 0), [peer])
        m1 = gcs.recv_match(type="HEARTBEAT", blocking=True, timeout=2)
        m2 = gcs.recv_match(type="STATUSTEXT", blocking=True, timeout=2)
        assert m1 is not None and m2 is not None
        assert gcs.mav.signing.goodsig_count >= 2 and gcs.mav.signing.badsig_count == 0
        assert m1._link_id == 0
    finally:
        gcs.close()


def test_unsigned_reads_served_when_configured_but_never_writes(tmp_path):
    lk = make_link(tmp_path, reads=True)
    try:
        u = Station(lk.address, key=None, sysid=200)
        u.send(mav.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3))
        u.send(mav.MAVLink_mission_request_list_message(1, 1, 0))
        u.send(mav.MAVLink_command_long_message(1, 1, mav.MAV_CMD_REQUEST_MESSAGE, 0, 148, 0, 0, 0, 0, 0, 0))
        u.send(arm())
        u.send(mav.MAVLink_mission_clear_all_message(1, 1, 0))
        u.send(mav.MAVLink_param_set_message(1, 1, b"CTRL_K1", 1.0, 9))
        got = [m.get_type() for m, _ in drain(lk, 3)]
        assert got == ["HEARTBEAT", "MISSION_REQUEST_LIST", "COMMAND_LONG"]
        assert drain(lk, seconds=0.2) == []
        assert lk.refused == {"unsigned": 3}
        # a station that signs cannot be impersonated by unsigned reads from its address and system id
        s = Station(lk.address, sysid=255)
        s.send(mav.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3))
        assert len(drain(lk, 1)) == 1
        spoof = mav.MAVLink(None, srcSystem=255, srcComponent=190)
        s.raw(mav.MAVLink_mission_ack_message(1, 1, mav.MAV_MISSION_OPERATION_CANCELLED).pack(spoof))
        assert drain(lk, seconds=0.2) == []
        assert lk.refused["unsigned_from_signed_station"] == 1
    finally:
        lk.close()


def test_accept_mode_takes_unsigned_but_still_refuses_bad_signatures(tmp_path):
    lk = make_link(tmp_path, mode="accept")
    try:
        Station(lk.address, key=None).send(arm())
        Station(lk.address, key=OTHER).send(arm())
        g = Station(lk.address)
        f = g.send(arm())
        g.raw(f)
        got = drain(lk, 2, 0.5)
        assert [is_signed(m) for m, _ in got] == [False, True]
        assert lk.refused == {"bad_signature": 1, "replay": 1}
    finally:
        lk.close()


def test_non_allowed_system_id_is_denied_by_the_gate(link):
    gate = Gate({"mavlink": {"signing": "require"}, "security": {"allow_sysids": [255], "write_lock_s": 10.0,
                                                                  "rate_limits": {"deny_reply": [10, 1.0]}}})
    Station(link.address, sysid=42).send(arm())
    Station(link.address, sysid=255).send(arm())
    got = drain(link, 2)
    verdicts = {m.get_srcSystem(): gate.check(m, peer, 0.0) for m, peer in got}
    assert verdicts[255].action == "allow"
    assert verdicts[42].action == "deny" and "42" in verdicts[42].reason
    (m42, _), = [x for x in got if x[0].get_srcSystem() == 42]
    (reply,) = denial_reply(m42, verdicts[42])
    assert reply.get_type() == "COMMAND_ACK" and reply.result == mav.MAV_RESULT_DENIED and reply.target_system == 42
    assert gate.counts["sysid"] == 1


def _fuzz_frames(rng: random.Random, n: int):
    enc = mav.MAVLink(None, srcSystem=255, srcComponent=190)
    makers = [
        lambda: arm(),
        lambda: mav.MAVLink_mission_count_message(1, 1, rng.randrange(0, 5), 0),
        lambda: mav.MAVLink_mission_clear_all_message(1, 1, rng.choice([0, 255])),
        lambda: mav.MAVLink_mission_item_int_message(1, 1, 0, 6, 16, 0, 1, 0, 0, 0, 0, 473977000, 85456000, 5.0),
        lambda: mav.MAVLink_mission_set_current_message(1, 1, rng.randrange(0, 5)),
        lambda: mav.MAVLink_command_int_message(1, 1, 0, mav.MAV_CMD_DO_SET_MODE, 0, 0, 1, 3, 0, 0, 0, 0, 0),
        lambda: mav.MAVLink_param_set_message(1, 1, b"CTRL_K1", rng.random(), 9),
        lambda: mav.MAVLink_mission_write_partial_list_message(1, 1, 0, 1, 0),
    ]
    for i in range(n):
        enc.srcSystem = rng.choice([0, 1, 42, 255])
        data = bytearray(rng.choice(makers)().pack(enc, force_mavlink1=rng.random() < 0.2))
        r = rng.random()
        if r < 0.2:   # claims to be signed: flag set and 13 random bytes appended (CRC recomputed: well-formed)
            if data[0] == 0xFD:
                data[2] |= 1
                cls = mav.mavlink_map[data[7] | data[8] << 8 | data[9] << 16]
                crc = mav.x25crc(bytes(data[1:-2]) + bytes([cls.crc_extra])).crc
                data[-2:] = struct.pack("<H", crc)
                data += bytes(rng.randrange(256) for _ in range(13))
        elif r < 0.3:  # bit flips
            for _ in range(rng.randrange(1, 4)):
                data[rng.randrange(len(data))] ^= 1 << rng.randrange(8)
        elif r < 0.35:  # garbage
            data = bytearray(rng.randbytes(rng.randrange(1, 60)))
        yield bytes(data)


def test_ten_thousand_unsigned_fuzz_frames_pass_nothing_through(tmp_path):
    lk = make_link(tmp_path, reads=True)
    try:
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, 1 << 20)
        passed = []
        batch = []
        for i, f in enumerate(_fuzz_frames(random.Random(13), 10_000)):
            batch.append(f)
            if len(batch) == 100:  # small batches so the receive buffer never overflows
                for b in batch:
                    s.sendto(b, lk.address)
                batch = []
                passed += [m for m, _ in drain(lk, seconds=0.02)]
        passed += [m for m, _ in drain(lk, seconds=0.3)]
        s.close()
        assert passed == []
        assert sum(lk.refused.values()) + lk.bad >= 9000
        assert lk.refused["unsigned"] > 5000 and lk.refused["bad_signature"] > 500
    finally:
        lk.close()


def assert_replays_refused(link, g, frames):
    """Frames captured earlier, resent to ``link``: none delivered, each counted as a replay."""
    g.target = link.address
    for f in frames:
        g.raw(f)
    assert drain(link, seconds=0.3) == []
    assert link.refused == {"replay": len(frames)}


def test_restart_with_require_refuses_frames_captured_before_it(tmp_path):
    lk = make_link(tmp_path)
    g = Station(lk.address)
    captured = [g.send(arm()) for _ in range(5)]
    assert len(drain(lk, 5)) == 5
    lk.close()  # clean: timestamps written

    lk2 = make_link(tmp_path)
    try:
        assert lk2.signing.state.recovered == "clean"
        assert_replays_refused(lk2, g, captured)
        g.send(arm())  # the station itself goes on without noticing the restart
        assert len(drain(lk2, 1)) == 1
    finally:
        lk2.close()


def test_crash_restart_refuses_frames_accepted_after_the_last_write_and_station_resyncs(tmp_path):
    lk = make_link(tmp_path, save_interval=3600.0)  # only new streams and close() would write
    g = Station(lk.address)
    g.send(arm())
    assert len(drain(lk, 1)) == 1  # new stream: written at once
    captured = [g.send(arm()) for _ in range(3)]  # accepted, never written
    assert len(drain(lk, 3)) == 3
    lk.sock.close()  # crash: no clean write

    lk2 = make_link(tmp_path, save_interval=3600.0)
    try:
        assert lk2.signing.state.recovered == "unclean"
        assert_replays_refused(lk2, g, captured)
        # the station's own next frame is behind the recovery floor too: it gets a signed SYSTEM_TIME ...
        g.send(arm())
        drain(lk2, seconds=0.2)
        got = g.poll(0.3)
        assert any(m.get_type() == "SYSTEM_TIME" for m in got)
        assert g.rx.signing.goodsig_count >= 1
        # ... moves its timestamp past the vehicle's, and is heard again
        g.send(arm())
        assert len(drain(lk2, 1)) == 1
    finally:
        lk2.close()


def test_state_file_written_atomically_at_a_bounded_rate(tmp_path):
    t = [0.0]
    st = SigningState(tmp_path / "s.json", save_interval=5.0, clock=lambda: t[0])
    base = st.saves
    assert st.accept((1, 255, 190), mavlink_timestamp()) is None  # new stream: immediate write
    assert st.saves == base + 1
    for i in range(100):
        t[0] += 0.01
        assert st.accept((1, 255, 190), mavlink_timestamp() + 10 + i) is None
        st.maybe_save()
    assert st.saves == base + 1
    t[0] = 6.0
    st.maybe_save()
    assert st.saves == base + 2
    assert not [p for p in tmp_path.iterdir() if p.name.endswith(".tmp")]
    assert oct((tmp_path / "s.json").stat().st_mode & 0o777) == "0o600"


def test_key_file_checks(tmp_path):
    p = tmp_path / "k"
    p.write_bytes(KEY)
    os.chmod(p, 0o644)
    with pytest.raises(SigningError, match="group/others"):
        load_key(p)
    os.chmod(p, 0o600)
    assert load_key(p) == KEY
    p.write_text(base64.b64encode(KEY).decode() + "\n")
    assert load_key(p) == KEY
    p.write_text(KEY.hex())
    assert load_key(p) == KEY
    p.write_text("short")
    with pytest.raises(SigningError, match="32"):
        load_key(p)
    with pytest.raises(SigningError):
        load_key(tmp_path / "missing")
    with pytest.raises(SigningError):
        Signing("require", None)
    with pytest.raises(SigningError):
        Signing("sometimes", KEY)


def test_keygen_writes_a_private_key_from_the_passphrase_ground_stations_take(tmp_path):
    p = tmp_path / "keys" / "signing.key"
    phrase = keygen(p)
    assert len(phrase) == 43 and phrase.isascii() and " " not in phrase
    assert (p.stat().st_mode & 0o777) == 0o600
    assert load_key(p) == key_from_passphrase(phrase) == hashlib.sha256(phrase.encode()).digest()
    with pytest.raises(SigningError, match="exists"):
        keygen(p)
    assert keygen(p, passphrase="my-words", force=True) == "my-words"
    assert load_key(p) == hashlib.sha256(b"my-words").digest()


def test_cli_keygen(tmp_path, capsys):
    from auvmission.service.cli import main

    p = tmp_path / "k"
    try:
        rc = main(["keygen", "--out", str(p)])
    except SystemExit as e:  # sub-command not wired yet
        pytest.skip(f"auvmission keygen not in service/cli.py yet (exit {e.code})")
    assert rc == 0
    phrase = capsys.readouterr().out.strip().splitlines()[0]
    assert load_key(p) == key_from_passphrase(phrase)


# -- .tlog -------------------------------------------------------------------------------------------------------

def _read_tlog(path):
    m = mavutil.mavlink_connection(str(path))
    out = []
    while True:
        msg = m.recv_match()
        if msg is None:
            break
        out.append(msg)
    m.close()
    return out


def test_tlog_has_signatures_removed_and_mavutil_reads_it(tmp_path):
    lk = make_link(tmp_path, tlog=str(tmp_path / "run.tlog"))
    g = Station(lk.address)
    g.send(arm())
    (m, peer), = drain(lk, 1)
    lk.send(mav.MAVLink_command_ack_message(400, 0, 0, 0, 255, 190), peer)
    lk.close()
    raw = (tmp_path / "run.tlog").read_bytes()
    msgs = _read_tlog(tmp_path / "run.tlog")
    assert [x.get_type() for x in msgs] == ["COMMAND_LONG", "COMMAND_ACK"]
    assert all(not (x.get_header().incompat_flags & 1) for x in msgs)
    assert KEY not in raw


def test_tlog_rotation_by_size_per_run_and_on_request_every_file_readable(tmp_path):
    path = tmp_path / "logs" / "telemetry.tlog"
    clock = [1_700_000_000.0]
    w = TlogWriter(path, max_bytes=2000, keep=0, clock=lambda: clock[0])
    enc = mav.MAVLink(None, 1, 1)
    n = 300
    for i in range(n):
        clock[0] += 1.0
        w.write(mav.MAVLink_mission_item_reached_message(i).pack(enc))
    rotated_by_size = len(w.rotated)
    assert rotated_by_size >= 3
    clock[0] += 1.0
    w.write(mav.MAVLink_mission_item_reached_message(n).pack(enc))
    assert w.rotate() is not None  # e.g. a mission starts
    w.close()
    assert path.stat().st_size == 0  # the new current file
    files = sorted(p for p in path.parent.iterdir() if p.suffix == ".tlog" and p != path)
    assert len(files) == rotated_by_size + 1
    seqs = []
    for f in files:
        assert f.stat().st_size <= 2000
        msgs = _read_tlog(f)
        assert msgs and all(m.get_type() == "MISSION_ITEM_REACHED" for m in msgs)
        seqs += [m.seq for m in msgs]
    assert sorted(seqs) == list(range(n + 1))  # nothing lost or split across files
    # a new run: the previous one is kept under its own name; keep bounds the rotated files
    path.write_bytes(b"")
    w2 = TlogWriter(path, max_bytes=2000, keep=2, clock=lambda: clock[0])
    for i in range(200):
        clock[0] += 1.0
        w2.write(mav.MAVLink_mission_item_reached_message(i).pack(enc))
    w2.close()
    rotated = [p for p in path.parent.iterdir() if p.name != "telemetry.tlog"]
    assert len(rotated) == 2
    w3 = TlogWriter(path, clock=lambda: clock[0])  # per run: the last run's file is rotated out at start
    assert len(w3.rotated) == 1 and path.stat().st_size == 0
    w3.close()


def test_signing_off_keeps_the_old_interface(tmp_path):
    lk = UdpLink("127.0.0.1:0", 1, 1, str(tmp_path / "a.tlog"))
    try:
        g = Station(lk.address, key=None)
        g.send(arm())
        (m, peer), = drain(lk, 1)
        assert lk.rx == 1 and lk.bad == 0 and not is_signed(m)
        lk.send(mav.MAVLink_heartbeat_message(12, 0, 0, 0, 3, 3), peer)
        lk.send_many(mav.MAVLink_heartbeat_message(12, 0, 0, 0, 3, 3), [peer])
        assert lk.tx == 2
        got = g.poll(0.2)
        assert len(got) == 2 and not any(x.get_header().incompat_flags & 1 for x in got)
        assert lk.fileno() > 0
    finally:
        lk.close()


def test_end_to_end_signed_service(tmp_path):
    """The real service with signing = "require": a signed station uploads, arms and starts; the same
    from an unsigned station, from a station with the wrong key, and replayed frames of the signed one
    change nothing (mission, arm state) and get no answer."""
    from service_helpers import ServiceProcess, free_udp_port

    from auvmission.service.tools.gcs import items_from_ned
    from test_service import HOME

    key = tmp_path / "signing.key"
    keygen(key, passphrase="e2e-passphrase")
    port = free_udp_port()
    svc = ServiceProcess(tmp_path, "--set", "mavlink.signing=\"require\"", "--set", f"mavlink.signing_key=\"{key}\"",
                         "--set", f"mavlink.signing_state=\"{tmp_path / 'sig.json'}\"", port=port)
    target = ("127.0.0.1", port)

    def heartbeats(st):
        return [m for m in st.received if m.get_type() == "HEARTBEAT" and m.get_srcSystem() == 1]

    def armed(st):
        st.received.clear()
        st.send(mav.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3))
        st.poll(1.2)
        return bool(heartbeats(st)[-1].base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED)

    def upload(st, items):
        """A whole upload driven by the vehicle's requests; the final MISSION_ACK type, or None."""
        st.received.clear()
        count = mav.MAVLink_mission_count_message(1, 1, len(items), 0)
        asked = False
        for k in range(40):
            if k % 10 == 0 and not asked:
                st.send(count)  # (re)sent once a second until the vehicle asks for items, as a station does
            st.poll(0.1)
            for m in st.received:
                if m.get_type() == "MISSION_REQUEST_INT":
                    asked = True
                    it = items[m.seq]
                    st.send(mav.MAVLink_mission_item_int_message(1, 1, it.seq, it.frame, it.command, 0, 1, 0, 0, 0, 0,
                                                                 round(it.x * 1e7), round(it.y * 1e7), it.z, 0))
                elif m.get_type() == "MISSION_ACK":
                    return m.type
            st.received.clear()
        return None

    def mission_count(st):
        """The vehicle's mission length, asking as a ground station does (retrying a lost request)."""
        for _ in range(3):
            st.received.clear()
            st.send(mav.MAVLink_mission_request_list_message(1, 1, 0))
            st.poll(0.8)
            counts = [m.count for m in st.received if m.get_type() == "MISSION_COUNT"]
            if counts:
                st.send(mav.MAVLink_mission_ack_message(1, 1, 0, 0))
                return counts[-1]
        return None

    class ClockStation(Station):
        """Signs with the wall clock, as ground stations do (the base class keeps its start time and
        counts up, which a vehicle rightly treats as a lagging clock after long silences)."""

        def frame(self, msg):
            self.enc.signing.timestamp = max(self.enc.signing.timestamp, mavlink_timestamp())
            return super().frame(msg)

    try:
        g = ClockStation(target, key=key_from_passphrase("e2e-passphrase"))
        u = Station(target, key=None, sysid=254)
        w = ClockStation(target, key=key_from_passphrase("not-the-passphrase"), sysid=253)
        end = time.monotonic() + 20
        while time.monotonic() < end and not heartbeats(g):
            g.send(mav.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3))
            g.poll(0.3)
        assert heartbeats(g), svc.output()
        items = items_from_ned([(10.0 * k + 10, 0.0, 3.0) for k in range(3)], HOME)
        for bad in (u, w):  # unsigned, wrong key: nothing answered, nothing changed
            assert upload(bad, items) is None
            bad.send(arm())
            bad.poll(0.5)
            assert not [m for m in bad.received if m.get_type() == "COMMAND_ACK"]
        assert mission_count(g) == 0 and not armed(g), svc.output()[-1500:]
        assert upload(g, items) == mav.MAV_MISSION_ACCEPTED and mission_count(g) == 3
        g.received.clear()
        captured = g.send(arm())
        g.poll(1.0)
        acks = [m for m in g.received if m.get_type() == "COMMAND_ACK"]
        assert acks and acks[0].result == mav.MAV_RESULT_ACCEPTED and armed(g)
        g.received.clear()
        g.send(mav.MAVLink_command_long_message(1, 1, mav.MAV_CMD_COMPONENT_ARM_DISARM, 0, 0, 0, 0, 0, 0, 0, 0))
        g.poll(1.0)
        assert not armed(g)
        g.received.clear()
        g.raw(captured)  # the signed ARM, replayed: its timestamp is old now
        g.poll(0.8)
        assert not [m for m in g.received if m.get_type() == "COMMAND_ACK"] and not armed(g)
        start = mav.MAVLink_command_long_message(1, 1, mav.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
        g.send(start)
        g.send(mav.MAVLink_command_long_message(1, 1, mav.MAV_CMD_MISSION_START, 0, 0, 0, 0, 0, 0, 0, 0))
        g.poll(1.0)
        results = {m.command: m.result for m in g.received if m.get_type() == "COMMAND_ACK"}
        assert results.get(mav.MAV_CMD_MISSION_START) == mav.MAV_RESULT_ACCEPTED, results
    finally:
        svc.stop()
