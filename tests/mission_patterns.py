"""Mission patterns people upload, and a runner that flies one over real UDP in lockstep.

Shared by tests/test_mission_patterns.py (a subset, asserted) and
tests/bench/missions.py (the whole matrix, printed as a table). Patterns are
way-points in local NED metres relative to the vehicle's start at the origin,
heading north, 1 m deep.
"""

from __future__ import annotations

import math
import re
import time
from dataclasses import dataclass, field

import numpy as np
from pymavlink.dialects.v20 import common as mav

from auvmission.planner import table_7_1
from auvmission.service.mission.geodesy import Home, geodetic_to_ned
from auvmission.service.tools.gcs import items_from_ned
from auvmission.service.mission import MissionItem

HOME = Home(47.3977, 8.5456, 0.0)
START = (0.0, 0.0, 1.0, 0.0)  # x, y, z, psi of the vehicle


def lawnmower(length: float, spacing: float, legs: int, depth: float = 5.0, x0: float = 10.0) -> np.ndarray:
    pts = []
    for k in range(legs):
        y = k * spacing
        a, b = (x0, x0 + length) if k % 2 == 0 else (x0 + length, x0)
        pts += [(a, y, depth), (b, y, depth)]
    return np.array(pts)


def box_depth_steps(side: float = 40.0, depths=(3.0, 8.0, 5.0, 10.0)) -> np.ndarray:
    c = [(10, 0), (10 + side, 0), (10 + side, side), (10, side), (10, 0)]
    return np.array([(x, y, depths[min(k, len(depths) - 1)]) for k, (x, y) in enumerate(c)], float)


def zigzag(turn_deg: float, leg: float = 25.0, n: int = 6, depth: float = 4.0) -> np.ndarray:
    """Legs of equal length alternating left/right so that each corner turns by turn_deg."""
    half = math.radians(180.0 - turn_deg) / 2.0  # angle of each leg off the mean course (north)
    p, pts = np.array([10.0, 0.0]), [(10.0, 0.0, depth)]
    for k in range(n):
        a = half if k % 2 == 0 else -half
        p = p + leg * np.array([math.cos(a), math.sin(a)])
        pts.append((p[0], p[1], depth))
    return np.array(pts)


def yoyo(length: float = 120.0, n: int = 6, shallow: float = 2.0, deep: float = 12.0) -> np.ndarray:
    xs = np.linspace(10.0, 10.0 + length, n + 1)
    return np.array([(x, 0.0, shallow if k % 2 == 0 else deep) for k, x in enumerate(xs)])


def steep_dive() -> np.ndarray:
    return np.array([(10.0, 0.0, 2.0), (20.0, 0.0, 25.0), (60.0, 0.0, 25.0)])


def random_3d(n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    p, pts = np.array([10.0, 0.0, 3.0]), []
    for _ in range(n):
        pts.append(p.copy())
        d = rng.uniform(10.0, 40.0)
        a = rng.uniform(-math.pi, math.pi)
        p = p + [d * math.cos(a), d * math.sin(a), 0.0]
        p[2] = float(np.clip(p[2] + rng.uniform(-5.0, 5.0), 1.0, 30.0))
    return np.array(pts)


def out_and_back(length: float = 60.0, depth: float = 4.0) -> np.ndarray:
    return np.array([(10.0, 0.0, depth), (10.0 + length, 0.0, depth), (10.0, 0.0, depth)])


def single(depth: float = 3.0) -> np.ndarray:
    return np.array([(25.0, 10.0, depth)])


def spiral() -> np.ndarray:
    return table_7_1()


PATTERNS = {
    "lawnmower-100x20": lambda: lawnmower(100, 20, 4),
    "lawnmower-60x10": lambda: lawnmower(60, 10, 4),
    "lawnmower-30x5": lambda: lawnmower(30, 5, 4),
    "box-depth-steps": box_depth_steps,
    "zigzag-90": lambda: zigzag(90),
    "zigzag-150": lambda: zigzag(150),
    "zigzag-170": lambda: zigzag(170),
    "yoyo": yoyo,
    "yoyo-short": lambda: yoyo(60.0, 3),
    "steep-dive": steep_dive,
    "random-3d-a": lambda: random_3d(12, 1),
    "random-3d-b": lambda: random_3d(12, 2),
    "out-and-back": out_and_back,
    "single": single,
    "table-7.1": spiral,
}
START_OF = {"table-7.1": (-2.0, 50.0, 0.4, 0.0)}  # the dissertation's start for its own mission


def home_item(home: Home = HOME) -> MissionItem:
    """Item 0 as MAVProxy / QGroundControl-for-ArduPilot send it: home, MAV_FRAME_GLOBAL, absolute altitude."""
    return MissionItem(0, mav.MAV_FRAME_GLOBAL, mav.MAV_CMD_NAV_WAYPOINT, 0, 0, 0, 0, home.lat, home.lon, home.alt)


def mission_items(points, with_home: bool = False) -> list[MissionItem]:
    items = items_from_ned(points, HOME)
    if with_home:
        items = [home_item()] + [MissionItem(k + 1, *vars_of(it)[1:]) for k, it in enumerate(items)]
    return items


def vars_of(it: MissionItem) -> tuple:
    return (it.seq, it.frame, it.command, it.param1, it.param2, it.param3, it.param4, it.x, it.y, it.z, it.current,
            it.autocontinue)


@dataclass
class Flight:
    name: str
    expected: list[int]
    reached: list[int] = field(default_factory=list)
    reach_distance: dict = field(default_factory=dict)  # seq -> m from the item when reported
    complete: bool = False
    faults: list[str] = field(default_factory=list)
    reacquisitions: int = 0
    flown: float = math.nan
    duration: float = math.nan
    legs: float = math.nan  # sum of straight legs from the start (m)
    wall: float = 0.0
    texts: list[str] = field(default_factory=list)

    @property
    def worst_reach(self) -> float:
        return max(self.reach_distance.values(), default=math.nan)

    @property
    def in_order(self) -> bool:
        return self.reached == self.expected


COMPLETE = re.compile(r"mission complete: (\d+) items, (\d+) m in (\d+) s, (\d+) re-acquisitions")


def fly(g, items, points, start, speed: float, timeout: float = 600.0, name: str = "") -> Flight:
    """Upload, arm, start and follow one mission until it completes, faults or times out."""
    t0 = time.monotonic()
    n_home = len(items) - len(points)
    expected = [it.seq for it in items if it.seq >= n_home]
    pts = {it.seq: p for it, p in zip(items[n_home:], points)}
    f = Flight(name, expected)
    path = np.vstack([np.asarray(start[:3])[None], np.asarray(points, float)])
    f.legs = float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())
    g.upload(items)
    assert g.arm() == mav.MAV_RESULT_ACCEPTED, "arm refused"
    res = g.mission_start()
    if res != mav.MAV_RESULT_ACCEPTED:
        f.faults.append(f"MISSION_START refused ({res})")
        return f
    pending = None
    while time.monotonic() - t0 < timeout:
        m = g.recv(["MISSION_ITEM_REACHED", "STATUSTEXT", "GLOBAL_POSITION_INT", "MISSION_CURRENT"], 30.0)
        if m is None:
            f.faults.append("vehicle went silent")
            break
        k = m.get_type()
        if k == "MISSION_ITEM_REACHED":
            if not f.reached or f.reached[-1] != m.seq:
                f.reached.append(m.seq)
                pending = m.seq
        elif k == "GLOBAL_POSITION_INT" and pending is not None:
            x, y, _ = geodetic_to_ned(HOME, m.lat * 1e-7, m.lon * 1e-7, 0.0)
            p = np.array([x, y, -m.relative_alt / 1000.0])
            if pending in pts:
                f.reach_distance[pending] = float(np.linalg.norm(p - pts[pending]))
            pending = None
        elif k == "STATUSTEXT":
            f.texts.append(m.text)
            if "fault" in m.text or "stopped" in m.text:
                f.faults.append(m.text)
                break
            if "re-acquired" in m.text:
                f.reacquisitions += 1
            c = COMPLETE.search(m.text)
            if c:
                f.complete = True
                f.flown, f.duration = float(c.group(2)), float(c.group(3))
                break
    f.wall = time.monotonic() - t0
    return f
