"""Mission execution: way-points -> planning window -> path-following controller.

Starting: the mission's position items are converted to local NED (home
origin) and streamed into the B-spline window as the path variable advances
(``WaypointFeeder``). If the vehicle is more than 4 m from the first way-point,
a start point 2 m ahead of the vehicle along its heading is prepended (the
dissertation's initial condition: the virtual target d_e = 2 m ahead, gamma = 0),
with the start tangent along the heading.

Growing mission: an upload whose first items equal the running mission (all
fields but ``current``) *extends* it; the new way-points are appended to the
window without touching the committed path, provided the tail was not yet
committed. Any other change (a different mission, an edit of a way-point
already streamed, or an extension that came too late) *restarts*: the path is
replanned from the vehicle's position through the remaining way-points, from
the first way-point ahead of the vehicle, and a STATUSTEXT says so.

Reached: way-point k counts as reached when the vehicle is within its
acceptance radius (param2 > 0), or else at its closest approach once the
virtual target has passed it; items are reported strictly in order. After the
last way-point the executor reports completion and the service switches to HOLD.
DO_CHANGE_SPEED sets the speed u0* from the preceding way-point on.
"""

from __future__ import annotations

import math
from dataclasses import astuple, dataclass, replace

import numpy as np

from ..control import BacksteppingController, UnderactuatedGains
from .feeder import WaypointFeeder
from .mission import MissionItem, Waypoint, to_waypoints

__all__ = ["Executor", "ExecutionError", "ItemReached", "Completed", "Fault", "extends"]

START_AHEAD = 2.0  # m


class ExecutionError(RuntimeError):
    pass


@dataclass(frozen=True)
class ItemReached:
    seq: int


@dataclass(frozen=True)
class Completed:
    pass


@dataclass(frozen=True)
class Fault:
    reason: str


def _same(a: MissionItem, b: MissionItem) -> bool:
    """Equal in every field but ``current``; NaN equals NaN (e.g. param4 'default yaw')."""
    ta, tb = astuple(replace(a, current=0)), astuple(replace(b, current=0))
    return all(x == y or (isinstance(x, float) and isinstance(y, float) and math.isnan(x) and math.isnan(y))
               for x, y in zip(ta, tb))


def extends(old, new) -> bool:
    """True if ``new`` is ``old`` with items appended (the growing-mission rule)."""
    return len(new) > len(old) and all(_same(a, b) for a, b in zip(old, new))


class Executor:
    def __init__(self, lumped: dict, gains: UnderactuatedGains, disturbance_bound=(1.0,) * 6, window: int = 7,
                 kind: str = "bspline"):
        self.lumped, self.base_gains, self.bound = lumped, gains, disturbance_bound
        self.window, self.kind = window, kind
        self.running = False
        self.items: tuple = ()
        self.home = None
        self.waypoints: list[Waypoint] = []
        self.next_wp = 0  # index into waypoints of the next not-yet-reached one
        self.last = None  # latest diagnostics
        self.current_seq = 0

    # -- start / stop ---------------------------------------------------------
    def start(self, items, home, t: float, eta, first_seq: int = 0) -> None:
        wps = to_waypoints(items, home)
        wps = [w for w in wps if w.seq >= first_seq]
        if not wps:
            raise ExecutionError("mission has no way-point to go to")
        self.items, self.home = tuple(items), home
        self._plan(wps, t, eta)

    def _plan(self, wps: list[Waypoint], t: float, eta) -> None:
        eta = np.asarray(eta, float)
        pos, psi = eta[:3], eta[5]
        first = np.array(wps[0].ned)
        heading = np.array([math.cos(psi), math.sin(psi), 0.0])
        pts = [w.ned for w in wps]
        offset = 0
        v0 = None
        if np.linalg.norm(first - pos) > 2 * START_AHEAD:
            start = pos + START_AHEAD * heading
            pts = [tuple(start)] + pts
            offset = 1
            v0 = heading * np.linalg.norm(first - start)
        try:
            self.feeder = WaypointFeeder(pts, self.kind, self.window, v0=v0)
        except ValueError as e:
            raise ExecutionError(f"cannot plan the mission: {e}") from e
        self.waypoints, self.offset = wps, offset
        speed = next((w.speed for w in wps[:1] if w.speed), None)
        gains = self.base_gains if speed is None else replace(self.base_gains, speed=replace(self.base_gains.speed, u0=speed))
        self.ctrl = BacksteppingController(gains, self.lumped, self.bound)
        self.state = self.ctrl.initial_state(0.0, 0.0)  # estimates start at the nominal values
        self.t0 = t
        self.next_wp = 0
        self._closest = math.inf
        self.running = True
        self.current_seq = wps[0].seq

    def stop(self) -> None:
        self.running = False

    # -- mission changes while running ------------------------------------------
    def update_mission(self, items, home, t: float, eta) -> str | None:
        """Apply a new mission to a running execution; returns a status text, if any."""
        if not self.running:
            self.items, self.home = tuple(items), home
            return None
        old = self.items
        if extends(old, items):
            new_wps = to_waypoints(items[len(old):], home)  # only the appended items: cheap in the loop
            if self.feeder.extend([w.ned for w in new_wps]):
                self.items = tuple(items)
                self.waypoints += new_wps
                return f"mission extended to {len(items)} items"
        self.items, self.home = tuple(items), home
        wps = to_waypoints(items, home)
        if not wps:
            self.running = False
            return "mission changed while running: no way-points left, holding"
        k = self._first_ahead(wps, eta)
        self._plan(wps[k:], t, eta)
        return f"mission changed while running: restarting at item {wps[k].seq}"

    def set_current(self, seq: int, t: float, eta) -> str | None:
        wps = to_waypoints(self.items, self.home)
        rest = [w for w in wps if w.seq >= seq]
        if not rest:
            return f"no way-point at or after item {seq}"
        if self.running:
            self._plan(rest, t, eta)
        self.current_seq = rest[0].seq
        return None

    @staticmethod
    def _first_ahead(wps, eta) -> int:
        pos, psi = np.asarray(eta[:3], float), float(eta[5])
        d = [np.linalg.norm(np.array(w.ned) - pos) for w in wps]
        k = int(np.argmin(d))
        ahead = (np.array(wps[k].ned) - pos)[:2] @ [math.cos(psi), math.sin(psi)]
        return min(k + 1, len(wps) - 1) if ahead < 0 else k

    # -- control step -----------------------------------------------------------
    def step(self, t: float, eta, nu, h: float):
        """One control period: tau and the events it produced."""
        events = []
        tau, self.state, d = self.ctrl.step(t - self.t0, eta, nu, self.state, self.feeder.ref, h)
        self.last = d
        if d.fault:
            events.append(Fault(d.fault))
        self.feeder.update(self.state.sigma)
        pos = np.asarray(eta[:3], float)
        while self.next_wp < len(self.waypoints):
            w = self.waypoints[self.next_wp]
            dist = float(np.linalg.norm(np.array(w.ned) - pos))
            passed = self.state.sigma >= float(self.next_wp + self.offset)  # way-point k sits at sigma = k - 1e-9
            last = self.next_wp == len(self.waypoints) - 1
            reached = (w.acceptance_radius > 0 and dist <= w.acceptance_radius) or (
                passed and (dist > self._closest + 1e-6 or (last and d.arrived)))
            if not reached:
                self._closest = min(self._closest, dist) if passed else math.inf
                break
            events.append(ItemReached(w.seq))
            self.next_wp += 1
            self._closest = math.inf
            if self.next_wp < len(self.waypoints):
                nxt = self.waypoints[self.next_wp]
                self.current_seq = nxt.seq
                if nxt.speed:
                    self.ctrl.gains = replace(self.ctrl.gains, speed=replace(self.ctrl.gains.speed, u0=nxt.speed))
        if self.next_wp >= len(self.waypoints):
            self.running = False
            events.append(Completed())
        return tau, events
