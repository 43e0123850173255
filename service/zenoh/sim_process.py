"""The simulator as its own process, and the lockstep client the service uses to drive it.

``SimProcess`` runs vehicle_sim behind Zenoh: it subscribes ``ctl/actuator_cmd``, publishes
``ctl/nav_state`` through the navigation model (``vehicle_sim.navigation.NavModel``: the
profile's rate, noise, latency and fix jumps; "ideal" = the exact state at every step) and
``sim/clock``, and declares ``alive/sim`` and ``alive/actuators`` (in SITL it stands in for
the thruster driver).

Lockstep (the frame-count scheme of ArduPilot's SITL JSON interface): the simulator
publishes ``sim/clock`` (step k, time, dt) and waits; the client answers with the
``actuator_cmd`` carrying step k and the dt to take; the simulator advances only on a match
(other steps are counted in ``rejected``), publishes the nav_state of step k+1 (when the
navigation model delivers one) and then the clock of step k+1. While it waits it repeats its
last nav_state and clock every 50 ms (a late or restarted client finds it; a lost sample is
recovered). The plant *is* a ``service.sitl.SitlBackend`` (``ceil(dt / plant_step)`` RK steps
with the command's tau held, or its per-actuator commands through the actuator models of a
preset such as remus100; a command for another actuator count is rejected), so ``sitl`` as two
processes gives the in-process trajectory bit for bit (float64 on the wire, ideal nav).

Real time: the plant advances by ``sim_rt_step`` per wall-clock step with the latest valid
command; a **watchdog** zeroes thrust when no command arrived for ``sim_watchdog`` s or the
mission service's liveliness token is gone, as a thruster driver must.

``ZenohSimBackend`` is the service's side of lockstep: ``apply`` holds the command,
``advance(dt)`` sends it for the simulator's current step and waits (at most
``lockstep_timeout``, resending every 50 ms) for the next clock and its nav_state.

Run: ``auvmission vehicle-sim --zenoh [--config FILE] [--lockstep] [--nav PROFILE]`` or
``python -m auvmission.service.zenoh.sim_process`` (same options).
"""

from __future__ import annotations

import argparse
import logging
import math
import signal
import sys
import threading
import time
import tomllib
from pathlib import Path

import numpy as np

from ..backend import ActuatorCommand, NavState
from .actuator_backend import NavStateReceiver, command_payload
from .config import merged
from .keys import Keys
from .payloads import (ACTUATOR_CMD_TYPE, NAV_STATE_TYPE, SIM_CLOCK_TYPE, ActuatorCmdMsg, PayloadError,
                       decode_actuator_cmd, decode_sim_clock, encode_nav_state, encode_sim_clock, encoding)
from .session import release

__all__ = ["SimProcess", "ZenohSimBackend", "load_sim_config", "make_plant", "main"]

log = logging.getLogger("auvmission.zenoh.sim")
REPEAT_S = 0.05


def load_sim_config(path: str | None = None, overrides=()) -> dict:
    """The service TOML (its [vehicle], [sitl] and [zenoh] sections matter here), defaults filled."""
    from ..config import load_config

    data: dict = {}
    if path:
        data = tomllib.loads(Path(path).read_text(encoding="utf-8"))
    zen = dict(data.pop("zenoh", {}) or {})
    for o in overrides:
        zen.update(o)
    cfg = load_config(None, [data] if data else [])
    cfg["zenoh"] = merged(zen)
    return cfg


def make_plant(preset: str, sitl: dict):
    """The plant exactly as the in-process SITL builds it (service.sitl.SitlBackend: at rest in the
    water, actuator models stepped with the per-actuator commands where the preset has them)."""
    from ...vehicle_sim import load_preset
    from ..sitl import SitlBackend

    return SitlBackend(load_preset(preset), sitl["integrator"], float(sitl["plant_step"]), sitl["disturbance"],
                       sitl["current"], sitl["start"])


class SimProcess:
    def __init__(self, cfg: dict, lockstep: bool = False, nav: str | None = None, nav_seed: int | None = None):
        from ...vehicle_sim.navigation import NavModel

        self.cfg = cfg
        self.z = z = cfg["zenoh"]
        self.keys = Keys(z["prefix"])
        self.lockstep = lockstep
        s = cfg["sitl"]
        self.plant = make_plant(cfg["vehicle"]["preset"], s)
        self.sim = self.plant.sim
        nv = cfg["navigation"]  # the same [navigation] section the in-process SITL reads
        self.nav = NavModel(nav or nv["profile"], nv["seed"] if nav_seed is None else nav_seed)
        self.step = 0
        self.rejected = 0
        self.watchdog_trips = 0
        self.nav_step = 0
        self.running = True
        self._cond = threading.Condition()
        self._want = 0
        self._matched = None  # lockstep: the command for step _want
        self._latest = None  # real time: (ActuatorCmdMsg, t_received)
        self._mission_alive = False

    # -- callbacks (Zenoh's thread: decode, validate, store; no Zenoh call) -------------------
    def _on_cmd(self, sample) -> None:
        try:
            m = decode_actuator_cmd(sample.payload.to_bytes())
        except PayloadError:
            self.rejected += 1
            return
        if self.plant.models and len(m.command) != len(self.plant.command):  # not this vehicle's actuators
            self.rejected += 1
            return
        now = time.monotonic()
        with self._cond:
            if self.lockstep:
                if m.step == self._want and m.dt > 0:
                    self._matched = m
                    self._cond.notify_all()
                elif m.step != self._want - 1:  # a resend of the step just taken is harmless
                    self.rejected += 1
            else:
                last = self._latest
                if last is not None and m.step < last[0].step and now - last[1] < self.z["sim_watchdog"]:
                    self.rejected += 1
                    return
                self._latest = (m, now)

    def _on_mission(self, sample) -> None:
        import zenoh

        self._mission_alive = sample.kind == zenoh.SampleKind.PUT

    # -- plant ------------------------------------------------------------------------------
    def _advance(self, m: ActuatorCmdMsg | None, dt: float) -> None:
        """Hold the command (None: every actuator at zero) for dt, as the in-process SITL does."""
        n = len(self.plant.command) if self.plant.models else 0
        if m is None:
            cmd = ActuatorCommand(np.zeros(6), np.zeros(n), np.zeros(n))
        else:
            cmd = ActuatorCommand(np.asarray(m.tau, float), np.asarray(m.command, float), np.asarray(m.normalised, float))
        self.plant.apply(cmd)
        self.plant.advance(dt)
        self.step += 1

    def _sample(self) -> bytes | None:
        smp = self.nav.sample(self.sim.t, self.sim.eta, self.sim.nu)
        if smp is None:
            return None
        self.nav_step = self.step
        return encode_nav_state(self.step, smp.t, smp.eta, smp.nu, True, 0, 1 if smp.fix else 0)

    def _clock(self, dt: float, nav: bool) -> bytes:
        return encode_sim_clock(self.step, self.sim.t, dt, self.lockstep, nav, self.nav_step, self.rejected)

    # -- main loop --------------------------------------------------------------------------
    def run(self, max_steps: int | None = None, max_time: float | None = None) -> int:
        import zenoh

        from .session import open_session

        session = open_session(self.z, role="sim")
        objs = []
        try:
            fast = dict(congestion_control=zenoh.CongestionControl.DROP, priority=zenoh.Priority.REAL_TIME,
                        express=bool(self.z["express"]))
            pub_nav = session.declare_publisher(self.keys.nav_state, encoding=encoding(NAV_STATE_TYPE), **fast)
            pub_clk = session.declare_publisher(self.keys.clock, encoding=encoding(SIM_CLOCK_TYPE), **fast)
            objs += [pub_nav, pub_clk]
            objs.append(session.declare_subscriber(self.keys.actuator_cmd, self._on_cmd))
            objs.append(session.liveliness().declare_subscriber(self.keys.alive("mission"), self._on_mission,
                                                                history=True))
            objs.append(session.liveliness().declare_token(self.keys.alive("sim")))
            objs.append(session.liveliness().declare_token(self.keys.alive("actuators")))
            log.info("vehicle-sim: %s, prefix %s, nav %s, listen %r connect %r", "lockstep" if self.lockstep
                     else "real time", self.keys.prefix, self.nav.profile.name, self.z["sim_listen"],
                     self.z["sim_connect"])
            if self.lockstep:
                return self._run_lockstep(pub_nav, pub_clk, max_steps, max_time)
            return self._run_realtime(pub_nav, pub_clk, max_steps, max_time)
        finally:
            for o in reversed(objs):
                try:
                    o.undeclare()
                except Exception:
                    pass
            session.close()

    def _stop(self, max_steps, max_time) -> bool:
        return (not self.running or (max_steps is not None and self.step >= max_steps)
                or (max_time is not None and self.sim.t >= max_time - 1e-9))

    def _run_lockstep(self, pub_nav, pub_clk, max_steps, max_time) -> int:
        nav = self._sample()
        last_nav = nav
        if nav is not None:
            pub_nav.put(nav)
        clk = self._clock(0.0, nav is not None)
        pub_clk.put(clk)
        while not self._stop(max_steps, max_time):
            with self._cond:
                self._want = self.step
                got = self._cond.wait_for(lambda: self._matched is not None or not self.running, REPEAT_S)
                m, self._matched = self._matched, None
            if not got or m is None:
                if last_nav is not None:
                    pub_nav.put(last_nav)
                pub_clk.put(clk)
                continue
            with self._cond:
                self._want = self.step + 1  # resends of this step are ignored from now on
            self._advance(m, m.dt)
            nav = self._sample()
            if nav is not None:
                pub_nav.put(nav)
                last_nav = nav
            clk = self._clock(m.dt, nav is not None)
            pub_clk.put(clk)
        return 0

    def _run_realtime(self, pub_nav, pub_clk, max_steps, max_time) -> int:
        dt = float(self.z["sim_rt_step"])
        wd = float(self.z["sim_watchdog"])
        tripped = True
        t0 = time.monotonic()
        k = 0
        while not self._stop(max_steps, max_time):
            now = time.monotonic()
            last = self._latest
            if last is None or now - last[1] > wd or not self._mission_alive:
                cmd = None
                if not tripped:
                    self.watchdog_trips += 1
                    log.warning("vehicle-sim: watchdog: no command for %.2f s, thrust zeroed", now - last[1]
                                if last else math.inf)
                tripped = True
            else:
                cmd, tripped = last[0], False
            self._advance(cmd, dt)
            nav = self._sample()
            if nav is not None:
                pub_nav.put(nav)
            pub_clk.put(self._clock(dt, nav is not None))
            k += 1
            delay = t0 + k * dt - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            elif delay < -1.0:  # far behind (suspended): resynchronise instead of racing
                t0, k = time.monotonic(), 0
        return 0


class ZenohSimBackend:
    """The lockstep client of the simulator process (see the module docstring).

    ``read`` returns the latest nav_state (held between the navigation model's samples);
    ``valid`` is False when the simulator's token ``alive/sim`` is gone or its source says so.
    ``advance`` raises TimeoutError when the simulator does not take the step in time.
    """

    def __init__(self, section: dict | None = None, *, session=None, start_timeout: float = 5.0,
                 token: str = "mission"):
        import zenoh

        from .session import open_session

        self.cfg = c = merged(section)
        self.keys = Keys(c["prefix"])
        self.timeout = float(c["lockstep_timeout"])
        self._own = session is None
        self.session = open_session(c) if session is None else session
        self._closed = False
        self.rx = NavStateReceiver()
        self.clock = None  # latest SimClockMsg
        self.clock_rejected = 0
        self.sim_alive = False
        self.steps = 0
        self.resends = 0
        self._cmd: ActuatorCommand | None = None
        self.origin_shift = np.zeros(3)
        cond = self.rx.cond
        put = zenoh.SampleKind.PUT

        def on_clock(sample):
            try:
                m = decode_sim_clock(sample.payload.to_bytes())
            except PayloadError:
                self.clock_rejected += 1
                return
            with cond:
                if self.clock is not None and m.time < self.clock.time:
                    self.rx.reset()  # time went back: the simulator restarted, its stamps with it
                    self.clock = m
                elif self.clock is None or m.step >= self.clock.step:
                    self.clock = m
                cond.notify_all()

        def on_alive(sample):
            self.sim_alive = sample.kind == put
            with cond:
                cond.notify_all()

        try:
            self._pub = self.session.declare_publisher(
                self.keys.actuator_cmd, encoding=encoding(ACTUATOR_CMD_TYPE),
                congestion_control=zenoh.CongestionControl.DROP, priority=zenoh.Priority.REAL_TIME, express=bool(c["express"]))
            self._sub = self.session.declare_subscriber(self.keys.nav_state, self.rx.on_sample)
            self._clk_sub = self.session.declare_subscriber(self.keys.clock, on_clock)
            self._alive_sub = self.session.liveliness().declare_subscriber(self.keys.alive("sim"), on_alive,
                                                                           history=True)
            self._token = self.session.liveliness().declare_token(self.keys.alive(token)) if token else None
            with cond:
                if not cond.wait_for(self._synchronised, start_timeout):
                    raise TimeoutError(f"no lockstep simulator on {self.keys.clock} within {start_timeout:g} s "
                                       "(start: auvmission vehicle-sim --zenoh --lockstep)")
        except BaseException:
            self.close()
            raise

    def _synchronised(self, after: int = -1) -> bool:
        c, lt = self.clock, self.rx.latest
        if c is None or c.step <= after or not c.lockstep:
            return False
        # the clock of a step that delivered a nav_state follows it: wait for that sample too
        return not c.nav or (lt is not None and lt[0].step >= c.step)

    def read(self) -> NavState:
        lt, c = self.rx.latest, self.clock
        if lt is None:
            return NavState(0.0, np.zeros(6), np.zeros(6), math.inf, False)
        m = lt[0]
        eta = np.array(m.eta)
        if self.origin_shift.any():
            eta[:3] += self.origin_shift
        age = (c.time - m.stamp) if c is not None else 0.0
        return NavState(m.stamp, eta, np.array(m.nu), age, bool(m.valid and self.sim_alive))

    def apply(self, command: ActuatorCommand) -> None:
        self._cmd = command

    def advance(self, dt: float) -> None:
        if self._closed:
            return
        cmd = self._cmd
        if cmd is None:
            cmd = ActuatorCommand(np.zeros(6), np.zeros(0), np.zeros(0))
        k = self.clock.step
        payload = command_payload(cmd, step=k, dt=float(dt))
        deadline = time.monotonic() + self.timeout
        cond = self.rx.cond
        while True:
            self._pub.put(payload)
            with cond:
                if cond.wait_for(lambda: self._synchronised(k), min(REPEAT_S, max(0.0, deadline - time.monotonic()))):
                    break
            if time.monotonic() >= deadline:
                raise TimeoutError(f"lockstep: the simulator did not take step {k} within {self.timeout:g} s"
                                   + ("" if self.sim_alive else " (its liveliness token is gone)"))
            self.resends += 1
        self.steps += 1

    def shift_origin(self, shift) -> None:
        self.origin_shift = self.origin_shift + np.asarray(shift, float)

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        release(self, ("_token", "_alive_sub", "_clk_sub", "_sub", "_pub"), self.session if self._own else None)

    @property
    def counters(self) -> dict:
        d = self.rx.counters()
        d.update(steps=self.steps, resends=self.resends, clock_rejected=self.clock_rejected,
                 sim_rejected=self.clock.rejected if self.clock else 0)
        return d

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def build_parser(ap: argparse.ArgumentParser | None = None) -> argparse.ArgumentParser:
    ap = ap or argparse.ArgumentParser(prog="auvmission-vehicle-sim", description=__doc__.split("\n\n")[0])
    ap.add_argument("--config", help="service TOML ([vehicle], [sitl], [zenoh] are used)")
    ap.add_argument("--lockstep", action="store_true", help="advance only on the command for the current step")
    ap.add_argument("--nav", help="navigation profile (default zenoh.nav)")
    ap.add_argument("--max-steps", type=int, help="stop after this many steps")
    ap.add_argument("--log-level", default="info", choices=["debug", "info", "warning", "error"])
    return ap


def run_from_args(args) -> int:
    try:
        cfg = load_sim_config(getattr(args, "config", None))
        proc = SimProcess(cfg, lockstep=args.lockstep, nav=args.nav)
    except (OSError, ValueError) as e:
        print(f"auvmission vehicle-sim: {e}", file=sys.stderr)
        return 2

    def stop(signum, frame):
        proc.running = False

    signal.signal(signal.SIGINT, stop)
    signal.signal(signal.SIGTERM, stop)
    return proc.run(max_steps=getattr(args, "max_steps", None))


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    logging.basicConfig(level=args.log_level.upper(), format="%(asctime)s %(levelname)s %(message)s")
    return run_from_args(args)


if __name__ == "__main__":
    sys.exit(main())
