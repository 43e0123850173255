"""The MAVLink link: a UDP socket, one parser per remote address, MAVLink 2 signing, .tlog.

Thin I/O layer around the sans-I/O protocol: ``receive()`` returns every
message that arrived and was admitted (garbage and truncated frames are counted
in ``bad`` and skipped: the parser is robust and per peer), ``send(msg, peer)``
packs with the vehicle's system/component id.

Signing (``signing`` argument, a :class:`Signing`; ``None`` = off) follows the
MAVLink message-signing specification:

* ``"off"``: nothing is verified, nothing is signed (the default).
* ``"accept"``: outgoing packets are signed; incoming signed packets are verified
  (bad signature, replayed or stale timestamp: dropped); unsigned ones are accepted.
* ``"require"``: incoming packets must be correctly signed with a fresh timestamp;
  unsigned ones are dropped, except *reads* (``security.classify``) when
  ``allow_unsigned_reads`` is set - and never when they claim the identity
  (address and system id) of a station that has signed its traffic.

Signatures are checked here, not by pymavlink's ``check_signature``: that one
records a stream's timestamp *before* it checks the signature (a forged packet
with a far-future timestamp would lock the real station out), keeps its stream
table per parser (per remote address here: a captured frame replayed from
another address would look like a new stream) and gives no reason for a refusal.
Refusals are counted per reason in ``refused`` and logged once per source and
reason per minute. The outgoing side is pymavlink's: one ``MAVLink`` encoder
with ``signing`` set up (secret key, our link id, ``sign_outgoing``), its
timestamp kept at max(own, clock, newest accepted incoming) as the spec says.

Timestamps survive restarts (:class:`SigningState`): the newest timestamp of
every stream and our own are written atomically (temp file, fsync, rename) at
most every ``save_interval`` seconds, at once when a new stream appears, and on
``close()`` (marked clean). After an unclean stop every stored timestamp is
advanced by ``2 * save_interval`` so frames accepted after the last write cannot
be replayed either; a station whose clock has not passed that floor gets a
signed SYSTEM_TIME (at most every 2 s) and, following the spec, moves its
timestamp past ours.

The telemetry log uses the standard .tlog format (each packet prefixed by its
64-bit big-endian microsecond UNIX time), which MAVProxy, QGroundControl and
pymavlink's mavlogdump read. Admitted and sent packets are logged one per
record with the signature removed (flag cleared, CRC recomputed), as the
signing spec recommends; SETUP_SIGNING is never logged. ``TlogWriter`` starts
a new file per run and rotates by size (``max_bytes``) or on request
(``rotate()``, e.g. at every mission start).
"""

from __future__ import annotations

import base64
import hashlib
import hmac
import json
import logging
import os
import re
import socket
import stat
import struct
import time
from collections import Counter, OrderedDict
from pathlib import Path

from pymavlink.dialects.v20 import common as mav

from . import logs
from .security import classify, mark_signed

__all__ = ["UdpLink", "TlogWriter", "Signing", "SigningState", "SigningError", "load_key", "key_from_passphrase",
           "keygen", "mavlink_timestamp", "REFUSAL_REASONS"]

MAX_PEERS = 64
MAX_STREAMS = 256
MAVLINK_EPOCH = 1420070400          # 2015-01-01 in UNIX seconds
TICKS_PER_S = 100_000               # signing timestamps count 10 us
NEW_STREAM_WINDOW = 6_000_000       # a new stream may be at most one minute behind our timestamp
SIGNED = mav.MAVLINK_IFLAG_SIGNED
SIG_LEN = mav.MAVLINK_SIGNATURE_BLOCK_LEN
REFUSAL_REASONS = ("unsigned", "bad_signature", "replay", "stale", "unsigned_from_signed_station", "own_id")
_LOG_EVERY = 60.0


class SigningError(RuntimeError):
    """The signing configuration cannot be used (key file missing, unsafe, malformed)."""


def mavlink_timestamp(unix: float | None = None) -> int:
    """Signing timestamp (10 us since 2015-01-01) for a UNIX time."""
    t = time.time() if unix is None else unix
    return max(0, int((t - MAVLINK_EPOCH) * TICKS_PER_S))


def key_from_passphrase(passphrase: str) -> bytes:
    """The 32-byte key MAVProxy (``signing key``/``signing setup``) and QGroundControl derive: SHA-256 of the text."""
    return hashlib.sha256(passphrase.encode("ascii")).digest()


def load_key(path) -> bytes:
    """A 32-byte secret key from a file: raw 32 bytes, or base64 / hex text of 32 bytes.

    Refuses a file that group or others may read or write (``chmod 600`` it) and
    anything that is not a regular file. ``$VARS`` are expanded, so
    ``$CREDENTIALS_DIRECTORY/signing.key`` (systemd ``LoadCredential=``) works."""
    p = Path(os.path.expandvars(str(path)))
    try:
        st = os.stat(p)
    except OSError as e:
        raise SigningError(f"signing key {p}: {e.strerror or e}") from None
    if not stat.S_ISREG(st.st_mode):
        raise SigningError(f"signing key {p} is not a regular file")
    if st.st_mode & 0o077:
        raise SigningError(f"signing key {p} is accessible by group/others (mode {stat.S_IMODE(st.st_mode):04o}): "
                           f"refusing to start; run chmod 600 {p}")
    data = p.read_bytes()
    if len(data) == 32:
        return data
    text = data.strip()
    candidates = []
    for decode in (lambda t: base64.b64decode(t, validate=True),
                   lambda t: base64.urlsafe_b64decode(t + b"=" * (-len(t) % 4)),
                   lambda t: bytes.fromhex(t.decode("ascii"))):
        try:
            candidates.append(decode(text))
        except (ValueError, UnicodeDecodeError):
            pass
    for key in candidates:
        if len(key) == 32:
            return key
    raise SigningError(f"signing key {p}: expected 32 raw bytes or their base64/hex text")


def _atomic_write(path: Path, data: bytes, mode: int = 0o600) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, mode)
    try:
        os.write(fd, data)
        os.fsync(fd)
    finally:
        os.close(fd)
    os.replace(tmp, path)
    try:
        dfd = os.open(path.parent, os.O_RDONLY)
        try:
            os.fsync(dfd)
        finally:
            os.close(dfd)
    except OSError:
        pass


def keygen(path, passphrase: str | None = None, force: bool = False) -> str:
    """Write a new signing key (mode 0600, atomically) and return the passphrase ground stations take.

    The key is SHA-256 of a passphrase, as MAVProxy and QGroundControl derive it;
    without ``passphrase`` a random one is made (32 random bytes, URL-safe base64:
    43 ASCII characters, no spaces). The file holds the 32 raw key bytes."""
    p = Path(path)
    if p.exists() and not force:
        raise SigningError(f"{p} exists (use --force to replace it)")
    if passphrase is None:
        passphrase = base64.urlsafe_b64encode(os.urandom(32)).decode("ascii").rstrip("=")
    if not passphrase or not passphrase.isascii() or any(c.isspace() for c in passphrase):
        raise SigningError("a passphrase must be non-empty ASCII without spaces (MAVProxy reads one word)")
    _atomic_write(p, key_from_passphrase(passphrase), 0o600)
    os.chmod(p, 0o600)
    return passphrase


class SigningState:
    """Persisted signing timestamps: our own and the newest of every incoming stream."""

    def __init__(self, path, save_interval: float = 5.0, clock=time.monotonic, wall=time.time):
        self.path = Path(os.path.expandvars(str(path))) if path else None
        self.save_interval = save_interval
        self.clock, self.wall = clock, wall
        self.timestamp = 0                      # the next timestamp we may send with (>= every accepted one)
        self.streams: OrderedDict = OrderedDict()  # (link_id, sysid, compid) -> newest accepted timestamp
        self.dirty = False
        self.saves = 0
        self.recovered = "fresh"                # "fresh" | "clean" | "unclean" | "unreadable"
        self._last_save = -1e18
        self._load()
        self.timestamp = max(self.timestamp, mavlink_timestamp(self.wall()))
        self.save(clean=False)  # a crash from now on is seen as unclean

    def _load(self) -> None:
        if self.path is None or not self.path.exists():
            return
        try:
            d = json.loads(self.path.read_text(encoding="utf-8"))
            ts = int(d["timestamp"])
            streams = [(tuple(int(x) for x in k.split(",")), int(v)) for k, v in d["streams"].items()]
            clean = bool(d.get("clean", False))
        except (OSError, ValueError, KeyError, TypeError, AttributeError) as e:
            # never start weaker than the clock allows: everything older than now is refused
            logs.event("signing_state_unreadable", logging.ERROR, path=str(self.path), error=repr(e))
            self.recovered = "unreadable"
            self.timestamp = mavlink_timestamp(self.wall())
            return
        margin = 0 if clean else int(2 * self.save_interval * TICKS_PER_S)
        self.timestamp = ts + margin
        for k, v in sorted(streams, key=lambda kv: kv[1])[-MAX_STREAMS:]:
            if len(k) == 3:
                self.streams[k] = v + margin
        # above every floor: a station that takes our timestamp (spec rule) is past its own floor
        self.timestamp = max(self.timestamp, max(self.streams.values(), default=0) + 1)
        self.recovered = "clean" if clean else "unclean"

    def save(self, clean: bool = False) -> None:
        if self.path is None:
            self.dirty = False
            return
        d = {"version": 1, "clean": clean, "written_unix": round(self.wall(), 3), "timestamp": self.timestamp,
             "streams": {",".join(map(str, k)): v for k, v in self.streams.items()}}
        _atomic_write(self.path, (json.dumps(d, sort_keys=True) + "\n").encode(), 0o600)
        self.dirty = False
        self.saves += 1
        self._last_save = self.clock()

    def maybe_save(self) -> None:
        """Write if something changed and the last write is ``save_interval`` old (errors logged, not raised)."""
        if self.dirty and self.clock() - self._last_save >= self.save_interval:
            try:
                self.save()
            except OSError as e:
                self._last_save = self.clock()
                logs.event("signing_state_error", logging.ERROR, path=str(self.path), error=repr(e))

    def accept(self, stream, ts: int) -> str | None:
        """Timestamp rules for a correctly signed packet: None if fresh (and recorded), else the reason."""
        last = self.streams.get(stream)
        if last is not None:
            if ts <= last:
                return "replay"
            self.streams.move_to_end(stream)
        elif ts + NEW_STREAM_WINDOW < self.timestamp:
            return "stale"
        new = last is None
        self.streams[stream] = ts
        if len(self.streams) > MAX_STREAMS:
            self.streams.popitem(last=False)
        self.timestamp = max(self.timestamp, ts)
        self.dirty = True
        if new:  # every stream ever accepted is on disk, so none can be replayed as a "new" one after a crash
            self._last_save = -1e18
            self.maybe_save()
        return None

    def next_timestamp(self) -> int:
        self.timestamp = max(self.timestamp, mavlink_timestamp(self.wall()))
        return self.timestamp


class Signing:
    """Signing configuration and state of one link."""

    MODES = ("off", "accept", "require")

    def __init__(self, mode: str, key: bytes | None = None, state: SigningState | None = None, link_id: int = 0,
                 allow_unsigned_reads: bool = False):
        if mode not in self.MODES:
            raise SigningError(f"mavlink.signing must be one of {', '.join(self.MODES)}, got {mode!r}")
        if mode != "off" and (key is None or len(key) != 32):
            raise SigningError(f"mavlink.signing = {mode!r} needs a 32-byte key (mavlink.signing_key)")
        if not 0 <= link_id <= 255:
            raise SigningError("mavlink.signing_link_id must be 0..255")
        self.mode, self.key, self.link_id = mode, key, link_id
        self.allow_unsigned_reads = allow_unsigned_reads
        self.state = state if state is not None else SigningState(None)

    @classmethod
    def from_config(cls, m: dict) -> "Signing | None":
        """From the ``[mavlink]`` table (see security_config.SECURITY_DEFAULTS); None when signing is off."""
        mode = m.get("signing", "off")
        if mode == "off":
            return None
        key = load_key(m["signing_key"]) if m.get("signing_key") else None
        state = SigningState(m.get("signing_state") or None, float(m.get("signing_save_s", 5.0)))
        return cls(mode, key, state, int(m.get("signing_link_id", 0)), bool(m.get("allow_unsigned_reads", False)))

    def verify(self, msg) -> str | None:
        """None if ``msg`` carries a correct signature with a fresh timestamp, else the reason."""
        buf = msg.get_msgbuf()
        if not buf or buf[0] != mav.PROTOCOL_MARKER_V2 or not (msg.get_header().incompat_flags & SIGNED) \
                or len(buf) < 12 + SIG_LEN:
            return "unsigned"
        buf = bytes(buf)
        expect = hashlib.sha256(self.key + buf[:-6]).digest()[:6]
        if not hmac.compare_digest(expect, buf[-6:]):
            return "bad_signature"
        ts = int.from_bytes(buf[-12:-6], "little")
        return self.state.accept((buf[-13], msg.get_srcSystem(), msg.get_srcComponent()), ts)


def _unsigned_frame(buf) -> bytes:
    """A signed MAVLink 2 frame without its signature (flag cleared, CRC recomputed), as the spec asks for logs."""
    buf = bytes(buf)
    if not buf or buf[0] != mav.PROTOCOL_MARKER_V2 or not (buf[2] & SIGNED) or len(buf) < 12 + SIG_LEN:
        return buf
    msgid = buf[7] | buf[8] << 8 | buf[9] << 16
    cls = mav.mavlink_map.get(msgid)
    if cls is None:
        return b""  # unknown message: its CRC cannot be recomputed; not logged
    body = bytearray(buf[:-(2 + SIG_LEN)])
    body[2] &= ~SIGNED & 0xFF
    crc = mav.x25crc(bytes(body[1:]) + bytes([cls.crc_extra]))
    return bytes(body) + struct.pack("<H", crc.crc)


_ROTATED = r"-(\d{8}T\d{6}Z)(?:-(\d+))?\.tlog$"


class TlogWriter:
    """A .tlog per run, rotated by size or on request.

    The current file is always ``path``; at start an existing non-empty file (a
    previous run) and at every rotation the current file are renamed to
    ``<stem>-<UTC time of its first record>[-n].tlog`` next to it. ``max_bytes``
    (0 = no limit) starts a new file before a record would make it larger (records
    are never split); ``keep`` (0 = all) deletes the oldest rotated files beyond it."""

    def __init__(self, path, max_bytes: int = 0, keep: int = 0, clock=time.time):
        self.failed = False
        self.path = Path(path)
        self.max_bytes, self.keep, self.clock = int(max_bytes), int(keep), clock
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.rotated: list[Path] = []
        self.f = None
        if self.path.exists() and self.path.stat().st_size > 0:
            self._roll()
        self._open()

    def _open(self) -> None:
        self.f = open(self.path, "ab", buffering=0)
        self.size = self.f.tell()

    def _first_time(self) -> float:
        try:
            with open(self.path, "rb") as f:
                head = f.read(8)
            if len(head) == 8:
                return struct.unpack(">Q", head)[0] / 1e6
        except OSError:
            pass
        return self.path.stat().st_mtime

    def _roll(self) -> Path:
        stamp = time.strftime("%Y%m%dT%H%M%SZ", time.gmtime(self._first_time()))
        stem = self.path.name[:-5] if self.path.name.endswith(".tlog") else self.path.name
        target = self.path.with_name(f"{stem}-{stamp}.tlog")
        n = 1
        while target.exists():
            target = self.path.with_name(f"{stem}-{stamp}-{n}.tlog")
            n += 1
        os.replace(self.path, target)
        self.rotated.append(target)
        self._prune(stem)
        return target

    def _prune(self, stem: str) -> None:
        if self.keep <= 0:
            return
        pat = re.compile(re.escape(stem) + _ROTATED)
        old = []
        for p in self.path.parent.iterdir():
            m = pat.match(p.name)
            if m:
                old.append((m.group(1), int(m.group(2) or 0), p))
        old.sort()
        for _, _, p in old[:-self.keep]:
            try:
                p.unlink()
            except OSError:
                pass

    def rotate(self) -> Path | None:
        """Close the current file (if it holds anything) under its rotated name and start a new one."""
        if self.size == 0:
            return None
        self.f.close()
        target = self._roll()
        self._open()
        return target

    def write(self, data: bytes) -> None:
        if not data or self.failed:
            return
        try:
            rec = struct.pack(">Q", int(self.clock() * 1e6)) + data
            if self.max_bytes and self.size and self.size + len(rec) > self.max_bytes:
                self.rotate()
            self.f.write(rec)
            self.size += len(rec)
        except (OSError, ValueError, struct.error) as e:  # disk full, file gone: the vehicle goes on without its log
            self.failed = True
            logs.event("tlog_failed", logging.ERROR, path=str(self.path), error=repr(e), note="telemetry logging stopped")

    def close(self) -> None:
        if self.f:
            self.f.close()


class UdpLink:
    def __init__(self, listen: str, sysid: int, compid: int, tlog: str | None = None, signing: Signing | None = None,
                 tlog_max_bytes: int = 0, tlog_keep: int = 0, clock=time.monotonic):
        host, _, port = listen.rpartition(":")
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        # no SO_REUSEADDR: a second service on the same port must fail here, not silently share the
        # ground station's traffic with the first one
        try:
            self.sock.bind((host, int(port)))
        except OSError as e:
            self.sock.close()
            raise OSError(e.errno, f"cannot bind UDP {host}:{port}: {e.strerror} (is another service running "
                                   f"on it? QGroundControl also listens on 14550 when it runs on this machine)") from None
        self.sock.setblocking(False)
        self.address = self.sock.getsockname()
        self.sysid, self.compid = sysid, compid
        self.clock = clock
        self.enc = mav.MAVLink(None, srcSystem=sysid, srcComponent=compid)
        self.signing = signing if signing is not None and signing.mode != "off" else None
        if self.signing:
            s = self.enc.signing
            s.secret_key, s.link_id, s.sign_outgoing = self.signing.key, self.signing.link_id, True
            s.timestamp = self.signing.state.next_timestamp()
        self._parsers: OrderedDict = OrderedDict()
        self._signed_stations: OrderedDict = OrderedDict()  # (peer, sysid) that signed: unsigned from them is refused
        self._resync: OrderedDict = OrderedDict()           # peer -> last SYSTEM_TIME sent to it
        self._logged: OrderedDict = OrderedDict()           # (host, reason) -> last log time
        self.tlog = TlogWriter(tlog, tlog_max_bytes, tlog_keep) if tlog else None
        self.rx = self.tx = self.bad = 0
        self.refused: Counter = Counter()
        self._t0 = time.monotonic()
        if self.signing:
            logs.event("signing", mode=self.signing.mode, link_id=self.signing.link_id,
                       allow_unsigned_reads=self.signing.allow_unsigned_reads,
                       state=self.signing.state.recovered, streams=len(self.signing.state.streams))

    def fileno(self) -> int:
        return self.sock.fileno()

    def _parser(self, peer):
        p = self._parsers.get(peer)
        if p is None:
            p = mav.MAVLink(None)  # no key: framing and CRC here, signatures checked by Signing.verify
            p.robust_parsing = True
            self._parsers[peer] = p
            if len(self._parsers) > MAX_PEERS:
                self._parsers.popitem(last=False)
        else:
            self._parsers.move_to_end(peer)
        return p

    @staticmethod
    def _bounded(table: OrderedDict, key, value, cap: int = 1024) -> None:
        table[key] = value
        table.move_to_end(key)
        if len(table) > cap:
            table.popitem(last=False)

    def _admit(self, m, peer) -> str | None:
        if m.get_srcSystem() == self.sysid and m.get_srcComponent() == self.compid:
            return "own_id"  # our own packets reflected back (they carry a valid signature)
        sg = self.signing
        if sg is None:
            return None
        reason = sg.verify(m)
        if reason is None:
            mark_signed(m)
            self._bounded(self._signed_stations, (peer, m.get_srcSystem()), True)
            return None
        if reason != "unsigned":
            if reason in ("replay", "stale"):
                self._nudge(peer)
            return reason
        if sg.mode == "accept":
            return None
        if sg.allow_unsigned_reads and classify(m) != "write":
            if (peer, m.get_srcSystem()) in self._signed_stations:
                return "unsigned_from_signed_station"
            return None
        return "unsigned"

    def _nudge(self, peer) -> None:
        """A correctly signed packet with an old timestamp: a signed SYSTEM_TIME lets the station move past ours."""
        now = self.clock()
        if now - self._resync.get(peer, -1e18) < 2.0:
            return
        self._bounded(self._resync, peer, now, 256)
        t = time.time()
        self.send(mav.MAVLink_system_time_message(int(t * 1e6), int((time.monotonic() - self._t0) * 1e3) & 0xFFFFFFFF),
                  peer)

    def _refuse(self, reason: str, m, peer) -> None:
        self.refused[reason] += 1
        key = (peer[0], reason)
        now = self.clock()
        last = self._logged.get(key)
        if last is None or now - last >= _LOG_EVERY:
            self._bounded(self._logged, key, now)
            logs.event("link_refused", logging.WARNING, source=f"{peer[0]}:{peer[1]}", reason=reason,
                       msg=m.get_type(), sysid=m.get_srcSystem(), total=self.refused[reason],
                       note="logged once per source and reason per minute")

    def receive(self, limit: int = 256) -> list:
        out = []
        for _ in range(limit):
            try:
                data, peer = self.sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:
                self.bad += 1
                break
            try:
                msgs = self._parser(peer).parse_buffer(data) or []
            except Exception:  # pymavlink raises on some malformed frames even when robust
                self.bad += 1
                self._parsers.pop(peer, None)
                continue
            for m in msgs:
                if m.get_type() == "BAD_DATA":
                    self.bad += 1
                    continue
                reason = self._admit(m, peer)
                if reason:
                    self._refuse(reason, m, peer)
                    continue
                self.rx += 1
                if self.tlog and m.get_msgId() != mav.MAVLINK_MSG_ID_SETUP_SIGNING:
                    self.tlog.write(_unsigned_frame(m.get_msgbuf()))
                out.append((m, peer))
        if self.signing:
            self.signing.state.maybe_save()
        return out

    def _pack(self, msg) -> bytes:
        if self.signing:
            self.enc.signing.timestamp = max(self.enc.signing.timestamp, self.signing.state.next_timestamp())
            data = msg.pack(self.enc)
            self.signing.state.timestamp = self.enc.signing.timestamp  # the next one (pymavlink adds 1 per packet)
            self.signing.state.dirty = True
            return data
        return msg.pack(self.enc)

    def _log_sent(self, data: bytes) -> None:
        if self.tlog:
            self.tlog.write(_unsigned_frame(data) if self.signing else data)

    def send(self, msg, peer) -> None:
        self._deliver(self._pack(msg), (peer,))

    def send_many(self, msg, peers) -> None:
        """One message to several stations, packed once."""
        self._deliver(self._pack(msg), peers)

    def _deliver(self, data: bytes, peers) -> None:
        for peer in peers:
            try:
                self.sock.sendto(data, peer)
                self.tx += 1
            except OSError:
                self.bad += 1
        self._log_sent(data)

    def rotate_tlog(self):
        """Start a new .tlog (e.g. at a mission start); returns the rotated file or None."""
        return self.tlog.rotate() if self.tlog else None

    def close(self) -> None:
        self.sock.close()
        if self.tlog:
            self.tlog.close()
        if self.signing:
            try:
                self.signing.state.save(clean=True)
            except OSError as e:
                logs.event("signing_state_error", logging.ERROR, error=repr(e))
