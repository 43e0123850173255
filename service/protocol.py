"""MAVLink mission microservice as a sans-I/O state machine (cf. h11).

Feed it decoded messages with the sender and the current time (``receive``),
and call ``tick(now)`` for timeouts; it returns actions: messages to send and
mission events to carry out. No sockets, no sleeping, no clock of its own, so
the same core serves the UDP link, the tests and a simulated lossy link.

Behaviour (MAVLink mission protocol, with the choices of PX4 where the spec
leaves room; spec and pitfalls in shared/design/mavlink-zenoh-notes.md):

* Upload MISSION_COUNT -> MISSION_REQUEST_INT(seq) -> MISSION_ITEM_INT ... ->
  MISSION_ACK(ACCEPTED, opaque_id). A GCS answering with the legacy
  MISSION_ITEM is served with legacy MISSION_REQUESTs from then on.
* Atomic: items are staged and committed (``MissionCommitted``) only after the
  last one is accepted; any error or cancellation leaves the mission as it was.
* Out-of-sequence items are dropped and the expected one re-requested. No item
  within 250 ms: re-request, at most 5 times, then MISSION_ACK
  (OPERATION_CANCELLED) and idle. Download waits 1500 ms per GCS request.
* A repeated final item after completion re-sends the ACK (GCS lost it).
* Refusals use the protocol's codes: UNSUPPORTED (mission_type other than
  MISSION, or command), UNSUPPORTED_FRAME, INVALID_PARAMx, NO_SPACE,
  INVALID_SEQUENCE, DENIED (another GCS is uploading), ERROR.
* MISSION_ITEM_INT x/y: degrees * 1e7 for global frames; for MAV_FRAME_LOCAL_NED
  metres * ``local_int_scale`` (1e4 as the spec says; MAVProxy and
  QGroundControl send 1e7, set the option for them).
"""

from __future__ import annotations

import zlib
from dataclasses import astuple, dataclass, field
from typing import Callable, Hashable

from pymavlink.dialects.v20 import common as mav

from .mission import GLOBAL_FRAMES, MissionError, MissionItem, validate_item

__all__ = ["MissionProtocol", "item_to_message", "Send", "MissionCommitted", "SetCurrent", "Status", "plan_id",
           "ITEM_TIMEOUT", "PROTOCOL_TIMEOUT", "MAX_RETRIES"]

ITEM_TIMEOUT = 0.25  # s, vehicle waiting for an item (spec; QGC _retryTimeoutMilliseconds)
PROTOCOL_TIMEOUT = 1.5  # s, waiting for the GCS's next request during download (spec default)
MAX_RETRIES = 5
ACK_MEMORY = 5.0  # s during which a repeated final item re-sends the ACK


@dataclass(frozen=True)
class Send:
    peer: Hashable
    msg: object


@dataclass(frozen=True)
class MissionCommitted:
    """A complete upload was accepted: the new mission (or a partial update of it)."""

    items: tuple
    opaque_id: int
    partial: tuple | None = None  # (start, end) for MISSION_WRITE_PARTIAL_LIST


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


def item_to_message(item: MissionItem, seq: int, sysid: int, compid: int, legacy: bool = False,
                    local_int_scale: float = 1e4):
    """MISSION_ITEM_INT (or legacy MISSION_ITEM) for an item; the x/y encoding of the module docstring."""
    if legacy:
        return mav.MAVLink_mission_item_message(sysid, compid, seq, item.frame, item.command, item.current,
                                                item.autocontinue, item.param1, item.param2, item.param3,
                                                item.param4, item.x, item.y, item.z, mav.MAV_MISSION_TYPE_MISSION)
    if item.frame in GLOBAL_FRAMES:
        x, y = round(item.x * 1e7), round(item.y * 1e7)
    elif item.frame == mav.MAV_FRAME_LOCAL_NED:
        x, y = round(item.x * local_int_scale), round(item.y * local_int_scale)
    else:
        x, y = round(item.x), round(item.y)
    return mav.MAVLink_mission_item_int_message(sysid, compid, seq, item.frame, item.command, item.current,
                                                item.autocontinue, item.param1, item.param2, item.param3,
                                                item.param4, x, y, item.z, mav.MAV_MISSION_TYPE_MISSION)


@dataclass
class _Transfer:
    kind: str  # "upload" or "download"
    peer: Hashable
    sysid: int
    compid: int
    count: int = 0
    next_seq: int = 0
    staged: list = field(default_factory=list)
    deadline: float = 0.0
    retries: int = 0
    legacy: bool = False
    start: int = 0  # partial upload: first index
    partial: bool = False
    last_sent: object = None


class MissionProtocol:
    def __init__(self, sysid: int = 1, compid: int = 1, items=(), max_items: int = 1000,
                 local_int_scale: float = 1e4, clear_guard: Callable[[], str | None] | None = None):
        self.sysid, self.compid = sysid, compid
        self.items: tuple[MissionItem, ...] = tuple(items)
        self.opaque_id = plan_id(self.items) if self.items else 0
        self.max_items = max_items
        self.local_int_scale = local_int_scale
        self.clear_guard = clear_guard or (lambda: None)
        self.transfer: _Transfer | None = None
        self._done: tuple | None = None  # (peer, count, until) of the last completed upload
        self._cancelled: tuple | None = None  # (peer, until) of the last upload we cancelled

    # -- helpers -----------------------------------------------------------------
    def _ack(self, peer, sysid, compid, code, mission_type=mav.MAV_MISSION_TYPE_MISSION, opaque=0):
        return Send(peer, _make(mav.MAVLink_mission_ack_message, sysid, compid, code, mission_type, opaque_id=opaque))

    def _request(self, t: _Transfer):
        cls = mav.MAVLink_mission_request_message if t.legacy else mav.MAVLink_mission_request_int_message
        return Send(t.peer, cls(t.sysid, t.compid, t.next_seq, mav.MAV_MISSION_TYPE_MISSION))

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

    @staticmethod
    def _mtype(msg) -> int:
        return getattr(msg, "mission_type", mav.MAV_MISSION_TYPE_MISSION) or 0

    def _for_us(self, msg) -> bool:
        ts, tc = getattr(msg, "target_system", 0), getattr(msg, "target_component", 0)
        return ts in (0, self.sysid) and tc in (0, self.compid, mav.MAV_COMP_ID_ALL)

    # -- input -------------------------------------------------------------------
    def receive(self, msg, peer, now: float) -> list:
        name = msg.get_type()
        handler = _HANDLERS.get(name)
        if handler is None or not self._for_us(msg):
            return []
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        if name != "MISSION_SET_CURRENT" and self._mtype(msg) != mav.MAV_MISSION_TYPE_MISSION:
            if name in ("MISSION_ACK",):
                return []
            return [self._ack(peer, *src, mav.MAV_MISSION_UNSUPPORTED, self._mtype(msg)),
                    Status(mav.MAV_SEVERITY_WARNING, f"mission type {self._mtype(msg)} not supported (MISSION only)")]
        return handler(self, msg, peer, src, now)

    def _on_count(self, msg, peer, src, now):
        t = self.transfer
        if t is not None and t.kind == "upload" and t.peer != peer:
            return [self._ack(peer, *src, mav.MAV_MISSION_DENIED),
                    Status(mav.MAV_SEVERITY_WARNING, "mission upload refused: another upload in progress")]
        if t is not None and t.kind == "upload" and t.next_seq == 0 and t.count == msg.count and not t.partial:
            t.deadline, t.retries = now + ITEM_TIMEOUT, 0  # our request was lost: ask again
            return [self._request(t)]
        if msg.count > self.max_items:
            self.transfer = None
            return [self._ack(peer, *src, mav.MAV_MISSION_NO_SPACE),
                    Status(mav.MAV_SEVERITY_WARNING, f"mission refused: only {self.max_items} items are supported")]
        if msg.count == 0:
            return self._clear(peer, src, via="count 0")
        self.transfer = _Transfer("upload", peer, *src, count=msg.count, deadline=now + ITEM_TIMEOUT)
        return [self._request(self.transfer)]

    def _on_partial(self, msg, peer, src, now):
        t = self.transfer
        if t is not None and t.peer != peer:
            return [self._ack(peer, *src, mav.MAV_MISSION_DENIED)]
        start, end = msg.start_index, msg.end_index
        n = len(self.items)
        if end == -1:
            end = n - 1
        if not (0 <= start <= n and start <= end < self.max_items):
            return [self._ack(peer, *src, mav.MAV_MISSION_ERROR),
                    Status(mav.MAV_SEVERITY_WARNING, f"partial update rejected: range {msg.start_index}..{msg.end_index} "
                           f"for a mission of {n} items")]
        self.transfer = _Transfer("upload", peer, *src, count=end + 1, next_seq=start, start=start, partial=True,
                                  deadline=now + ITEM_TIMEOUT)
        return [self._request(self.transfer)]

    def _on_item(self, msg, peer, src, now):
        t = self.transfer
        if t is None or t.kind != "upload" or t.peer != peer:
            c = self._cancelled
            if t is None and c is not None and c[0] == peer and now <= c[1]:
                return [self._ack(peer, *src, mav.MAV_MISSION_OPERATION_CANCELLED)]  # we gave up; say so again
            d = self._done
            if d is not None and d[0] == peer and now <= d[2]:
                if msg.seq == d[1] - 1:  # the GCS lost our final ACK
                    return [self._ack(peer, *src, mav.MAV_MISSION_ACCEPTED, opaque=self.opaque_id)]
                return []  # a stale duplicate of an item of the completed upload
            return [self._ack(peer, *src, mav.MAV_MISSION_ERROR)] if t is None else []
        if msg.seq != t.next_seq:
            return [self._request(t)]  # out of sequence: drop it, ask for the expected one
        t.legacy = msg.get_type() == "MISSION_ITEM"
        try:
            item = validate_item(self._decode(msg, msg.seq))
        except MissionError as e:
            self.transfer = None
            return [self._ack(peer, *src, e.code), Status(mav.MAV_SEVERITY_WARNING, f"mission rejected: {e}")]
        t.staged.append(item)
        t.next_seq += 1
        t.retries = 0
        if t.next_seq < t.count:
            t.deadline = now + ITEM_TIMEOUT
            return [self._request(t)]
        self.transfer = None
        if t.partial:  # MISSION_WRITE_PARTIAL_LIST: replace items start..end (appending past the end)
            new = list(self.items[: t.start]) + t.staged + list(self.items[t.count:])
            new = [MissionItem(k, *astuple(it)[1:]) for k, it in enumerate(new)]
            partial = (t.start, t.count - 1)
        else:
            new, partial = t.staged, None
        self.items = tuple(new)
        self.opaque_id = plan_id(self.items)
        self._done = (peer, t.count, now + ACK_MEMORY)
        return [self._ack(peer, *src, mav.MAV_MISSION_ACCEPTED, opaque=self.opaque_id),
                MissionCommitted(self.items, self.opaque_id, partial),
                Status(mav.MAV_SEVERITY_INFO, f"mission received: {len(self.items)} items")]

    def _on_request_list(self, msg, peer, src, now):
        if self.transfer is not None and self.transfer.kind == "upload":
            return [self._ack(peer, *src, mav.MAV_MISSION_DENIED)]
        t = _Transfer("download", peer, *src, count=len(self.items), deadline=now + PROTOCOL_TIMEOUT)
        self.transfer = t if self.items else None
        t.last_sent = Send(peer, _make(mav.MAVLink_mission_count_message, *src, len(self.items),
                                       mav.MAV_MISSION_TYPE_MISSION, opaque_id=self.opaque_id))
        return [t.last_sent]

    def _on_request(self, msg, peer, src, now):
        t = self.transfer
        if t is not None and t.kind == "upload":
            return [self._ack(peer, *src, mav.MAV_MISSION_DENIED)]
        if not 0 <= msg.seq < len(self.items):
            return [self._ack(peer, *src, mav.MAV_MISSION_INVALID_SEQUENCE),
                    Status(mav.MAV_SEVERITY_WARNING, f"request for item {msg.seq}: mission has {len(self.items)} items")]
        legacy = msg.get_type() == "MISSION_REQUEST"
        out = Send(peer, self.item_message(self.items[msg.seq], msg.seq, *src, legacy))
        if t is not None and t.peer == peer:
            t.deadline, t.retries, t.last_sent = now + PROTOCOL_TIMEOUT, 0, out
        return [out]

    def _on_ack(self, msg, peer, src, now):
        t = self.transfer
        if t is not None and t.kind == "download" and t.peer == peer:
            self.transfer = None
        elif t is not None and t.kind == "upload" and t.peer == peer and msg.type == mav.MAV_MISSION_OPERATION_CANCELLED:
            self.transfer = None
            return [Status(mav.MAV_SEVERITY_INFO, "mission upload cancelled by the ground station")]
        return []

    def _on_clear(self, msg, peer, src, now):
        if self.transfer is not None and self.transfer.kind == "upload":
            return [self._ack(peer, *src, mav.MAV_MISSION_ERROR)]
        return self._clear(peer, src, via="clear")

    def _clear(self, peer, src, via):
        why = self.clear_guard()
        if why:
            return [self._ack(peer, *src, mav.MAV_MISSION_ERROR), Status(mav.MAV_SEVERITY_WARNING, f"mission clear refused: {why}")]
        self.transfer = None
        self.items, self.opaque_id = (), 0
        return [self._ack(peer, *src, mav.MAV_MISSION_ACCEPTED), MissionCommitted((), 0),
                Status(mav.MAV_SEVERITY_INFO, f"mission cleared ({via})")]

    def _on_set_current(self, msg, peer, src, now):
        if not 0 <= msg.seq < len(self.items):
            return [Status(mav.MAV_SEVERITY_WARNING, f"MISSION_SET_CURRENT: item {msg.seq} not in the mission "
                           f"({len(self.items)} items)")]
        return [SetCurrent(msg.seq)]

    # -- time --------------------------------------------------------------------
    def tick(self, now: float) -> list:
        t = self.transfer
        if t is None or now < t.deadline:
            return []
        if t.retries >= MAX_RETRIES:
            self.transfer = None
            if t.kind == "upload":
                self._cancelled = (t.peer, now + ACK_MEMORY)
                return [self._ack(t.peer, t.sysid, t.compid, mav.MAV_MISSION_OPERATION_CANCELLED),
                        Status(mav.MAV_SEVERITY_WARNING, f"mission upload timed out at item {t.next_seq}: "
                               "previous mission kept")]
            return []
        t.retries += 1
        if t.kind == "upload":
            t.deadline = now + ITEM_TIMEOUT
            return [self._request(t)]
        t.deadline = now + PROTOCOL_TIMEOUT
        return [t.last_sent] if t.last_sent is not None else []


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
