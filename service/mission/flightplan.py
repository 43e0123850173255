"""Mission items -> the legs the vehicle flies (one shaping target each).

Every navigation command becomes flyable geometry through the same shaping
stage (``planner.shaping``); DO and CONDITION commands become speed changes
attached to the leg after which they run. Decisions (documented in the README):

* NAV_WAYPOINT: fly-by within its acceptance radius (param2; 0 takes
  ``mission.acceptance_radius``), param3 pass radius as MAVLink defines it
  (> 0 clockwise, < 0 counter-clockwise, 0 none); a hold time (param1) is flown
  as an orbit of that duration (a torpedo cannot hover).
* NAV_SPLINE_WAYPOINT: passed through exactly (no fly-by arc).
* NAV_LOITER_TURNS: param1 circles of radius param3 (at least R_min; sign =
  direction); where the depth changes from the previous leg, the circles are
  a helix: the dive and climb primitive. NAV_LOITER_TIME: an orbit for param1
  seconds at the speed in force. NAV_LOITER_UNLIM: an orbit until
  MISSION_SET_CURRENT or a mode change. NAV_LOITER_TO_ALT: a spiral (radius
  param2) to the item's depth at its position.
* NAV_LAND: ArduSub's "surface": at its position (lat = lon = 0: where the
  vehicle is), climb on the flight-path limit to depth 0; the mission ends
  there and thrust stops. NAV_RETURN_TO_LAUNCH: back to home at the current
  depth, then surface the same way. Items after either are not flown.
* NAV_DELAY: skipped (a torpedo cannot wait in place; use NAV_LOITER_TIME).
* DO_CHANGE_SPEED (param2 m/s; -1 no change; -2 the configured default) runs
  after the preceding navigation item is reached; CONDITION_DELAY (s after
  that) and CONDITION_DISTANCE (m before the next navigation item) delay the
  DO commands that follow them, as in ArduPilot.
* DO_JUMP: jump to item param1, param2 times (bounded; unbounded repeats are
  refused at upload); the expansion is capped at ``MAX_LEGS`` legs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

from pymavlink.dialects.v20 import common as mav

from .geodesy import Home
from .items import MissionError, has_home_item, item_ned, validate_item

__all__ = ["Leg", "SpeedChange", "FlightPlan", "build_plan", "MAX_LEGS"]

C = mav
MAX_LEGS = 20000


@dataclass(frozen=True)
class SpeedChange:
    speed: float | None  # m/s held; None = the configured default
    delay: float = 0.0  # s after the preceding leg is reached
    distance: float = 0.0  # m before the next leg's point (0 = no condition)


@dataclass(frozen=True)
class Leg:
    seq: int  # mission item
    ned: tuple[float, float, float]
    report: bool = True  # MISSION_ITEM_REACHED when flown
    acceptance: float = 0.0
    pass_radius: float = 0.0
    through: bool = False
    orbit_turns: float = 0.0  # after the point; math.inf = until told otherwise
    orbit_radius: float = 0.0
    terminal: bool = False  # the mission ends here (surface)
    speed_changes: tuple[SpeedChange, ...] = ()  # run once this leg is reached

    @property
    def orbit_unlimited(self) -> bool:
        return math.isinf(self.orbit_turns)


@dataclass
class FlightPlan:
    legs: list[Leg]
    initial_speed: tuple[SpeedChange, ...] = ()  # DO commands before the first navigation item
    notes: list[str] = field(default_factory=list)


def _turns(seconds: float, speed: float, radius: float) -> float:
    return seconds * speed / (2.0 * math.pi * radius)


def build_plan(items, home: Home | None, *, first_seq: int = 0, home_rule: str = "auto", acceptance: float = 2.0,
               turn_radius: float = 5.0, speed: float = 0.6, start_ned=(0.0, 0.0, 0.0),
               max_speed: float = math.inf) -> FlightPlan:
    """The legs of ``items`` from item ``first_seq`` on (all items are validated).

    ``start_ned`` stands in for "where the vehicle is" (NAV_LAND without a
    position, the depth of RTL's return leg when nothing precedes it); ``speed``
    is the held speed in force at the start, used to turn loiter times into turns.
    """
    items = tuple(items)
    by_seq = {}
    for k, it in enumerate(items):
        validate_item(it)
        if it.seq != k:
            raise MissionError(C.MAV_MISSION_INVALID_SEQUENCE, f"item {k} carries seq {it.seq}", k)
        by_seq[it.seq] = k
    skip_home = has_home_item(items, home_rule)
    for it in items:
        if it.command == C.MAV_CMD_DO_JUMP:
            tgt = int(it.param1)
            if tgt not in by_seq or tgt == it.seq or (skip_home and tgt == 0):
                raise MissionError(C.MAV_MISSION_INVALID_PARAM1, f"DO_JUMP target {tgt} is not an item to fly", it.seq)
        if it.command == C.MAV_CMD_DO_CHANGE_SPEED and it.param2 > max_speed:
            raise MissionError(C.MAV_MISSION_INVALID_PARAM2, f"speed {it.param2:g} m/s above the vehicle's limit "
                               f"{max_speed:.2f} m/s", it.seq)
    plan = FlightPlan([])
    pending: list[SpeedChange] = []
    cond_delay = cond_dist = 0.0
    jumps: dict[int, int] = {}
    prev = tuple(map(float, start_ned))
    held = speed
    k = by_seq.get(first_seq, len(items)) if first_seq > 0 else (1 if skip_home else 0)
    if skip_home and k == 0:
        k = 1

    def flush_changes():
        nonlocal pending
        ch, pending = tuple(pending), []
        if not plan.legs:
            plan.initial_speed += ch
        else:
            plan.legs[-1] = _with_changes(plan.legs[-1], ch)

    def add(leg: Leg):
        nonlocal prev
        if len(plan.legs) >= MAX_LEGS:
            raise MissionError(C.MAV_MISSION_NO_SPACE, f"mission expands to more than {MAX_LEGS} legs (DO_JUMP)", leg.seq)
        flush_changes()
        plan.legs.append(leg)
        prev = leg.ned

    while k < len(items):
        it = items[k]
        c, s = it.command, it.seq
        k += 1
        if c == C.MAV_CMD_DO_JUMP:
            left = jumps.setdefault(s, int(it.param2))
            if left > 0:
                jumps[s] = left - 1
                k = by_seq[int(it.param1)]
            continue
        if c == C.MAV_CMD_DO_CHANGE_SPEED:
            if it.param2 != -1.0:
                sp = None if it.param2 == -2.0 else float(it.param2)
                pending.append(SpeedChange(sp, cond_delay, cond_dist))
                held = speed if sp is None else sp
            continue
        if c == C.MAV_CMD_CONDITION_DELAY:
            cond_delay = float(it.param1)
            continue
        if c == C.MAV_CMD_CONDITION_DISTANCE:
            cond_dist = float(it.param1)
            continue
        if c == C.MAV_CMD_NAV_DELAY:
            plan.notes.append(f"item {s}: NAV_DELAY skipped (a torpedo cannot wait in place)")
            continue
        cond_delay = cond_dist = 0.0
        if c == C.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            add(Leg(s, (0.0, 0.0, prev[2]), report=False, acceptance=acceptance))
            add(Leg(s, (0.0, 0.0, 0.0), acceptance=acceptance, through=True, terminal=True))
            break
        if c == C.MAV_CMD_NAV_LAND:
            if it.x == 0 and it.y == 0:
                x, y = prev[0], prev[1]
            else:
                x, y, _ = item_ned(it, home)
                add(Leg(s, (x, y, prev[2]), report=False, acceptance=acceptance))
            add(Leg(s, (x, y, 0.0), acceptance=acceptance, through=True, terminal=True))
            break
        p = item_ned(it, home)
        if p[2] < -1e-6:  # absolute-altitude frames: only home tells whether it is above the surface
            raise MissionError(C.MAV_MISSION_INVALID_PARAM7, f"altitude {it.z:g} m is {-p[2]:.2f} m above the "
                               f"surface at home (altitude {home.alt:g} m)", s)
        acc = it.param2 if c == C.MAV_CMD_NAV_WAYPOINT and it.param2 > 0 else acceptance
        if c == C.MAV_CMD_NAV_WAYPOINT:
            turns = _turns(it.param1, held, turn_radius) if it.param1 > 0 else 0.0
            add(Leg(s, p, acceptance=acc, pass_radius=float(it.param3), orbit_turns=turns))
        elif c == C.MAV_CMD_NAV_SPLINE_WAYPOINT:
            turns = _turns(it.param1, held, turn_radius) if it.param1 > 0 else 0.0
            add(Leg(s, p, acceptance=acc, through=True, orbit_turns=turns))
        elif c == C.MAV_CMD_NAV_LOITER_TURNS:
            add(Leg(s, p, acceptance=acc, orbit_turns=float(it.param1), orbit_radius=float(it.param3)))
        elif c == C.MAV_CMD_NAV_LOITER_TIME:
            r = max(abs(it.param3), turn_radius)
            add(Leg(s, p, acceptance=acc, orbit_turns=_turns(it.param1, held, r), orbit_radius=float(it.param3)))
        elif c == C.MAV_CMD_NAV_LOITER_UNLIM:
            add(Leg(s, p, acceptance=acc, orbit_turns=math.inf, orbit_radius=float(it.param3)))
        elif c == C.MAV_CMD_NAV_LOITER_TO_ALT:
            # the depth is reached on a spiral at the point: a leg to the point at the previous depth, then the
            # climb/dive in place (the shaping stage turns a vertical leg into a helix)
            add(Leg(s, (p[0], p[1], prev[2]), report=False, acceptance=acc, orbit_radius=float(it.param2)))
            add(Leg(s, p, acceptance=acc, orbit_radius=float(it.param2)))
        else:  # pragma: no cover - validate_item refuses everything else
            raise MissionError(C.MAV_MISSION_UNSUPPORTED, f"command {c} is not supported", s)
        if math.isinf(plan.legs[-1].orbit_turns):
            break  # nothing after an unlimited loiter is reached without MISSION_SET_CURRENT
    flush_changes()
    if not plan.legs:
        raise MissionError(C.MAV_MISSION_INVALID_SEQUENCE, "mission has no navigation item to fly"
                           + (f" at or after item {first_seq}" if first_seq else ""))
    return plan


def _with_changes(leg: Leg, changes) -> Leg:
    return replace(leg, speed_changes=leg.speed_changes + tuple(changes))
