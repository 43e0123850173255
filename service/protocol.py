"""MAVLink mission microservice as a sans-I/O state machine (cf. h11).

Feed it decoded messages with the sender and the current time (``receive``),
and call ``tick(now)`` for timeouts; it returns actions: messages to send and
mission events to carry out. No sockets, no sleeping, no clock of its own, so
the same core serves the UDP link, the tests and a simulated lossy link.

States, per ground station (``state(peer)``): ``idle``, ``uploading``,
``downloading`` and ``storing`` (an upload or clear complete, waiting for the
service to say that the store write finished). At most one station uploads or
stores at a time; any number download. Each station has one *last outcome*
record (what its last upload or clear was answered with, so that a repeated
final item gets the same answer again: a refusal for ``ACK_MEMORY`` seconds,
ACCEPTED for as long as that mission is in force); every new
transfer of that station (MISSION_COUNT, MISSION_WRITE_PARTIAL_LIST,
MISSION_REQUEST_LIST, MISSION_CLEAR_ALL) clears it.

Behaviour (MAVLink mission protocol, with the choices of PX4 where the spec
leaves room):

* Upload MISSION_COUNT -> MISSION_REQUEST_INT(seq) -> MISSION_ITEM_INT ... ->
  MISSION_ACK(ACCEPTED, opaque_id). A GCS answering with the legacy
  MISSION_ITEM is served with legacy MISSION_REQUESTs from then on.
* Atomic: items are staged; the mission in force (``items``, served to
  downloads) is replaced only when the last one is accepted *and* stored. Any
  error, cancellation or failed store write leaves the mission as it was.
* Out-of-sequence items are dropped and the expected one re-requested. No item
  within 250 ms: re-request, at most 5 times, then MISSION_ACK
  (OPERATION_CANCELLED) and idle. Download waits 1500 ms per GCS request.
* A GCS MISSION_ACK with an error during its own upload aborts that upload
  (staged items dropped, previous mission kept); during its download it ends
  the download.
* A download serves the mission as it was at MISSION_REQUEST_LIST (a snapshot),
  even if another station's upload completes meanwhile.
* Legacy MISSION_REQUEST (``prefer_int=True``, recommended): answered with
  MISSION_ITEM_INT once the station has shown that it speaks the _INT messages
  (sent MISSION_REQUEST_INT or MISSION_ITEM_INT), as the spec and the notes
  prefer (1e-7 degree integers instead of float32 degrees, ~1 m steps); a
  station that never did (a MISSION_ITEM-only ground station) gets MISSION_ITEM.
  ``prefer_int=False`` answers every MISSION_REQUEST with MISSION_ITEM, as PX4
  does. The service uses ``prefer_int=True``.
* MISSION_CLEAR_ALL for MAV_MISSION_TYPE_MISSION or MAV_MISSION_TYPE_ALL (255)
  clears the mission (the only type stored); the ACK echoes the type.
* Refusals use the protocol's codes: UNSUPPORTED (mission_type other than
  MISSION, or command), UNSUPPORTED_FRAME, INVALID_PARAMx, NO_SPACE,
  INVALID_SEQUENCE, DENIED (another GCS is uploading), ERROR.
* MISSION_ACK.opaque_id / MISSION_COUNT.opaque_id carry the plan id when the
  pymavlink dialect has the field (pymavlink 2.4.50's common.xml does not).
* MISSION_ITEM_INT x/y: degrees * 1e7 for global frames; for MAV_FRAME_LOCAL_NED
  metres * ``local_int_scale`` (1e4 as the spec says; MAVProxy and
  QGroundControl send 1e7, set the option for them).

Commit, two ways (``deferred_commit``):

* ``False`` (for embedding without a store): a complete upload returns
  ``[Send(MISSION_ACK ACCEPTED), MissionCommitted(items, ...), Status]`` and
  ``items`` is already the new mission.
* ``True`` (two-phase, what the service uses): a complete upload or clear returns
  ``[StoreMission(items, opaque_id, partial), Status]`` and ``items`` is still
  the old mission; the station is ``storing`` (a repeated final item is not
  answered). The service writes the items and calls ``commit_result(ok, now)``
  exactly once per StoreMission; on success it returns
  ``[Send(MISSION_ACK ACCEPTED), MissionChanged(items, ...), Status]`` and the
  new mission is in force, on failure ``[Send(MISSION_ACK ERROR), Status]`` and
  the previous mission stays in force.
"""

from __future__ import annotations

import math
import zlib
from dataclasses import astuple, dataclass, field
from typing import Callable, Hashable

from pymavlink.dialects.v20 import common as mav

from .mission import GLOBAL_FRAMES, MissionError, MissionItem, validate_item

__all__ = ["MissionProtocol", "item_to_message", "Send", "MissionCommitted", "StoreMission", "MissionChanged",
           "SetCurrent", "Status", "plan_id", "ITEM_TIMEOUT", "PROTOCOL_TIMEOUT", "MAX_RETRIES", "ACK_MEMORY",
           "IDLE", "UPLOADING", "DOWNLOADING", "STORING"]

ITEM_TIMEOUT = 0.25  # s, vehicle waiting for an item (spec; QGC _retryTimeoutMilliseconds)
PROTOCOL_TIMEOUT = 1.5  # s, waiting for the GCS's next request during download (spec default)
MAX_RETRIES = 5
ACK_MEMORY = 5.0  # s during which a repeated final item gets the same answer again
MAX_STATIONS = 64  # station records kept (the stalest idle one is forgotten first)
STATION_MEMORY = 60.0  # s an idle station without a live outcome is remembered

IDLE, UPLOADING, DOWNLOADING, STORING = "idle", "uploading", "downloading", "storing"
_INT32 = 2**31 - 1


@dataclass(frozen=True)
class Send:
    peer: Hashable
    msg: object


@dataclass(frozen=True)
class MissionCommitted:
    """(deferred_commit=False) A complete upload was accepted and is in force: store it, then send
    the MISSION_ACK of the same batch."""

    items: tuple
    opaque_id: int
    partial: tuple | None = None  # (start, end) for MISSION_WRITE_PARTIAL_LIST


@dataclass(frozen=True)
class StoreMission:
    """(deferred_commit=True) A complete upload (or a clear: no items) waits to be stored: write
    ``items`` (the whole new mission), then call ``commit_result(ok, now)``. Not yet in force."""

    items: tuple
    opaque_id: int
    partial: tuple | None = None


@dataclass(frozen=True)
class MissionChanged:
    """(deferred_commit=True) The stored new mission is now in force (``protocol.items``): update
    the executor. Returned by ``commit_result(True)`` together with the MISSION_ACK to send now."""

    items: tuple
    opaque_id: int
    partial: tuple | None = None


@dataclass(frozen=True)
class SetCurrent:
    seq: int


@dataclass(frozen=True)
class Status:
    severity: int
    text: str


def _make(cls, *args, **opt):
    """Build a message; optional extension fields are passed only if this dialect has them
    (pymavlink's common.xml may predate e.g. MISSION_ACK.opaque_id)."""
    return cls(*args, **{k: v for k, v in opt.items() if k in cls.fieldnames})


def plan_id(items) -> int:
    """Opaque mission id: CRC32 of the items (never 0, which means "no id")."""
    crc = zlib.crc32(repr([astuple(i) for i in items]).encode())
    return crc or 1


def _int_xy(item: MissionItem, local_int_scale: float) -> tuple[int, int] | None:
    """x, y as MISSION_ITEM_INT carries them, or None if they do not fit an int32."""
    if item.frame in GLOBAL_FRAMES:
        scale = 1e7
    elif item.frame == mav.MAV_FRAME_LOCAL_NED:
        scale = local_int_scale
    else:
        scale = None  # MAV_FRAME_MISSION etc.: x/y are plain integers (params 5/6)
    out = []
    for v in (item.x, item.y):
        r = round(v * scale) if scale is not None and math.isfinite(v) else None
        if scale is None:  # params 5/6 of a non-position item; a NaN or huge unused value (legacy float) -> 0
            r = round(v) if math.isfinite(v) and abs(v) <= _INT32 else 0
        if r is None or not -_INT32 - 1 <= r <= _INT32:
            return None
        out.append(r)
    return out[0], out[1]


def item_to_message(item: MissionItem, seq: int, sysid: int, compid: int, legacy: bool = False,
                    local_int_scale: float = 1e4):
    """MISSION_ITEM_INT (or legacy MISSION_ITEM) for an item; the x/y encoding of the module docstring.
    An x/y that does not fit the int32 fields (never for an item this protocol accepted) is sent as 0."""
    if legacy:
        return mav.MAVLink_mission_item_message(sysid, compid, seq, item.frame, item.command, item.current,
                                                item.autocontinue, item.param1, item.param2, item.param3,
                                                item.param4, item.x, item.y, item.z, mav.MAV_MISSION_TYPE_MISSION)
    x, y = _int_xy(item, local_int_scale) or (0, 0)
    return mav.MAVLink_mission_item_int_message(sysid, compid, seq, item.frame, item.command, item.current,
                                                item.autocontinue, item.param1, item.param2, item.param3,
                                                item.param4, x, y, item.z, mav.MAV_MISSION_TYPE_MISSION)


@dataclass
class Outcome:
    """What the station's last upload or clear was answered with; ``seq`` is the item that got that
    answer (None: any item, after a cancellation)."""

    result: int
    seq: int | None
    opaque_id: int
    until: float


@dataclass
class _Station:
    peer: Hashable
    sysid: int
    compid: int
    state: str = IDLE
    seen: float = 0.0
    speaks_int: bool = False
    outcome: Outcome | None = None
    # upload
    count: int = 0
    next_seq: int = 0
    staged: list = field(default_factory=list)
    legacy: bool = False
    start: int = 0  # partial upload: first index
    partial: bool = False
    # storing (deferred commit)
    pending: tuple | None = None  # (items, opaque_id, partial, last_seq, mission_type, text)
    # download
    snapshot: tuple = ()
    snapshot_id: int = 0
    # timeouts
    deadline: float = math.inf
    retries: int = 0
    last_sent: object = None

    def reset(self, state: str = IDLE) -> None:
        self.state = state
        self.count = self.next_seq = self.start = self.retries = 0
        self.staged = []
        self.legacy = self.partial = False
        self.pending = None
        self.snapshot, self.snapshot_id = (), 0
        self.deadline, self.last_sent = math.inf, None


class MissionProtocol:
    def __init__(self, sysid: int = 1, compid: int = 1, items=(), max_items: int = 1000,
                 local_int_scale: float = 1e4, clear_guard: Callable[[], str | None] | None = None,
                 deferred_commit: bool = False, prefer_int: bool = False):
        self.sysid, self.compid = sysid, compid
        self.items: tuple[MissionItem, ...] = tuple(items)  # the mission in force
        self.opaque_id = plan_id(self.items) if self.items else 0
        self.max_items = max_items
        self.local_int_scale = local_int_scale
        self.clear_guard = clear_guard or (lambda: None)
        self.deferred_commit = deferred_commit
        self.prefer_int = prefer_int
        self.stations: dict[Hashable, _Station] = {}

    # -- queries -----------------------------------------------------------------
    def state(self, peer) -> str:
        s = self.stations.get(peer)
        return s.state if s is not None else IDLE

    @property
    def upload(self) -> _Station | None:
        """The station uploading (or storing its upload), if any."""
        for s in self.stations.values():
            if s.state in (UPLOADING, STORING):
                return s
        return None

    @property
    def storing(self) -> bool:
        """A StoreMission is waiting for ``commit_result`` (the file will soon hold other items)."""
        return any(s.state == STORING for s in self.stations.values())

    @property
    def busy(self) -> bool:
        return any(s.state != IDLE for s in self.stations.values())

    # -- helpers -----------------------------------------------------------------
    def _ack(self, peer, sysid, compid, code, mission_type=mav.MAV_MISSION_TYPE_MISSION, opaque=0):
        return Send(peer, _make(mav.MAVLink_mission_ack_message, sysid, compid, code, mission_type, opaque_id=opaque))

    def _request(self, s: _Station):
        cls = mav.MAVLink_mission_request_message if s.legacy else mav.MAVLink_mission_request_int_message
        return Send(s.peer, cls(s.sysid, s.compid, s.next_seq, mav.MAV_MISSION_TYPE_MISSION))

    def item_message(self, item: MissionItem, seq: int, sysid: int, compid: int, legacy: bool):
        return item_to_message(item, seq, sysid, compid, legacy, self.local_int_scale)

    def _decode(self, msg, seq: int) -> MissionItem:
        if msg.get_type() == "MISSION_ITEM_INT":
            if msg.frame in GLOBAL_FRAMES:
                x, y = msg.x * 1e-7, msg.y * 1e-7
            elif msg.frame == mav.MAV_FRAME_LOCAL_NED:
                x, y = msg.x / self.local_int_scale, msg.y / self.local_int_scale
            else:
                x, y = float(msg.x), float(msg.y)
        else:
            x, y = float(msg.x), float(msg.y)
        return MissionItem(seq, msg.frame, msg.command, float(msg.param1), float(msg.param2), float(msg.param3),
                           float(msg.param4), x, y, float(msg.z), int(msg.current), int(msg.autocontinue))

    def _check(self, item: MissionItem) -> MissionItem:
        validate_item(item)
        if _int_xy(item, self.local_int_scale) is None:  # could not be downloaded as MISSION_ITEM_INT
            bad_x = _int_xy(MissionItem(item.seq, item.frame, item.command, x=item.x), self.local_int_scale) is None
            raise MissionError(mav.MAV_MISSION_INVALID_PARAM5_X if bad_x else mav.MAV_MISSION_INVALID_PARAM6_Y,
                               f"{'x' if bad_x else 'y'} {item.x if bad_x else item.y} does not fit MISSION_ITEM_INT",
                               item.seq)
        return item

    @staticmethod
    def _mtype(msg) -> int:
        return getattr(msg, "mission_type", mav.MAV_MISSION_TYPE_MISSION) or 0

    def _for_us(self, msg) -> bool:
        ts, tc = getattr(msg, "target_system", 0), getattr(msg, "target_component", 0)
        return ts in (0, self.sysid) and tc in (0, self.compid, mav.MAV_COMP_ID_ALL)

    def _station(self, peer, src, now) -> _Station:
        s = self.stations.get(peer)
        if s is None:
            if len(self.stations) >= MAX_STATIONS:
                self._evict()
            s = self.stations[peer] = _Station(peer, *src)
        s.sysid, s.compid = src  # answers go to whoever speaks from this address now
        s.seen = now
        return s

    def _evict(self) -> None:
        """Forget the stalest station, idle ones first; never the one uploading."""
        cands = [s for s in self.stations.values() if s.state not in (UPLOADING, STORING)]
        if not cands:
            return
        victim = min(cands, key=lambda s: (s.state != IDLE, s.seen))
        del self.stations[victim.peer]

    def _remember(self, s: _Station, result: int, seq: int | None, opaque: int, now: float) -> None:
        # ACCEPTED is true for as long as that mission is in force (a station whose final ACK was lost
        # may retry much later, e.g. after its own timeouts): never answer it with ERROR meanwhile
        until = math.inf if result == mav.MAV_MISSION_ACCEPTED else now + ACK_MEMORY
        s.outcome = Outcome(result, seq, opaque, until)

    # -- input -------------------------------------------------------------------
    def receive(self, msg, peer, now: float) -> list:
        name = msg.get_type()
        handler = _HANDLERS.get(name)
        if handler is None or not self._for_us(msg):
            return []
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        mtype = self._mtype(msg)
        allowed = (mav.MAV_MISSION_TYPE_MISSION, mav.MAV_MISSION_TYPE_ALL) if name == "MISSION_CLEAR_ALL" \
            else (mav.MAV_MISSION_TYPE_MISSION,)
        if name != "MISSION_SET_CURRENT" and mtype not in allowed:
            if name == "MISSION_ACK":
                return []
            return [self._ack(peer, *src, mav.MAV_MISSION_UNSUPPORTED, mtype),
                    Status(mav.MAV_SEVERITY_WARNING, f"mission type {mtype} not supported (MISSION only)")]
        s = self._station(peer, src, now)
        if name in ("MISSION_REQUEST_INT", "MISSION_ITEM_INT"):
            s.speaks_int = True
        return handler(self, msg, s, now)

    def _begin(self, s: _Station, state: str) -> None:
        """A new transfer of this station: its last outcome no longer applies."""
        s.reset(state)
        s.outcome = None

    def _on_count(self, msg, s: _Station, now):
        up = self.upload
        if up is not None and up is not s:
            return [self._ack(s.peer, s.sysid, s.compid, mav.MAV_MISSION_DENIED),
                    Status(mav.MAV_SEVERITY_WARNING, "mission upload refused: another upload in progress")]
        if s.state == STORING:
            return [self._ack(s.peer, s.sysid, s.compid, mav.MAV_MISSION_ERROR),
                    Status(mav.MAV_SEVERITY_WARNING, "mission upload refused: the previous one is being stored")]
        if s.state == UPLOADING and s.next_seq == 0 and s.count == msg.count and not s.partial:
            s.deadline, s.retries = now + ITEM_TIMEOUT, 0  # our request was lost: ask again
            return [self._request(s)]
        if msg.count > self.max_items:
            self._begin(s, IDLE)
            return [self._ack(s.peer, s.sysid, s.compid, mav.MAV_MISSION_NO_SPACE),
                    Status(mav.MAV_SEVERITY_WARNING, f"mission refused: only {self.max_items} items are supported")]
        if msg.count == 0:
            return self._clear(s, now, via="count 0", mission_type=mav.MAV_MISSION_TYPE_MISSION)
        self._begin(s, UPLOADING)
        s.count, s.deadline = msg.count, now + ITEM_TIMEOUT
        return [self._request(s)]

    def _on_partial(self, msg, s: _Station, now):
        up = self.upload
        if up is not None and up is not s:
            return [self._ack(s.peer, s.sysid, s.compid, mav.MAV_MISSION_DENIED),
                    Status(mav.MAV_SEVERITY_WARNING, "partial update refused: another upload in progress")]
        if s.state == STORING:
            return [self._ack(s.peer, s.sysid, s.compid, mav.MAV_MISSION_ERROR)]
        start, end = msg.start_index, msg.end_index
        n = len(self.items)
        if end == -1:
            end = n - 1
        if not (0 <= start <= n and start <= end < self.max_items):
            self._begin(s, IDLE)
            return [self._ack(s.peer, s.sysid, s.compid, mav.MAV_MISSION_ERROR),
                    Status(mav.MAV_SEVERITY_WARNING, f"partial update rejected: range {msg.start_index}.."
                           f"{msg.end_index} for a mission of {n} items")]
        self._begin(s, UPLOADING)
        s.count, s.next_seq, s.start, s.partial, s.deadline = end + 1, start, start, True, now + ITEM_TIMEOUT
        return [self._request(s)]

    def _on_item(self, msg, s: _Station, now):
        if s.state != UPLOADING:
            if s.state == STORING:
                return []  # the final item again: answered once the store write is done
            o = s.outcome
            if o is not None and o.result == mav.MAV_MISSION_ACCEPTED and o.opaque_id != self.opaque_id:
                o = s.outcome = None  # that mission is no longer in force
            if o is not None and now <= o.until:
                if o.seq is None or o.seq == msg.seq:  # the GCS lost our answer: the same answer again
                    return [self._ack(s.peer, s.sysid, s.compid, o.result, opaque=o.opaque_id)]
                return []  # a stale duplicate of an item of that transfer
            if self.upload is not None:
                return [self._ack(s.peer, s.sysid, s.compid, mav.MAV_MISSION_DENIED)]
            return [self._ack(s.peer, s.sysid, s.compid, mav.MAV_MISSION_ERROR)]  # no transfer with this station
        if msg.seq != s.next_seq:
            return [self._request(s)]  # out of sequence: drop it, ask for the expected one
        s.legacy = msg.get_type() == "MISSION_ITEM"
        try:
            item = self._check(self._decode(msg, msg.seq))
        except MissionError as e:
            self._begin(s, IDLE)
            self._remember(s, e.code, msg.seq, 0, now)
            return [self._ack(s.peer, s.sysid, s.compid, e.code), Status(mav.MAV_SEVERITY_WARNING, f"mission rejected: {e}")]
        s.staged.append(item)
        s.next_seq += 1
        s.retries = 0
        if s.next_seq < s.count:
            s.deadline = now + ITEM_TIMEOUT
            return [self._request(s)]
        if s.partial:  # MISSION_WRITE_PARTIAL_LIST: replace items start..end (appending past the end)
            new = list(self.items[: s.start]) + s.staged + list(self.items[s.count:])
            new = [MissionItem(k, *astuple(it)[1:]) for k, it in enumerate(new)]
            partial = (s.start, s.count - 1)
        else:
            new, partial = s.staged, None
        new = tuple(new)
        return self._commit(s, new, plan_id(new), partial, msg.seq, mav.MAV_MISSION_TYPE_MISSION,
                            f"mission received: {len(new)} items", now)

    def _commit(self, s: _Station, items: tuple, opaque: int, partial, last_seq, mission_type, text, now):
        if self.deferred_commit:
            s.reset(STORING)
            s.pending = (items, opaque, partial, last_seq, mission_type, text)
            return [StoreMission(items, opaque, partial)]
        self.items, self.opaque_id = items, opaque
        s.reset(IDLE)
        if last_seq is not None:  # an upload (a clear has no item to answer again)
            self._remember(s, mav.MAV_MISSION_ACCEPTED, last_seq, opaque, now)
        return [self._ack(s.peer, s.sysid, s.compid, mav.MAV_MISSION_ACCEPTED, mission_type, opaque),
                MissionCommitted(items, opaque, partial), Status(mav.MAV_SEVERITY_INFO, text)]

    def commit_result(self, ok: bool, now: float | None = None, reason: str = "",
                      code: int = mav.MAV_MISSION_ERROR) -> list:
        """(deferred_commit) The store write of the last StoreMission finished: ``ok`` or failed
        (``reason`` for the ground station's STATUSTEXT; ``code`` the MAV_MISSION_RESULT to answer,
        e.g. the whole-mission check's refusal). Returns the actions to carry out now."""
        s = next((x for x in self.stations.values() if x.state == STORING), None)
        if s is None:
            return []
        items, opaque, partial, last_seq, mission_type, text = s.pending
        now = s.seen if now is None else now
        s.reset(IDLE)
        if not ok:
            if last_seq is not None:
                self._remember(s, code, last_seq, 0, now)
            why = f": {reason}" if reason else ""
            what = "NOT stored" if code == mav.MAV_MISSION_ERROR else "rejected"
            return [self._ack(s.peer, s.sysid, s.compid, code, mission_type),
                    Status(mav.MAV_SEVERITY_ERROR, f"mission {what}{why}; previous mission kept")]
        self.items, self.opaque_id = items, opaque
        if last_seq is not None:
            self._remember(s, mav.MAV_MISSION_ACCEPTED, last_seq, opaque, now)
        return [self._ack(s.peer, s.sysid, s.compid, mav.MAV_MISSION_ACCEPTED, mission_type, opaque),
                MissionChanged(items, opaque, partial), Status(mav.MAV_SEVERITY_INFO, text)]

    def _on_request_list(self, msg, s: _Station, now):
        if s.state in (UPLOADING, STORING):
            return [self._ack(s.peer, s.sysid, s.compid, mav.MAV_MISSION_DENIED)]
        self._begin(s, DOWNLOADING if self.items else IDLE)
        s.snapshot, s.snapshot_id = self.items, self.opaque_id  # served even if an upload completes meanwhile
        s.count, s.deadline = len(self.items), now + PROTOCOL_TIMEOUT
        s.last_sent = Send(s.peer, _make(mav.MAVLink_mission_count_message, s.sysid, s.compid, len(self.items),
                                         mav.MAV_MISSION_TYPE_MISSION, opaque_id=self.opaque_id))
        out = s.last_sent
        if s.state == IDLE:
            s.reset(IDLE)
        return [out]

    def _on_request(self, msg, s: _Station, now):
        if s.state in (UPLOADING, STORING):
            return [self._ack(s.peer, s.sysid, s.compid, mav.MAV_MISSION_DENIED)]
        items = s.snapshot if s.state == DOWNLOADING else self.items
        if not 0 <= msg.seq < len(items):
            s.reset(IDLE)
            return [self._ack(s.peer, s.sysid, s.compid, mav.MAV_MISSION_INVALID_SEQUENCE),
                    Status(mav.MAV_SEVERITY_WARNING, f"request for item {msg.seq}: mission has {len(items)} items")]
        legacy = msg.get_type() == "MISSION_REQUEST" and not (self.prefer_int and s.speaks_int)
        out = Send(s.peer, self.item_message(items[msg.seq], msg.seq, s.sysid, s.compid, legacy))
        if s.state == DOWNLOADING:
            s.deadline, s.retries, s.last_sent = now + PROTOCOL_TIMEOUT, 0, out
        return [out]

    def _on_ack(self, msg, s: _Station, now):
        if s.state == DOWNLOADING:
            s.reset(IDLE)  # the GCS's final ACK (or its error): the download is over
        elif s.state == UPLOADING and msg.type != mav.MAV_MISSION_ACCEPTED:
            s.reset(IDLE)  # errors are unrecoverable: staged items dropped, previous mission kept
            what = "cancelled" if msg.type == mav.MAV_MISSION_OPERATION_CANCELLED else f"aborted (MISSION_ACK {msg.type})"
            return [Status(mav.MAV_SEVERITY_INFO, f"mission upload {what} by the ground station: previous mission kept")]
        return []

    def _on_clear(self, msg, s: _Station, now):
        if self.upload is not None:
            return [self._ack(s.peer, s.sysid, s.compid, mav.MAV_MISSION_ERROR, self._mtype(msg)),
                    Status(mav.MAV_SEVERITY_WARNING, "mission clear refused: an upload is in progress")]
        return self._clear(s, now, via="clear", mission_type=self._mtype(msg))

    def _clear(self, s: _Station, now, via, mission_type):
        why = self.clear_guard()
        self._begin(s, IDLE)
        if why:
            return [self._ack(s.peer, s.sysid, s.compid, mav.MAV_MISSION_ERROR, mission_type),
                    Status(mav.MAV_SEVERITY_WARNING, f"mission clear refused: {why}")]
        return self._commit(s, (), 0, None, None, mission_type, f"mission cleared ({via})", now)

    def _on_set_current(self, msg, s: _Station, now):
        if not 0 <= msg.seq < len(self.items):
            return [Status(mav.MAV_SEVERITY_WARNING, f"MISSION_SET_CURRENT: item {msg.seq} not in the mission "
                           f"({len(self.items)} items)")]
        return [SetCurrent(msg.seq)]

    # -- time --------------------------------------------------------------------
    def tick(self, now: float) -> list:
        out = []
        for s in list(self.stations.values()):
            if s.state == IDLE:
                if (s.outcome is None or now > s.outcome.until) and now - s.seen > STATION_MEMORY:
                    del self.stations[s.peer]
                continue
            if now < s.deadline:
                continue
            if s.retries >= MAX_RETRIES:
                if s.state == UPLOADING:
                    seq = s.next_seq
                    s.reset(IDLE)
                    self._remember(s, mav.MAV_MISSION_OPERATION_CANCELLED, None, 0, now)
                    out += [self._ack(s.peer, s.sysid, s.compid, mav.MAV_MISSION_OPERATION_CANCELLED),
                            Status(mav.MAV_SEVERITY_WARNING, f"mission upload timed out at item {seq}: "
                                   "previous mission kept")]
                else:
                    s.reset(IDLE)
                continue
            s.retries += 1
            if s.state == UPLOADING:
                s.deadline = now + ITEM_TIMEOUT
                out.append(self._request(s))
            else:
                s.deadline = now + PROTOCOL_TIMEOUT
                if s.last_sent is not None:
                    out.append(s.last_sent)
        return out


_HANDLERS = {
    "MISSION_COUNT": MissionProtocol._on_count,
    "MISSION_WRITE_PARTIAL_LIST": MissionProtocol._on_partial,
    "MISSION_ITEM_INT": MissionProtocol._on_item,
    "MISSION_ITEM": MissionProtocol._on_item,
    "MISSION_REQUEST_LIST": MissionProtocol._on_request_list,
    "MISSION_REQUEST_INT": MissionProtocol._on_request,
    "MISSION_REQUEST": MissionProtocol._on_request,
    "MISSION_ACK": MissionProtocol._on_ack,
    "MISSION_CLEAR_ALL": MissionProtocol._on_clear,
    "MISSION_SET_CURRENT": MissionProtocol._on_set_current,
}
