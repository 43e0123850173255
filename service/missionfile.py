"""Mission files: QGC WPL 110 text (MAVProxy/QGroundControl), QGroundControl .plan JSON,
and CSV of local NED metres.

WPL: header ``QGC WPL 110``, then one TAB-separated line per item:
``seq current frame command p1 p2 p3 p4 x y z autocontinue``. Item 0 in
MAV_FRAME_GLOBAL is the home row (the ArduPilot convention, which MAVProxy
and QGroundControl follow when they write WPL files): it becomes the origin
unless a home is given, and it is not a way-point.

CSV: ``x,y,z[,speed]`` per line in local NED metres (z = depth >= 0); an
optional header row and ``#`` comments are allowed.

Every malformed line raises MissionFileError naming the line and the problem.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path as FsPath

from pymavlink.dialects.v20 import common as mav

from .geodesy import Home
from .mission import MissionError, MissionItem, Waypoint, to_waypoints, validate_item

__all__ = ["MissionFileError", "Mission", "read_wpl", "read_csv", "read_plan", "read_mission", "write_wpl", "write_plan"]


class MissionFileError(ValueError):
    def __init__(self, path, line: int, message: str):
        super().__init__(f"{path}:{line}: {message}")
        self.line = line


@dataclass
class Mission:
    items: list[MissionItem]
    home: Home | None

    def waypoints(self) -> list[Waypoint]:
        return to_waypoints(self.items, self.home)


def _number(tok: str, what: str, path, ln: int) -> float:
    try:
        v = float(tok)
    except ValueError:
        raise MissionFileError(path, ln, f"{what} {tok!r} is not a number") from None
    return v


def read_wpl(path, home: Home | None = None) -> Mission:
    text = FsPath(path).read_text(encoding="utf-8", errors="replace").splitlines()
    if not text or not text[0].strip().startswith("QGC WPL 110"):
        raise MissionFileError(path, 1, "missing 'QGC WPL 110' header")
    items: list[MissionItem] = []
    file_home = None
    for ln, line in enumerate(text[1:], start=2):
        if not line.strip():
            continue
        tok = line.strip().split("\t") if "\t" in line else line.split()
        if len(tok) != 12:
            raise MissionFileError(path, ln, f"expected 12 fields, got {len(tok)}")
        try:
            seq, cur, frame, cmd = (int(t) for t in tok[:4])
        except ValueError:
            raise MissionFileError(path, ln, "seq/current/frame/command must be integers") from None
        p = [_number(t, f"field {i + 5}", path, ln) for i, t in enumerate(tok[4:11])]
        auto = _number(tok[11], "autocontinue", path, ln)
        expect = len(items) + (file_home is not None)
        if seq != expect:
            raise MissionFileError(path, ln, f"sequence number {seq}, expected {expect}")
        if seq == 0 and frame == mav.MAV_FRAME_GLOBAL and cmd == mav.MAV_CMD_NAV_WAYPOINT:
            if not all(math.isfinite(v) for v in p[4:7]):
                raise MissionFileError(path, ln, "home row has non-finite coordinates")
            try:
                file_home = Home(p[4], p[5], p[6])
            except ValueError as e:
                raise MissionFileError(path, ln, f"home row: {e}") from None
            continue
        item = MissionItem(seq - (file_home is not None), frame, cmd, *p, current=cur, autocontinue=int(auto))
        try:
            validate_item(item)
        except MissionError as e:
            raise MissionFileError(path, ln, str(e)) from None
        items.append(item)
    return Mission(items, home or file_home)


def read_csv(path) -> Mission:
    items: list[MissionItem] = []
    for ln, raw in enumerate(FsPath(path).read_text(encoding="utf-8", errors="replace").splitlines(), start=1):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        tok = [t.strip() for t in line.split(",")]
        if not items and tok[0].lower() in ("x", "north", "x_m"):
            continue  # header
        if len(tok) not in (3, 4):
            raise MissionFileError(path, ln, f"expected x,y,z[,speed], got {len(tok)} fields")
        x, y, z = (_number(t, n, path, ln) for t, n in zip(tok, "xyz"))
        new = []
        if len(tok) == 4:
            sp = _number(tok[3], "speed", path, ln)
            new.append(MissionItem(len(items), mav.MAV_FRAME_MISSION, mav.MAV_CMD_DO_CHANGE_SPEED, 0, sp))
        new.append(MissionItem(len(items) + len(new), mav.MAV_FRAME_LOCAL_NED, mav.MAV_CMD_NAV_WAYPOINT, x=x, y=y, z=z))
        try:
            for it in new:
                validate_item(it)
        except MissionError as e:
            raise MissionFileError(path, ln, str(e)) from None
        items += new
    if not items:
        raise MissionFileError(path, 1, "no way-points")
    return Mission(items, None)


def read_plan(path, home: Home | None = None) -> Mission:
    """QGroundControl ``.plan`` JSON: mission.items (SimpleItem: command, frame, params[7],
    autoContinue) and mission.plannedHomePosition [lat, lon, alt] as the origin.
    Complex items (surveys, structure scans) are refused: QGC expands them on upload."""
    import json

    try:
        data = json.loads(FsPath(path).read_text(encoding="utf-8"))
        if data.get("fileType") != "Plan":
            raise MissionFileError(path, 1, "not a QGroundControl plan (fileType != 'Plan')")
        m = data["mission"]
        raw = m.get("items", [])
    except (ValueError, KeyError, TypeError, AttributeError) as e:
        raise MissionFileError(path, 1, f"invalid plan file: {e}") from None
    items = []
    for k, it in enumerate(raw):
        where = f"mission item {k}"
        if not isinstance(it, dict) or it.get("type") != "SimpleItem":
            raise MissionFileError(path, 1, f"{where}: only SimpleItem is supported, got {it.get('type') if isinstance(it, dict) else it!r}")
        try:
            params = [float("nan") if v is None else float(v) for v in it["params"]]
            if len(params) != 7:
                raise ValueError(f"params has {len(params)} values, expected 7")
            item = MissionItem(len(items), int(it["frame"]), int(it["command"]), *params,
                               autocontinue=int(bool(it.get("autoContinue", True))))
        except (KeyError, TypeError, ValueError) as e:
            raise MissionFileError(path, 1, f"{where}: {e}") from None
        try:
            validate_item(item)
        except MissionError as e:
            raise MissionFileError(path, 1, f"{where}: {e}") from None
        items.append(item)
    ph = m.get("plannedHomePosition")
    file_home = None
    if ph:
        try:
            file_home = Home(float(ph[0]), float(ph[1]), float(ph[2]))
        except (TypeError, ValueError, IndexError) as e:
            raise MissionFileError(path, 1, f"plannedHomePosition: {e}") from None
    return Mission(items, home or file_home)


def write_plan(path, mission: Mission) -> None:
    """Write a QGroundControl .plan file (version 1 mission, no geofence or rally points)."""
    import json
    import math

    def num(v):
        return None if isinstance(v, float) and math.isnan(v) else v

    h = mission.home
    plan = {"fileType": "Plan", "version": 1, "groundStation": "auvmission",
            "geoFence": {"circles": [], "polygons": [], "version": 2}, "rallyPoints": {"points": [], "version": 2},
            "mission": {"version": 2, "firmwareType": 0, "vehicleType": 12, "cruiseSpeed": 1, "hoverSpeed": 1,
                        "plannedHomePosition": [h.lat, h.lon, h.alt] if h else [0, 0, 0],
                        "items": [{"type": "SimpleItem", "doJumpId": k + 1, "command": it.command, "frame": it.frame,
                                   "autoContinue": bool(it.autocontinue),
                                   "params": [num(v) for v in (it.param1, it.param2, it.param3, it.param4,
                                                               it.x, it.y, it.z)]}
                                  for k, it in enumerate(mission.items)]}}
    FsPath(path).write_text(json.dumps(plan, indent=2) + "\n", encoding="utf-8")


def read_mission(path, home: Home | None = None) -> Mission:
    """Read a WPL, QGC .plan or CSV mission, chosen by content, then extension."""
    p = FsPath(path)
    with p.open("rb") as f:
        head = f.read(16)
    if head.startswith(b"QGC WPL"):
        return read_wpl(p, home)
    if p.suffix.lower() == ".plan" or head.lstrip().startswith(b"{"):
        return read_plan(p, home)
    if p.suffix.lower() in (".csv", ".txt"):
        return read_csv(p)
    raise MissionFileError(path, 1, "unknown mission format (expected 'QGC WPL 110', .plan or .csv)")


def write_wpl(path, mission: Mission) -> None:
    """Write a WPL 110 file (home row first when a home is known)."""
    lines = ["QGC WPL 110"]
    off = 0
    if mission.home is not None:
        h = mission.home
        lines.append(f"0\t1\t0\t16\t0\t0\t0\t0\t{h.lat:.8f}\t{h.lon:.8f}\t{h.alt:.3f}\t1")
        off = 1
    for it in mission.items:
        lines.append("\t".join(str(v) for v in (it.seq + off, it.current, it.frame, it.command)) + "\t"
                     + "\t".join(repr(float(v)) for v in (it.param1, it.param2, it.param3, it.param4, it.x, it.y, it.z))
                     + f"\t{it.autocontinue}")
    FsPath(path).write_text("\n".join(lines) + "\n", encoding="utf-8")
