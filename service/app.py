"""The mission-execution service: wiring of the link, the rooms and the control loop.

The rooms, each with one job: the mission *protocol* (``protocol.py``, sans
I/O), the *commander* (commands, modes, parameters; ``commander.py``, sans
I/O), mission *storage* (``mission/store.py``, written on a worker thread) and
*execution* (``executor.py``), *telemetry* encoders (``telemetry.py``), the
*loop* (``loop.py``: timing, jitter, lockstep) and the *backend* the loop
drives (``backend.py``: in-process SITL, or Zenoh). This module owns what
connects them: the stations that get telemetry, the deferred MISSION_ACK
(sent only once the mission is on disk), allocation, and the safe state.

Contract (README "Guarantees"): a MISSION_ACK(ACCEPTED) means the mission is on
disk and in force; nothing a station sends and nothing thrown inside a tick
ends the process - a tick's exception puts the vehicle in HOLD with zero thrust
and is reported (STATUSTEXT, system_status CRITICAL, log).
"""

from __future__ import annotations

import logging
import select
import time
from concurrent.futures import ThreadPoolExecutor

import numpy as np
from pymavlink.dialects.v20 import common as mav

from ..control.backstepping import rate_damping
from ..control.gains import GainError, gains_for_rate
from ..vehicle_sim import Allocation
from ..vehicle_sim.actuators import LagInverse
from . import logs
from .backend import ActuatorCommand
from .commander import AUTO, HOLD, MODE_NAMES, Broadcast, Commander, PersistHome
from .executor import Completed, Executor, ExecutionError, Fault, ItemReached, MissionLimits, Reacquired
from .mission.geodesy import Home
from .loop import Jitter, run
from .mission import MissionError
from .security import Gate, denial_reply
from .watchdog import Watchdog
from .protocol import MissionChanged, MissionProtocol, Send, SetCurrent, Status, StoreMission
from .mission.store import MissionStore, StoreError
from .telemetry import Snapshot, Telemetry, global_position
from .navigation import Navigation
from .vehicle import cruise, max_speed, roll_mode, tau_limits, tau_rate_limits, turn_radius

__all__ = ["Service", "build_gains", "GainError", "statustext_chunks", "MODE_NAMES"]

PEER_TIMEOUT = 30.0
REPEAT_TEXT_S = 1.0  # the same STATUSTEXT is sent at most once a second (refusal floods)
NAV_TIMEOUT = 0.5  # s without a valid navigation state at start before the failsafe (zero thrust until then)


def build_gains(cfg: dict, params):
    """The control gains for the configured rate and this preset (``control.gains.gains_for_rate``;
    "auto" speed and delta resolved by ``vehicle.cruise``, passive roll where the preset has no roll
    actuator) and the report."""
    c = cfg["control"]
    speed, delta = cruise(params, c, cfg["mission"]["design_current"])
    return gains_for_rate(params.lumped(), c["rate_hz"], speed=speed, delta=delta, k1=c["k1"], c_u=c["c_u"],
                          k2=c["k2"], k3=c["k3"], disturbance_bound=c["disturbance_bound"], roll=roll_mode(params))


def statustext_chunks(severity: int, text: str, text_id: int) -> list:
    """STATUSTEXT messages for ``text``: one if it fits in 50 bytes, else MAVLink 2 chunks sharing
    a nonzero ``id`` with ``chunk_seq`` 0, 1, ... (the last chunk shorter than 50 bytes, an empty
    one if the text fills its chunks exactly), as the MAVLink STATUSTEXT definition describes."""
    raw = text.encode("utf-8", errors="replace")
    if len(raw) <= 50:
        return [mav.MAVLink_statustext_message(severity, raw, 0, 0)]
    parts = [raw[i:i + 50] for i in range(0, len(raw), 50)]
    if len(parts[-1]) == 50:
        parts.append(b"")
    return [mav.MAVLink_statustext_message(severity, part, text_id, k) for k, part in enumerate(parts)]


class Service:
    def __init__(self, cfg: dict, backend, link, store: MissionStore | None = None, realtime: bool = True,
                 speedup: float = 1.0, clock=time.monotonic, params=None):
        self.cfg, self.backend, self.link = cfg, backend, link
        self.store = store or MissionStore(None)
        self.clock = clock
        self.realtime, self.speedup = realtime, speedup
        m, c, ms = cfg["mavlink"], cfg["control"], cfg["mission"]
        self.sysid, self.compid = m["sysid"], m["compid"]
        params = params if params is not None else backend.params  # the service owns the vehicle parameters
        self.params = params
        lumped = params.lumped()
        self.gains, gain_report = build_gains(cfg, params)
        for line in gain_report.splitlines():
            logs.event("gains", detail=line.strip())
        speed, _ = cruise(params, c)
        self.max_speed = max_speed(params)
        if speed > self.max_speed:
            raise GainError(f"control.speed {speed:g} m/s is above what {params.name} can hold "
                            f"({self.max_speed:.2f} m/s at 80 % of its thrust)")
        if ms["design_current"] >= speed:
            raise GainError(f"mission.design_current {ms['design_current']:g} m/s is not below the held speed "
                            f"{speed:g} m/s of {params.name}: it could not make way against that current")
        r_min = turn_radius(params, speed, ms["design_current"]) if ms["turn_radius"] == "auto" else ms["turn_radius"]
        self.limits = MissionLimits(turn_radius=r_min, max_climb_deg=ms["max_climb_deg"], spacing=ms["spacing"],
                                    acceptance=ms["acceptance_radius"], max_first_distance=ms["max_first_distance"],
                                    reacquire_max=ms["reacquire_max"], home_rule=m["home_item"],
                                    max_speed=self.max_speed)
        logs.event("mission_limits", turn_radius_m=round(r_min, 2), max_climb_deg=ms["max_climb_deg"],
                   spacing_m=ms["spacing"], max_speed=round(self.max_speed, 2))
        self.alloc = Allocation.from_params(params)
        self.lag = LagInverse(self.alloc.set) if self.alloc.model else None  # actuator-lag feed-forward
        self.period = 1.0 / c["rate_hz"]
        items, home, problem = self.store.load()
        if problem:
            logs.event("store_problem", logging.ERROR, detail=problem)
        h = cfg["home"]
        home = home or Home(h["lat"], h["lon"], h["alt"])
        nv = cfg["navigation"]
        kind = nv["estimator"] if nv["estimator"] != "auto" else ("exact" if nv["profile"] == "ideal" else "predictor")
        self.nav = Navigation(params, kind, self.period)
        try:
            limits = tau_limits(params, speed=speed)
        except ValueError:
            limits = None  # general columns: the allocation bounds tau (and reports saturation)
        self.executor = Executor(lumped, self.gains, c["disturbance_bound"], c["window"], c["planner"], self.limits,
                                 speed, limits, None if kind == "exact" else self.nav.config, roll_mode(params),
                                 tau_rate_limits(params, speed=speed),
                                 (lambda u: tau_limits(params, speed=u)) if self.alloc.model else None)
        self.executor.items, self.executor.home = items, home
        self.protocol = MissionProtocol(self.sysid, self.compid, items, m["max_items"], m["local_int_scale"],
                                        clear_guard=lambda: self.commander.clear_guard(), deferred_commit=True,
                                        prefer_int=True)
        self.tm = Telemetry(cfg["telemetry"])
        self.gate = Gate(cfg)
        self.watchdog = Watchdog()
        self.commander = Commander(self.sysid, self.compid, self.executor, home, lambda: self.protocol.items,
                                   lambda: self.state.eta, lambda: self.t, backend.shift_origin, self.tm,
                                   self.max_speed, self._param_list)
        self.peers: dict = {}
        self.max_peers = m["max_peers"]
        self.t = 0.0  # vehicle time
        self.boot = clock()
        self.jitter = Jitter()
        self.step_count = 0
        self.tau = np.zeros(6)
        self.last_alloc = self.alloc.allocate(np.zeros(6))
        self.state = backend.read()
        self._backend_failed = False
        self._nav_lost = None  # vehicle time since when no valid navigation state arrived
        self._nav_seen = False
        self._text_id = 0
        self._texts: dict = {}  # text -> last time sent
        self.running = True
        self._tm_errors: set = set()
        self._writer = ThreadPoolExecutor(max_workers=1, thread_name_prefix="store")
        self._saves: list = []  # (future, is the write of a StoreMission)
        self.zenoh_tm = self._zenoh_telemetry(cfg["zenoh"])
        self.watchdog.ready(f"listening on {link.address[0]}:{link.address[1]}")
        logs.event("service_start", sysid=self.sysid, listen=f"{link.address[0]}:{link.address[1]}",
                   rate_hz=c["rate_hz"], mission_items=len(items), home=f"{home.lat},{home.lon}")

    def _zenoh_telemetry(self, z: dict):
        """tel/* and srv/state over Zenoh (``zenoh.telemetry_enabled``), on the backend's session if it has one."""
        if not z["telemetry_enabled"]:
            return None
        from .zenoh.session import open_session
        from .zenoh.telemetry import TelemetryPublisher

        own = getattr(self.backend, "session", None) is None
        session = open_session(z) if own else self.backend.session
        return TelemetryPublisher(session, z), (session if own else None)

    def _publish_zenoh(self) -> None:
        from .zenoh.telemetry import TelemetrySnapshot

        cmd, ex = self.commander, self.executor
        d = ex.last if ex.running else None
        j = self.jitter.stats()
        self.zenoh_tm[0].publish(TelemetrySnapshot(
            self.t, self.state.eta, self.state.nu, self.tau, self.step_count, cmd.mode,
            d.d_e if d is not None else float("nan"), float(np.linalg.norm(d.eta_gamma)) if d is not None else float("nan"),
            ex.speed, np.zeros(6), j["median_ms"] / 1e3, self.period, j["overruns"], bool(cmd.fault), cmd.armed,
            mav.MAV_STATE_CRITICAL if cmd.fault else (mav.MAV_STATE_ACTIVE if cmd.armed else mav.MAV_STATE_STANDBY),
            ex.current_seq, len(self.protocol.items), cmd.fault or ""))

    @property
    def home(self) -> Home:
        return self.commander.home

    # -- outputs ------------------------------------------------------------------
    def broadcast(self, msg) -> None:
        if self.peers:
            self.link.send_many(msg, list(self.peers))  # packed once for every station

    def status(self, severity: int, text: str, peer=None) -> None:
        """A STATUSTEXT to every station, or to ``peer`` only (a refusal of its own request)."""
        now = self.clock()
        if now - self._texts.get((text, peer), -1e9) < REPEAT_TEXT_S:
            return  # the same text again within a second (e.g. a flood of refused requests): once is enough
        if len(self._texts) > 256:
            self._texts.clear()
        self._texts[(text, peer)] = now
        logs.event("statustext", logging.WARNING if severity <= mav.MAV_SEVERITY_WARNING else logging.INFO, text=text)
        self._text_id = self._text_id % 65535 + 1
        for m in statustext_chunks(severity, text, self._text_id):
            if peer is None:
                self.broadcast(m)
            else:
                self.link.send(m, peer)

    def _apply(self, actions, reply_to=None) -> None:
        """Carry out the rooms' actions; warnings answering ``reply_to``'s own request go to it alone."""
        for a in actions:
            if isinstance(a, Send):
                self.link.send(a.msg, a.peer)
            elif isinstance(a, Broadcast):
                self.broadcast(a.msg)
            elif isinstance(a, Status):
                self.status(a.severity, a.text, reply_to if a.severity == mav.MAV_SEVERITY_WARNING else None)
            elif isinstance(a, StoreMission):
                self._store_mission(a)
            elif isinstance(a, MissionChanged):
                self._mission_changed(a)
            elif isinstance(a, SetCurrent):
                self._set_current(a.seq)
            elif isinstance(a, PersistHome):
                self._saves.append((self._writer.submit(self.store.save, self.protocol.items, self.home), False))

    def _store_mission(self, a: StoreMission) -> None:
        # The whole item sequence is checked first; the file is written (and fsync'ed) on the store
        # thread so the control loop never waits for the disk; the protocol sends MISSION_ACK once
        # the write is done, so an ACCEPTED mission is always on disk and in force.
        try:
            self.executor.check(a.items, self.home)
        except MissionError as e:
            return self._apply(self.protocol.commit_result(False, self.clock(), str(e), e.code))
        self._saves.append((self._writer.submit(self.store.save, a.items, self.home), True))

    def _finish_saves(self, wait: bool = False) -> None:
        while self._saves and (wait or self._saves[0][0].done()):
            fut, commit = self._saves.pop(0)
            try:
                fut.result()
                ok, reason = True, ""
            except StoreError as e:
                ok, reason = False, str(e)
                logs.event("store_error", logging.ERROR, detail=reason)
                if not commit:
                    self.status(mav.MAV_SEVERITY_ERROR, "home NOT persisted (see log)")
            if commit:
                self._apply(self.protocol.commit_result(ok, self.clock(), reason))

    def _mission_changed(self, a: MissionChanged) -> None:
        cmd = self.commander
        try:
            text = self.executor.update_mission(a.items, self.home, self.t, self.state.eta)
        except (ExecutionError, MissionError) as e:
            text = f"mission change stopped execution: {e}"
            cmd.hold()
        if text:
            self.status(mav.MAV_SEVERITY_NOTICE, text)
        if not self.executor.running:
            if cmd.mode == AUTO:
                cmd.hold()  # the change stopped the mission: the vehicle holds, and says so
            cmd.mission_state = mav.MISSION_STATE_NOT_STARTED if a.items else mav.MISSION_STATE_NO_MISSION
            self.executor.current_seq = 0  # a new mission starts at its first item
        self.broadcast(cmd.mission_current())

    def _set_current(self, seq: int) -> None:
        err = self.executor.set_current(seq, self.t, self.state.eta)
        if err:
            self.status(mav.MAV_SEVERITY_WARNING, f"MISSION_SET_CURRENT {seq}: {err}")
        self.broadcast(self.commander.mission_current())

    def _param_list(self):
        c = self.cfg["control"]
        return [("CTRL_RATE_HZ", c["rate_hz"]), ("CTRL_U0", self.executor.speed), ("CTRL_DELTA", self.gains.delta),
                ("CTRL_K1", self.gains.k1), ("CTRL_K31", self.gains.K3[0]), ("PLAN_WINDOW", c["window"]),
                ("MIS_MAX_ITEMS", self.cfg["mavlink"]["max_items"]), ("MIS_TURN_R", self.limits.turn_radius)]

    # -- input ---------------------------------------------------------------------
    def handle(self, msg, peer, now: float) -> None:
        if getattr(msg, "target_system", 0) not in (0, self.sysid):
            return  # for another vehicle on the same link: neither answered nor counted against its sender
        v = self.gate.check(msg, peer, now)  # who may command, rate limits (security.py)
        if v.action != "allow":
            if v.action == "deny":
                for r in denial_reply(msg, v):
                    self.link.send(r, peer)
            return
        name = msg.get_type()
        if name == "HEARTBEAT":
            if msg.type != mav.MAV_TYPE_SUBMARINE or msg.get_srcSystem() != self.sysid:
                if peer not in self.peers and len(self.peers) >= self.max_peers:
                    del self.peers[min(self.peers, key=self.peers.get)]  # evict the stalest station
                self.peers[peer] = now
            return
        if name.startswith("MISSION_"):
            self._apply(self.protocol.receive(msg, peer, now), peer)
        elif name in ("COMMAND_LONG", "COMMAND_INT"):
            if msg.target_component not in (0, self.compid):
                return
            if msg.command == mav.MAV_CMD_DO_SET_HOME and self.protocol.storing:
                # its save would race the pending mission write: the station retries in a moment
                ack = mav.MAVLink_command_ack_message(msg.command, mav.MAV_RESULT_TEMPORARILY_REJECTED, 0, 0,
                                                      msg.get_srcSystem(), msg.get_srcComponent())
                return self.link.send(ack, peer)
            self._apply(self.commander.command(msg, peer), peer)
        elif name in ("PARAM_REQUEST_LIST", "PARAM_REQUEST_READ", "PARAM_SET"):
            if msg.target_system in (0, self.sysid):
                self._apply(self.commander.param(msg, peer), peer)

    # -- telemetry ----------------------------------------------------------------------
    def snapshot(self) -> Snapshot:
        cmd, ex = self.commander, self.executor
        running = ex.running
        j = self.jitter.stats()
        return Snapshot(self.t, self.state.eta, self.state.nu, self.home, cmd.armed, cmd.mode, cmd.mode_flags(),
                        cmd.fault is not None, ex.current_seq, len(self.protocol.items), cmd.mission_state,
                        cmd.mode == AUTO, ex.last if running else None,
                        ex.state.sigma if running else float("nan"),
                        float(ex.state.scalars[0]) if running else float("nan"),
                        ex.legs[ex.next_leg].ned if running and ex.next_leg < len(ex.legs) else None,
                        self.last_alloc.normalised, j,
                        min(1000, int(1000 * j["median_ms"] / 1e3 / self.period)) if self.realtime else 0,
                        self.link.bad, ex.reacquisitions, ex.saturated_ticks)

    def telemetry_tick(self, now: float) -> None:
        """Send every stream whose period has elapsed (to every registered ground station)."""
        if not self.peers:
            return
        due = self.tm.due(now)
        if not due:
            return
        snap = self.snapshot()
        for key in due:  # one stream at a time: a failing encoder never silences HEARTBEAT
            try:
                for m in self.tm.encode([key], snap):
                    self.broadcast(m)
            except Exception as e:  # a telemetry bug must not stop the control loop
                if (key, repr(e)) not in self._tm_errors:
                    self._tm_errors.add((key, repr(e)))
                    logs.event("telemetry_error", logging.ERROR, stream=key, error=repr(e))

    # -- control -----------------------------------------------------------------------
    def control_tick(self, h: float | None = None) -> None:
        """One tick: read the state once, run the law (or the hold law), allocate, apply."""
        h = self.period if h is None else h
        cmd = self.commander
        try:
            self.state = self.backend.read()
        except Exception as e:
            self._safe_state(f"backend read: {e}")
        est = self.nav.update(self.t, self.state)
        if est is not None:
            if self._nav_lost is not None and cmd.fault and cmd.fault.startswith("failsafe"):
                self.status(mav.MAV_SEVERITY_NOTICE, "vehicle state valid again: AUTO resumes the mission")
                cmd.fault = None
            self._nav_lost, self._nav_seen = None, True
        shift, jump = self.nav.corrections()
        if shift is not None or jump is not None:
            self.executor.correct(shift, jump)
        eta, nu = est if est is not None else (self.state.eta, self.state.nu)
        tau = np.zeros(6)
        if est is None:  # no usable state: no thrust; the failsafe at once (or after a start-up grace)
            self._nav_lost = self.t if self._nav_lost is None else self._nav_lost
            if cmd.flying and (self._nav_seen or self.t - self._nav_lost > NAV_TIMEOUT):
                why = getattr(self.backend, "invalid_reason", "") or f"no valid navigation state for {NAV_TIMEOUT:g} s"
                self._safe_state(f"failsafe: {why}")
        elif cmd.flying and cmd.armed:
            try:
                tau, events = self.executor.step(self.t, eta, nu, h)
            except Exception as e:  # nothing thrown inside a tick may end the process: safe state, report
                logs.event("tick_error", logging.ERROR, error=repr(e))
                tau, events = np.zeros(6), [Fault(f"internal error in the control step: {type(e).__name__}: {e}")]
            self._events(events)
            if not cmd.flying or not np.all(np.isfinite(tau)):
                tau = np.zeros(6)
        elif cmd.mode == HOLD and cmd.armed:
            # an underactuated torpedo cannot keep station: no thrust, level the vehicle
            tau = rate_damping(nu, self.executor.base_gains.fallback_rate_gain)
        self.step_count += 1
        try:
            a = self.last_alloc = self.alloc.allocate(tau, nu)  # fins: lift at the vehicle's speed
            self.tau = a.tau
            command, normalised = a.command, a.normalised
            if self.lag is not None:  # feed-forward through the actuator lags only while the law flies
                command = self.lag(a.command, h, feed_forward=cmd.flying and cmd.armed)
                normalised = self.alloc.normalise(command)
                self.tau = self.alloc.forces(self.lag.x, nu)  # what the lagged actuators deliver
            self.nav.command(self.t, self.tau)  # what the actuators deliver, saturation included
            self.backend.apply(ActuatorCommand(a.tau, command, normalised, a.saturated, self.step_count, self.t,
                                               cmd.mode))
        except Exception as e:
            self._safe_state(f"allocation/backend: {e}")

    def _events(self, events) -> None:
        cmd, ex = self.commander, self.executor
        for e in events:
            if isinstance(e, ItemReached):
                cmd.reached.append(e.seq)
                self.broadcast(mav.MAVLink_mission_item_reached_message(e.seq))
                # where it was reached (telemetry alone may be seconds of vehicle time old in lockstep)
                self.broadcast(global_position(self.snapshot()))
                self.broadcast(cmd.mission_current())
                logs.event("item_reached", seq=e.seq, t_s=round(self.t, 2), distance_m=round(e.distance, 2),
                           d_e=ex.last.d_e)
            elif isinstance(e, Reacquired):
                self.status(mav.MAV_SEVERITY_WARNING, f"path re-acquired towards item {e.seq} "
                            f"({e.count} of {self.limits.reacquire_max}): {e.reason}")
            elif isinstance(e, Fault):
                self._apply(cmd.on_fault(e.reason))
            elif isinstance(e, Completed):
                cmd.on_complete()
                self.status(mav.MAV_SEVERITY_INFO, f"mission complete: {len(cmd.reached)} items, {ex.flown:.0f} m "
                            f"in {self.t - ex.t_start:.0f} s, {ex.reacquisitions} re-acquisitions; holding")
                self.broadcast(cmd.mission_current())
                logs.event("mission_summary", items_reached=len(cmd.reached), flown_m=round(ex.flown, 1),
                           duration_s=round(self.t - ex.t_start, 1), reacquisitions=ex.reacquisitions,
                           jitter_p99_ms=self.jitter.stats()["p99_ms"])

    def tick_failed(self, e: Exception) -> None:
        """An exception escaped a tick (the loop catches it): safe state, reported."""
        logs.event("tick_error", logging.ERROR, error=repr(e))
        self._safe_state(f"internal error in the control tick: {type(e).__name__}: {e}")

    def _safe_state(self, reason: str) -> None:
        """Zero thrust, HOLD, CRITICAL, reported once per reason."""
        cmd = self.commander
        if cmd.fault != reason:
            logs.event("backend_error", logging.ERROR, error=reason)
            self.status(mav.MAV_SEVERITY_CRITICAL, f"{reason}; holding")
        cmd.fault = reason
        if cmd.mode == AUTO:
            cmd.hold()
            cmd.mission_state = mav.MISSION_STATE_PAUSED
        try:
            z = self.alloc.allocate(np.zeros(6))  # every actuator, at zero
            if self.lag is not None:
                self.lag(z.command, self.period, feed_forward=False)
            self.backend.apply(ActuatorCommand(z.tau, z.command, z.normalised, z.saturated, self.step_count, self.t,
                                               cmd.mode))
        except Exception:
            pass

    def advance(self, dt: float) -> None:
        if self._backend_failed:
            return
        try:
            self.backend.advance(dt)
        except Exception as e:  # e.g. SimulationError: the plant left its valid range
            self._backend_failed = True
            self._safe_state(f"vehicle model stopped: {e}")

    def notify_alive(self) -> None:
        """Once per tick from the loop: the systemd watchdog (a stalled loop stops notifying), Zenoh telemetry."""
        self.watchdog.ping()
        if self.zenoh_tm is not None:
            try:
                self._publish_zenoh()
            except Exception as e:  # telemetry must never stop the control loop
                if repr(e) not in self._tm_errors:
                    self._tm_errors.add(repr(e))
                    logs.event("telemetry_error", logging.ERROR, streams="zenoh", error=repr(e))

    # -- main loop -----------------------------------------------------------------------
    def poll(self, timeout: float) -> None:
        r, _, _ = select.select([self.link], [], [], max(0.0, timeout))
        if r:
            now = self.clock()
            for msg, peer in self.link.receive():
                try:
                    self.handle(msg, peer, now)
                except Exception as e:  # a bad message must never stop the vehicle
                    logs.event("handler_error", logging.ERROR, msg=msg.get_type(), error=repr(e))
        self._apply(self.protocol.tick(self.clock()))
        self._finish_saves()
        now = self.clock()
        for p in [p for p, t in self.peers.items() if now - t > PEER_TIMEOUT]:
            del self.peers[p]

    def run(self, until=None, max_sim_time: float | None = None) -> None:
        run(self, until, max_sim_time)

    def shutdown(self) -> None:
        """Stop thrust, persist, close the link."""
        self.watchdog.stopping()
        self.running = False
        self.executor.stop()
        try:
            self.backend.close()
        except Exception as e:
            logs.event("backend_error", logging.ERROR, error=repr(e))
        if self.zenoh_tm is not None:
            self.zenoh_tm[0].close()
            if self.zenoh_tm[1] is not None:
                self.zenoh_tm[1].close()
        self._finish_saves(wait=True)
        self._writer.shutdown(wait=True)
        try:
            self.store.save(self.protocol.items, self.home)
        except StoreError as e:
            logs.event("store_error", logging.ERROR, detail=str(e))
        j = self.jitter.stats()
        logs.event("service_stop", t_s=round(self.t, 2), jitter_median_ms=j["median_ms"], jitter_p99_ms=j["p99_ms"],
                   jitter_max_ms=j["max_ms"], jitter_worst_at_s=round(self.jitter.worst_at, 2),
                   overruns=j["overruns"], rx=self.link.rx, tx=self.link.tx, bad=self.link.bad)
        self.link.close()
