"""Who may command the vehicle: message classes, allow-lists, one writer at a time, bounded work per source.

Pure (no sockets, no clock of its own): ``Gate(config).check(msg, peer, now)``
returns a :class:`Verdict`; the service calls it for every received message
before dispatching and acts on ``verdict.action``:

* ``"allow"``: handle the message as usual;
* ``"deny"``: do not handle it; send the messages ``denial_reply(msg, verdict, ...)``
  returns (MISSION_ACK ``MAV_MISSION_DENIED`` for mission writes, COMMAND_ACK
  ``MAV_RESULT_DENIED`` for commands, a STATUSTEXT to that station for
  MISSION_SET_CURRENT, which has no ACK; nothing for PARAM_SET and the rest);
* ``"drop"``: do not handle it and do not answer (over a rate limit, unsigned where
  signing is required, the denial-reply budget of that source spent).

Classes (``classify``): *reads* are messages that cannot change the vehicle
(HEARTBEAT - it registers the station for telemetry -, mission downloads and
their ACK, parameter reads, PING/TIMESYNC/RADIO_STATUS and the read-only commands
REQUEST_MESSAGE, REQUEST_AUTOPILOT_CAPABILITIES, GET_HOME_POSITION); everything
else is a *write* (mission uploads, partial writes, clears, MISSION_SET_CURRENT,
every other COMMAND_LONG / COMMAND_INT including SET_MESSAGE_INTERVAL, PARAM_SET,
and any message not listed).

Writes need: a source system id in ``allow_sysids`` (when the list is not empty;
system id 0 is never a valid sender), a source address in one of the
``allow_sources`` networks (CIDR, when not empty), and the write lock: the first
allowed station that writes holds it; any traffic of its own (same system id,
address and port) renews it; it lapses ``write_lock_s`` seconds after the
holder's last packet (0 = no lock). Other stations keep reading. With
``stop_bypasses_lock`` any allowed station may stop the vehicle while another
holds the lock (DO_SET_MODE to HOLD, disarm, DO_PAUSE_CONTINUE hold) without
taking the lock.

Rate limits are token buckets per source *host* (``[count, seconds]``: at most
``count`` in any ``seconds``, refilled evenly): ``mission_download``
(MISSION_REQUEST_LIST), ``param_list`` (PARAM_REQUEST_LIST), ``request_message``
(the read-only commands), ``statustext`` (the service asks ``allow_answer`` before
a STATUSTEXT caused by one station's request) and ``deny_reply`` (answers to
denied writes). Every refusal is counted in ``counts`` and logged once per
source and reason per minute.
"""

from __future__ import annotations

import ipaddress
import logging
from collections import Counter, OrderedDict
from dataclasses import dataclass

from pymavlink.dialects.v20 import common as mav

from . import logs

__all__ = ["Gate", "Verdict", "classify", "rate_kind", "mark_signed", "is_signed", "denial_reply",
           "READ_MESSAGES", "READ_COMMANDS", "MISSION_WRITES"]

HOLD_MODE = 16
READ_MESSAGES = frozenset({
    "HEARTBEAT", "MISSION_REQUEST_LIST", "MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_REQUEST_PARTIAL_LIST",
    "MISSION_ACK", "PARAM_REQUEST_LIST", "PARAM_REQUEST_READ", "PING", "TIMESYNC", "RADIO_STATUS",
})
READ_COMMANDS = frozenset({mav.MAV_CMD_REQUEST_MESSAGE, mav.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES,
                           mav.MAV_CMD_GET_HOME_POSITION})
MISSION_WRITES = frozenset({"MISSION_COUNT", "MISSION_ITEM", "MISSION_ITEM_INT", "MISSION_WRITE_PARTIAL_LIST",
                            "MISSION_CLEAR_ALL"})
_RATE_KIND = {"MISSION_REQUEST_LIST": "mission_download", "PARAM_REQUEST_LIST": "param_list"}
_LOG_EVERY = 60.0
_MAX_SOURCES = 1024


def mark_signed(msg) -> None:
    """Set by the link on a message whose signature and timestamp it verified."""
    msg._auvm_signed = True


def is_signed(msg) -> bool:
    return getattr(msg, "_auvm_signed", False)


def _is_command(name: str) -> bool:
    return name in ("COMMAND_LONG", "COMMAND_INT")


def classify(msg) -> str:
    """"read" or "write" (anything not explicitly a read is a write)."""
    name = msg.get_type()
    if name in READ_MESSAGES:
        return "read"
    if _is_command(name) and msg.command in READ_COMMANDS:
        return "read"
    return "write"


def rate_kind(msg) -> str | None:
    """The rate-limit bucket a read is charged to, if any."""
    name = msg.get_type()
    if _is_command(name) and msg.command in READ_COMMANDS:
        return "request_message"
    return _RATE_KIND.get(name)


def _is_stop(msg) -> bool:
    """Commands that stop the vehicle: HOLD, disarm, pause."""
    name = msg.get_type()
    if not _is_command(name):
        return False
    c, p1 = msg.command, msg.param1
    if c == mav.MAV_CMD_DO_SET_MODE:
        return msg.param2 == HOLD_MODE
    if c == mav.MAV_CMD_COMPONENT_ARM_DISARM:
        return p1 == 0
    if c == mav.MAV_CMD_DO_PAUSE_CONTINUE:
        return p1 == 0
    return False


@dataclass(frozen=True)
class Verdict:
    action: str          # "allow" | "deny" | "drop"
    reason: str = ""
    kind: str = "read"   # "read" | "write"

    @property
    def allowed(self) -> bool:
        return self.action == "allow"


ALLOW_READ = Verdict("allow", "", "read")
ALLOW_WRITE = Verdict("allow", "", "write")


class _Bucket:
    __slots__ = ("tokens", "t")

    def __init__(self, tokens: float, t: float):
        self.tokens, self.t = tokens, t


class Gate:
    """Per-message admission: see the module docstring. ``config`` is the whole service
    configuration (``[security]`` and ``[mavlink]`` tables, defaults in security_config)."""

    def __init__(self, config: dict, log=logs.event):
        sec = config.get("security", {})
        mv = config.get("mavlink", {})
        self.allow_sysids = frozenset(int(s) for s in sec.get("allow_sysids", []))
        self.allow_sources = tuple(ipaddress.ip_network(s, strict=False) for s in sec.get("allow_sources", []))
        self.write_lock_s = float(sec.get("write_lock_s", 10.0))
        self.stop_bypasses_lock = bool(sec.get("stop_bypasses_lock", True))
        self.rates = {k: (float(v[0]), float(v[1])) for k, v in sec.get("rate_limits", {}).items()}
        self.require_signed = mv.get("signing", "off") == "require"
        self.allow_unsigned_reads = bool(mv.get("allow_unsigned_reads", False))
        self.own = (int(mv.get("sysid", 1)), int(mv.get("compid", 1)))
        self.lock: tuple | None = None   # (sysid, peer)
        self.lock_seen = 0.0
        self._buckets: OrderedDict = OrderedDict()
        self._logged: OrderedDict = OrderedDict()
        self.counts: Counter = Counter()
        self._log = log

    # -- helpers ---------------------------------------------------------------------
    def _source_ok(self, host: str) -> bool:
        if not self.allow_sources:
            return True
        try:
            a = ipaddress.ip_address(host)
        except ValueError:
            return False
        return any(a in n for n in self.allow_sources if n.version == a.version)

    def _take(self, host: str, kind: str, now: float) -> bool:
        """One token from the (host, kind) bucket; True if there was one (or no limit is configured)."""
        lim = self.rates.get(kind)
        if lim is None or lim[0] <= 0:
            return lim is None
        count, per = lim
        key = (host, kind)
        b = self._buckets.get(key)
        if b is None:
            b = _Bucket(count, now)
            self._buckets[key] = b
            if len(self._buckets) > _MAX_SOURCES:
                self._buckets.popitem(last=False)
        else:
            self._buckets.move_to_end(key)
            b.tokens = min(count, b.tokens + max(0.0, now - b.t) * count / per)
            b.t = now
        if b.tokens >= 1.0:
            b.tokens -= 1.0
            return True
        return False

    def _refuse(self, action: str, reason: str, kind: str, msg, peer, now: float, tag: str) -> Verdict:
        self.counts[tag] += 1
        key = (peer[0], tag)
        last = self._logged.get(key)
        if last is None or now - last >= _LOG_EVERY:
            self._logged[key] = now
            self._logged.move_to_end(key)
            if len(self._logged) > _MAX_SOURCES:
                self._logged.popitem(last=False)
            self._log("gate_" + action, logging.WARNING, source=f"{peer[0]}:{peer[1]}", sysid=msg.get_srcSystem(),
                      msg=msg.get_type(), reason=reason, total=self.counts[tag],
                      note="logged once per source and reason per minute")
        return Verdict(action, reason, kind)

    def lock_holder(self, now: float):
        """(sysid, peer) holding the write lock, or None."""
        if self.lock is not None and now - self.lock_seen > self.write_lock_s:
            self.lock = None
        return self.lock

    # -- the check ---------------------------------------------------------------------
    def check(self, msg, peer, now: float) -> Verdict:
        kind = classify(msg)
        sysid = msg.get_srcSystem()
        ident = (sysid, peer)
        holder = self.lock_holder(now) if self.write_lock_s > 0 else None
        signed = is_signed(msg)
        if holder == ident and (signed or not self.require_signed):
            self.lock_seen = now  # the holder's traffic renews the lock
        if self.require_signed and not signed and (kind == "write" or not self.allow_unsigned_reads):
            return self._refuse("drop", "unsigned message where signing is required", kind, msg, peer, now,
                                "unsigned")
        if kind == "read":
            rk = rate_kind(msg)
            if rk and not self._take(peer[0], rk, now):
                return self._refuse("drop", f"rate limit {rk}", kind, msg, peer, now, f"rate_{rk}")
            return ALLOW_READ
        reason, tag = None, None
        if sysid == 0:
            reason, tag = "source system id 0 may not write", "sysid"
        elif (sysid, msg.get_srcComponent()) == self.own:
            reason, tag = "message claims the vehicle's own id", "own_id"
        elif self.allow_sysids and sysid not in self.allow_sysids:
            reason, tag = f"system id {sysid} not in security.allow_sysids", "sysid"
        elif not self._source_ok(peer[0]):
            reason, tag = f"source {peer[0]} not in security.allow_sources", "source"
        elif self.write_lock_s > 0 and holder is not None and holder != ident:
            if not (self.stop_bypasses_lock and _is_stop(msg)):
                left = self.write_lock_s - (now - self.lock_seen)
                reason = (f"write lock held by system {holder[0]} at {holder[1][0]}:{holder[1][1]} "
                          f"(lapses {left:.1f} s after its last packet)")
                tag = "locked"
        if reason is None:
            if self.write_lock_s > 0 and holder is None and not _is_stop(msg):
                self.lock, self.lock_seen = ident, now
                self._log("gate_lock", logging.INFO, holder=f"{peer[0]}:{peer[1]}", sysid=sysid, msg=msg.get_type())
            return ALLOW_WRITE
        if not self._take(peer[0], "deny_reply", now):
            return self._refuse("drop", reason + " (reply budget spent)", kind, msg, peer, now, tag)
        return self._refuse("deny", reason, kind, msg, peer, now, tag)

    def allow_answer(self, peer, now: float, kind: str = "statustext") -> bool:
        """May the service send ``peer`` another answer of ``kind`` (rate limit per source host)?"""
        ok = self._take(peer[0], kind, now)
        if not ok:
            self.counts[f"rate_{kind}"] += 1
        return ok


def denial_reply(msg, verdict: Verdict) -> list:
    """The answer to a denied message (send each to the peer it came from; the link packs it with our ids)."""
    name = msg.get_type()
    ts, tc = msg.get_srcSystem(), msg.get_srcComponent()
    if name in MISSION_WRITES:
        return [mav.MAVLink_mission_ack_message(ts, tc, mav.MAV_MISSION_DENIED, getattr(msg, "mission_type", 0))]
    if _is_command(name):
        return [mav.MAVLink_command_ack_message(msg.command, mav.MAV_RESULT_DENIED, 0, 0, ts, tc)]
    if name == "MISSION_SET_CURRENT":
        text = f"MISSION_SET_CURRENT denied: {verdict.reason}".encode()[:50]
        return [mav.MAVLink_statustext_message(mav.MAV_SEVERITY_WARNING, text, 0, 0)]
    return []
