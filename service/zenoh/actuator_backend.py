"""ZenohActuatorBackend: the service drives a vehicle's actuators over Zenoh.

Out: ``ctl/actuator_cmd`` once per ``apply`` (express, priority REAL_TIME, congestion
control DROP: a stale command is worthless, the next tick brings a fresh one).
In: ``ctl/nav_state``. Every sample is validated where it arrives, on Zenoh's thread, by
pure Python (``NavStateReceiver.offer``: no Zenoh call, no lock held for long, no I/O);
only a valid sample replaces the latest-value slot (a ring of one *after* validation: a
ring channel of one *before* it would let a flood of garbage displace the last good
state). ``read`` never waits: it looks at the slot and the clock.

``read().valid`` is False when no valid state arrived for ``state_timeout`` (0.5 s by
default), the source flags its state invalid, or the actuator side's liveliness token
``alive/actuators`` is gone (``require_actuators``). The service then zeroes thrust and
reports the failsafe; ``invalid_reason`` says why. The backend declares ``alive/mission``.

Counters (``counters``): received, accepted, duplicates, rejected by reason (size, header,
version, nan, range, old, stale, future), stale (valid -> invalid transitions of ``read``),
actuators_lost, commands sent.
"""

from __future__ import annotations

import math
import threading
import time

import numpy as np

from ..backend import ActuatorCommand, NavState
from .config import merged
from .keys import Keys
from .payloads import (ACTUATOR_CMD_TYPE, REJECT_REASONS, PayloadError, decode_nav_state, encode_actuator_cmd,
                       encoding)
from .session import release

__all__ = ["NavStateReceiver", "ZenohActuatorBackend", "command_payload"]

_ZERO6 = np.zeros(6)


def command_payload(cmd: ActuatorCommand, step: int | None = None, dt: float = 0.0) -> bytes:
    sat = cmd.saturated
    mask = sum(1 << i for i, s in enumerate(sat) if s) if len(sat) else 0
    return encode_actuator_cmd(cmd.step if step is None else step, float(cmd.t), cmd.tau, cmd.normalised,
                               cmd.command, int(cmd.mode), mask, dt)


class NavStateReceiver:
    """Validates nav_state payloads and keeps the latest valid one in ``latest``:
    ``(NavStateMsg, t_received_local, age_on_arrival)``.

    Stamp checks: a stamp older than the latest accepted one is ``old`` (replay, reordering);
    an equal one a duplicate (not a rejection: the lockstep simulator repeats its last
    sample while it waits). With a finite ``max_age``, the offset between the local clock
    and the source's stamps is tracked as its running minimum (transport delay is >= 0;
    100 ppm of clock drift allowed): a sample that arrives more than ``max_age`` later than
    the fastest one is ``stale``, one that claims to be ``max_age`` ahead is ``future``.
    After ``reset_after`` s without an accepted sample (or ``reset()``: the source's token
    came back) the stamp history is dropped, so a restarted source (its clock from 0) is
    accepted again.
    """

    DRIFT = 1e-4

    def __init__(self, max_age: float = math.inf, reset_after: float = math.inf, clock=time.monotonic):
        self.max_age, self.reset_after, self.clock = float(max_age), float(reset_after), clock
        self.latest = None
        self.received = self.accepted = self.duplicates = 0
        self.rejected = {r: 0 for r in REJECT_REASONS}
        self._offset = None
        self._t_offset = 0.0
        self._reset = False
        self._lock = threading.Lock()
        self.cond = threading.Condition(threading.Lock())  # notified on every accepted sample

    def reset(self) -> None:
        self._reset = True

    def on_sample(self, sample) -> None:
        """The Zenoh subscriber callback."""
        self.offer(sample.payload.to_bytes())

    def offer(self, data, now: float | None = None) -> bool:
        with self._lock:
            now = self.clock() if now is None else now
            self.received += 1
            try:
                m = decode_nav_state(data)
            except PayloadError as e:
                self.rejected[e.reason] += 1
                return False
            last = self.latest
            if self._reset or (last is not None and now - last[1] > self.reset_after):
                last, self._offset, self._reset = None, None, False
            if last is not None:
                if m.stamp < last[0].stamp:
                    self.rejected["old"] += 1
                    return False
                if m.stamp == last[0].stamp:
                    self.duplicates += 1
                    return False
            age = 0.0
            if math.isfinite(self.max_age):
                off = now - m.stamp
                if self._offset is None:
                    self._offset, self._t_offset = off, now
                else:
                    self._offset += self.DRIFT * (now - self._t_offset)
                    self._t_offset = now
                    if off < self._offset - self.max_age:
                        self.rejected["future"] += 1
                        return False
                    self._offset = min(self._offset, off)
                    age = off - self._offset
                    if age > self.max_age:
                        self.rejected["stale"] += 1
                        return False
            self.latest = (m, now, age)
            self.accepted += 1
        with self.cond:
            self.cond.notify_all()
        return True

    def counters(self) -> dict:
        return {"received": self.received, "accepted": self.accepted, "duplicates": self.duplicates,
                "rejected": dict(self.rejected), "rejected_total": sum(self.rejected.values())}


def _invalid_state() -> NavState:
    return NavState(0.0, np.zeros(6), np.zeros(6), math.inf, False)


class ZenohActuatorBackend:
    """Backend over Zenoh for a real vehicle (or the simulator process in real time).

    ``section``: the ``[zenoh]`` configuration (``config.ZENOH_DEFAULTS`` keys);
    ``session``: an open session to use (not closed by ``close``), else one is opened.
    """

    def __init__(self, section: dict | None = None, *, session=None, clock=time.monotonic, token: str = "mission"):
        import zenoh

        from .session import open_session

        self.cfg = c = merged(section)
        self.keys = Keys(c["prefix"])
        self.clock = clock
        self.state_timeout = float(c["state_timeout"])
        self.require_actuators = bool(c["require_actuators"])
        self._own = session is None
        self.session = open_session(c) if session is None else session
        self._closed = False
        self.rx = NavStateReceiver(c["max_age"], self.state_timeout, clock)
        self.actuators_alive = False
        self.actuators_lost = 0
        self.stale = 0
        self.sent = 0
        self._was_valid = False
        self._last_cmd: ActuatorCommand | None = None
        self.origin_shift = np.zeros(3)
        self.invalid_reason = "no state yet"
        try:
            self._pub = self.session.declare_publisher(
                self.keys.actuator_cmd, encoding=encoding(ACTUATOR_CMD_TYPE),
                congestion_control=zenoh.CongestionControl.DROP, priority=zenoh.Priority.REAL_TIME, express=bool(c["express"]))
            self._sub = self.session.declare_subscriber(self.keys.nav_state, self.rx.on_sample)
            put = zenoh.SampleKind.PUT

            def on_alive(sample):  # no Zenoh call: flags only
                alive = sample.kind == put
                if alive and not self.actuators_alive:
                    self.rx.reset()
                elif not alive and self.actuators_alive:
                    self.actuators_lost += 1
                self.actuators_alive = alive

            self._alive_sub = self.session.liveliness().declare_subscriber(self.keys.alive("actuators"), on_alive,
                                                                           history=True)
            self._token = self.session.liveliness().declare_token(self.keys.alive(token)) if token else None
        except BaseException:
            self.close()
            raise

    # -- Backend ----------------------------------------------------------------------------
    def read(self) -> NavState:
        now = self.clock()
        lt = self.rx.latest
        if lt is None:
            st, reason = _invalid_state(), "no state yet"
        else:
            m, t_recv, age0 = lt
            since = now - t_recv
            eta = np.array(m.eta)
            if self.origin_shift.any():
                eta[:3] += self.origin_shift
            reason = None
            if since > self.state_timeout:
                reason = f"no valid nav_state for {since:.2f} s (timeout {self.state_timeout:g} s)"
            elif not m.valid:
                reason = "the navigation source reports its state invalid"
            elif self.require_actuators and not self.actuators_alive:
                reason = "the actuator side's liveliness token is gone"
            st = NavState(m.stamp, eta, np.array(m.nu), age0 + since, reason is None)
        if st.valid:
            self._was_valid, self.invalid_reason = True, ""
        else:
            if self._was_valid:
                self.stale += 1
            self._was_valid, self.invalid_reason = False, reason
        return st

    def apply(self, command: ActuatorCommand) -> None:
        if self._closed:
            return
        self._last_cmd = command
        self._pub.put(command_payload(command))
        self.sent += 1

    def shift_origin(self, shift) -> None:
        """The local frame's origin moved (DO_SET_HOME): reported positions are shifted by
        ``shift`` from now on (the navigation system keeps its own origin)."""
        self.origin_shift = self.origin_shift + np.asarray(shift, float)

    def close(self) -> None:
        """Send one zero command (same actuator count), then undeclare and close."""
        if self._closed:
            return
        self._closed = True
        try:
            if self._last_cmd is not None and hasattr(self, "_pub"):
                n = len(self._last_cmd.normalised)
                z = ActuatorCommand(np.zeros(6), np.zeros(n), np.zeros(n), np.zeros(n, bool),
                                    self._last_cmd.step + 1, self._last_cmd.t, self._last_cmd.mode)
                self._pub.put(command_payload(z))
        finally:
            release(self, ("_token", "_alive_sub", "_sub", "_pub"), self.session if self._own else None)

    # -- diagnostics ------------------------------------------------------------------------
    @property
    def counters(self) -> dict:
        d = self.rx.counters()
        d.update(stale=self.stale, actuators_lost=self.actuators_lost, sent=self.sent,
                 actuators_alive=self.actuators_alive)
        return d

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
