"""A seeded fuzz run against the real service over UDP: 10^4 frames of random bytes, valid messages of
the common dialect with random, NaN, inf and extreme fields, and mutated valid frames. The service keeps
sending HEARTBEAT, its memory stays bounded, and the stored mission is intact (frames that could
legitimately change it - mission writes and clears addressed to the vehicle, DO_SET_HOME - are sent to
another system id)."""

import random
import socket
import time

from pymavlink.dialects.v20 import common as mav
from service_helpers import ServiceProcess

from auvmission.service.tools.gcs import items_from_ned
from test_service import HOME, same

N_FRAMES = 10_000
WRITES = {"MISSION_COUNT", "MISSION_ITEM", "MISSION_ITEM_INT", "MISSION_CLEAR_ALL", "MISSION_WRITE_PARTIAL_LIST",
          "MISSION_SET_CURRENT"}
FLOATS = [float("nan"), float("inf"), float("-inf"), 3.4e38, -3.4e38, 0.0, 1e-45]


def _value(rng, ftype, length):
    if ftype == "char":
        return bytes(rng.getrandbits(8) for _ in range(length or 1))
    if ftype in ("float", "double"):
        one = lambda: rng.choice(FLOATS) if rng.random() < 0.5 else rng.uniform(-1e6, 1e6)  # noqa: E731
    else:
        bits = int("".join(c for c in ftype if c.isdigit()) or 8)
        lo, hi = (-(1 << (bits - 1)), (1 << (bits - 1)) - 1) if ftype.startswith("int") else (0, (1 << bits) - 1)
        one = lambda: rng.choice([lo, hi, 0, rng.randint(lo, hi)])  # noqa: E731
    return [one() for _ in range(length)] if length else one()


def random_message(rng):
    cls = rng.choice(list(mav.mavlink_map.values()))
    lengths = dict(zip(cls.fieldnames, cls.array_lengths)) if hasattr(cls, "array_lengths") else {}
    args = [_value(rng, t, lengths.get(n, 0)) for n, t in zip(cls.fieldnames, cls.fieldtypes)]
    msg = cls(*args)
    if msg.get_type() in WRITES or (msg.get_type().startswith("COMMAND_") and getattr(msg, "command", 0) == 179):
        msg.target_system = 77  # not us: those may change the mission legitimately
    return msg


def rss_kb(pid: int) -> int:
    for line in open(f"/proc/{pid}/status"):
        if line.startswith("VmRSS:"):
            return int(line.split()[1])
    return 0


def test_ten_thousand_fuzzed_frames_change_nothing(tmp_path):
    rng = random.Random(20261215)  # fixed seed: the same frames on every run
    s = ServiceProcess(tmp_path, speedup=1)
    try:
        g = s.gcs()
        good = items_from_ned([(10.0 * k, 0.0, 4.0) for k in range(4)], HOME)
        g.upload(good)
        rss0 = rss_kb(s.proc.pid)
        enc = mav.MAVLink(None, srcSystem=200, srcComponent=1)
        raw = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        kinds = {"bytes": 0, "message": 0, "mutated": 0}
        for k in range(N_FRAMES):
            r = rng.random()
            try:
                if r < 0.2:
                    data, kind = bytes(rng.getrandbits(8) for _ in range(rng.randint(1, 280))), "bytes"
                else:
                    data = random_message(rng).pack(enc)
                    kind = "message"
                    if r > 0.8:
                        b = bytearray(data)
                        for _ in range(rng.randint(1, 4)):
                            b[rng.randrange(len(b))] ^= 1 << rng.randrange(8)
                        data, kind = bytes(b), "mutated"
            except Exception:
                continue  # a field combination pymavlink cannot pack
            raw.sendto(data, ("127.0.0.1", s.port))
            kinds[kind] += 1
            if k % 500 == 0:
                time.sleep(0.01)  # let the UDP buffer drain: the frames must reach the service, not the kernel's floor
        assert min(kinds.values()) > 1000, kinds
        assert s.proc.poll() is None, s.output()[-3000:]
        assert g.wait_heartbeat(5.0) is not None and g.wait_heartbeat(5.0) is not None
        same(g.download(), good)
        assert rss_kb(s.proc.pid) - rss0 < 50_000, (rss0, rss_kb(s.proc.pid))  # kB: bounded (per-peer state capped)
    finally:
        s.stop()
