"""The fixed-rate loop: timing, jitter statistics, real time, speed-up and lockstep.

The control law runs every 1/rate_hz on a monotonic clock; between ticks the
loop waits on the link, so protocol traffic is handled in the gaps and never
delays a tick by more than one message's handling. With a simulated plant the
law integrates with the plant's own step (h = period, vehicle time = sim
time); with a real vehicle (a backend without ``advance``) h is the measured
time since the previous tick, so a late tick integrates what really elapsed.
``speedup`` N runs the SITL N times faster than real time (a warning when the
machine cannot keep up), 0 as fast as possible (lockstep): vehicle time then
advances only while a mission executes, so a run is deterministic whatever the
ground station's timing.
"""

from __future__ import annotations

import logging
from collections import deque

import numpy as np

from . import logs

__all__ = ["Jitter", "run"]

LOG_EVERY = 10.0  # s of vehicle time between loop log lines
SPEED_WINDOW = 10.0  # s of wall time over which a speed-up is measured


class Jitter:
    """Lateness of each tick behind its schedule, and overruns (tick work longer than the period)."""

    def __init__(self, n: int = 3000):
        self.samples = deque(maxlen=n)
        self.overruns = 0
        self.ticks = 0
        self.worst_at = 0.0
        self._worst = -1.0

    def add(self, lateness: float, busy: float, period: float, t: float = 0.0) -> None:
        if lateness > self._worst:
            self._worst, self.worst_at = lateness, t
        self.samples.append(lateness)
        self.ticks += 1
        if busy > period:
            self.overruns += 1

    def stats(self) -> dict:
        if not self.samples:
            return {"median_ms": 0.0, "p99_ms": 0.0, "max_ms": 0.0, "overruns": self.overruns, "ticks": self.ticks}
        a = np.array(self.samples) * 1e3
        return {"median_ms": float(np.median(a)), "p99_ms": float(np.percentile(a, 99)), "max_ms": float(a.max()),
                "overruns": self.overruns, "ticks": self.ticks}


def run(svc, until=None, max_sim_time: float | None = None) -> None:
    """Run ``svc`` until ``until()`` is true, a stop was requested, or max_sim_time is reached."""
    clock = svc.clock
    simulated = hasattr(svc.backend, "advance")
    paced = svc.realtime and svc.speedup > 0
    step = svc.period / svc.speedup if paced else svc.period
    wall_next = last_tick = clock()
    last_log = 0.0
    window = (clock(), svc.t)
    while svc.running and not (until and until()):
        if max_sim_time is not None and svc.t >= max_sim_time:
            break
        if paced:
            svc.poll(wall_next - clock())
            now = clock()
            if now < wall_next:
                continue
            lateness = now - wall_next
        else:
            if not svc.commander.flying:
                # lockstep: vehicle time stands still unless a mission executes, so a run does not
                # depend on when the ground station's commands arrive
                svc.poll(0.02)
                svc.telemetry_tick(clock() - svc.boot)
                svc.notify_alive()
                continue
            svc.poll(0.0)
            now, lateness = clock(), 0.0
        h = svc.period if simulated else min(max(now - last_tick, 0.0), 5 * svc.period)
        last_tick = now
        t0 = clock()
        try:
            svc.control_tick(h)
        except Exception as e:  # the loop boundary: nothing thrown inside a tick ends the process
            svc.tick_failed(e)
        if simulated:
            svc.advance(svc.period)
        svc.t += h
        # telemetry at its configured rates in vehicle time when running in real time; faster than
        # real time it follows the wall clock, so a ground station is never flooded
        svc.telemetry_tick(svc.t if (paced and svc.speedup == 1.0) else clock() - svc.boot)
        svc.notify_alive()
        busy = clock() - t0
        if paced:
            svc.jitter.add(lateness, busy, step, svc.t)
            wall_next += step
            if clock() - wall_next > 5 * step:  # fell far behind: resynchronise (counted as overruns)
                wall_next = clock()
            w0, s0 = window
            if clock() - w0 >= SPEED_WINDOW:
                achieved = (svc.t - s0) / (clock() - w0)
                if svc.speedup > 1 and achieved < 0.9 * svc.speedup:
                    logs.event("speedup_not_reached", logging.WARNING, requested=svc.speedup,
                               achieved=round(achieved, 1))
                window = (clock(), svc.t)
        if svc.t - last_log >= LOG_EVERY:
            last_log = svc.t
            j = svc.jitter.stats()
            logs.event("loop", logging.DEBUG, t_s=round(svc.t, 1), mode=svc.commander.mode, jitter_p99_ms=j["p99_ms"],
                       overruns=j["overruns"], rx=svc.link.rx, bad=svc.link.bad)
