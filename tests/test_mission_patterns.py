"""Acceptance: the missions people upload, flown end to end over real UDP in lockstep.

Each case starts the real service (SITL, `--speedup 0`) with the vehicle at the
origin heading north, uploads the pattern with pymavlink as the ground station
(with and without ArduPilot's home item 0), arms, starts and follows the
mission: every item must be reached in order, the mission must complete with
no controller fault and no HOLD. The whole matrix with its figures is
tests/bench/missions.py.

Reach tolerance: a fly-by arc passes within the acceptance radius (2 m by
default) of its way-point by construction; the controller keeps the vehicle
within d_e ~ delta = 0.22 m of the virtual target and the U-ON scenarios
measure its distance to the path at <= 0.33 m, so a reach is checked against
acceptance + 0.6 m.
"""

import math
from pathlib import Path

import pytest
from mission_patterns import PATTERNS, START, START_OF, fly, mission_items
from service_helpers import ServiceProcess
from test_flightplan import wpl_items

ACCEPT = 2.0
TOL = 0.6
SPEED = 0.6344
ARDUSUB = Path(__file__).resolve().parent / "reference" / "ardusub"

CASES = [  # the whole matrix (every pattern with and without the home item, currents from 4 sides): bench/missions.py
    ("lawnmower-30x5", False, None),  # legs 5 m apart: closer than 2 R_min, bulb turns
    ("box-depth-steps", True, None),
    ("zigzag-170", True, None),
    ("yoyo-short", False, None),
    ("steep-dive", False, None),
    ("random-3d-a", True, None),
    ("out-and-back", False, None),
    ("single", True, None),
    ("lawnmower-60x10", False, (0.0, 0.3, 0.0)),  # across the legs, with the U-ON disturbances
]


def _service(tmp_path, current=None, start=START, preset=None):
    extra = ["--set", f"sitl.start=[{','.join(map(str, start))}]"]
    if preset:
        extra += ["--set", f"vehicle.preset={preset}"]
    if current is not None:
        extra += ["--set", f"sitl.current=[{','.join(map(str, current))}]", "--disturbance", "u-on"]
    return ServiceProcess(tmp_path, *extra, speedup=0)


@pytest.mark.parametrize("name,with_home,current", CASES,
                         ids=[f"{n}{'-home' if h else ''}{'-current' if c else ''}" for n, h, c in CASES])
def test_pattern_flies(tmp_path, name, with_home, current):
    pts = PATTERNS[name]()
    s = _service(tmp_path, current)
    try:
        g = s.gcs()
        items = mission_items(pts, with_home)
        f = fly(g, items, pts, START, SPEED, timeout=240.0, name=name)
    finally:
        s.stop()
    assert not f.faults, (f.faults, s.output()[-3000:])
    assert f.complete and f.in_order, (f.reached, f.expected, f.texts[-5:])
    assert f.worst_reach <= ACCEPT + TOL, f.reach_distance
    assert "holding" not in " ".join(t for t in f.texts if "complete" not in t)


REMUS_CASES = [("out-and-back", (0.0, 0.3, 0.0)),  # across the legs, a U-turn loop (the survey matrix: bench)
               ("zigzag-150", (-0.3, 0.0, 0.0))]  # against the mean course


@pytest.mark.parametrize("name,current", REMUS_CASES, ids=[n for n, _ in REMUS_CASES])
def test_remus100_flies_in_a_current(tmp_path, name, current):
    """remus100 (fins and propeller through their models, 1.5 m/s, R = 40.5 m) in a 0.3 m/s current
    with the U-ON disturbances: from rest, every item in order, no fault, no re-acquisition. Its
    look-ahead is delta = 5.64 m (service/vehicle.py), so on a fly-by arc of radius R the vehicle
    cuts inside the path by up to delta^2 / (2 R) (pure pursuit of a point delta ahead on a
    circle), and crabbing into the current with its body on the line of sight it runs
    delta c / U downstream of the path: the torpedo's 0.33 m path allowance plus these two."""
    speed, tol = _remus_tolerance(0.3)
    pts = PATTERNS[name]()
    s = _service(tmp_path, current, preset="remus100")
    try:
        f = fly(s.gcs(), mission_items(pts), pts, START, speed, timeout=300.0, name=name)
    finally:
        s.stop()
    assert not f.faults and f.reacquisitions == 0, (f.faults, f.texts[-5:])
    assert f.complete and f.in_order, (f.reached, f.expected, f.texts[-5:])
    assert f.worst_reach <= ACCEPT + tol, f.reach_distance


def _remus_tolerance(current: float) -> tuple[float, float]:
    """(remus100's cruise speed, the reach allowance above its acceptance radius)."""
    from auvmission.service.vehicle import cruise, turn_radius
    from auvmission.vehicle_sim import load_preset

    remus = load_preset("remus100")
    speed, delta = cruise(remus, {"speed": "auto", "delta": "auto"}, 0.3)
    return speed, 0.33 + delta ** 2 / (2 * turn_radius(remus, speed, 0.3)) + delta * current / speed


def test_remus100_on_dead_reckoning_reports_no_item_early(tmp_path):
    """remus100 on the "dvl-ins" navigation profile (the estimator's position, with its jitter):
    the first 25 items of Table 7.1 from the dissertation's start. The vehicle trails the target
    by delta = 5.64 m, so an item the path passes outside its radius is reported at the vehicle's
    closest approach only once the vehicle can be there - armed as soon as the target passed the
    item, the estimate's jitter ended the approach at 5.65 m (item 21)."""
    pts = PATTERNS["table-7.1"]()[:25]
    start = START_OF["table-7.1"]
    speed, tol = _remus_tolerance(0.0)
    s = ServiceProcess(tmp_path, "--set", f"sitl.start=[{','.join(map(str, start))}]", "--nav", "dvl-ins",
                       "--set", "vehicle.preset=remus100", speedup=0)
    try:
        f = fly(s.gcs(), mission_items(pts), pts, start, speed, timeout=200.0, name="table-7.1")
    finally:
        s.stop()
    assert not f.faults and f.complete and f.in_order, (f.faults, f.reached, f.texts[-5:])
    assert f.worst_reach <= ACCEPT + tol, f.reach_distance


@pytest.mark.parametrize("name", ["sub_mission.txt", "sub_mission_short.txt"])
def test_ardusub_autotest_mission_flies_and_surfaces(tmp_path, name):
    """ArduPilot's own dive missions as MAVProxy's `wp load` sends them (home row included), with the
    SITL home at the first way-point: NAV_LOITER_TURNS climbs on a 50 m helix, NAV_LAND surfaces."""
    items = wpl_items(ARDUSUB / name)
    lat, lon = items[1].x, items[1].y
    s = ServiceProcess(tmp_path, "--set", f"home.lat={lat}", "--set", f"home.lon={lon}",
                       "--set", "sitl.start=[-5.0,0.0,45.0,0.0]", speedup=0)
    try:
        g = s.gcs()
        f = fly(g, items, [(math.nan,) * 3] * 5, (0, 0, 0), SPEED, timeout=300.0, name=name)
        depth = None
        m = g.recv("GLOBAL_POSITION_INT", 5.0)
        if m is not None:
            depth = -m.relative_alt / 1000.0
    finally:
        s.stop()
    assert not f.faults, f.faults
    assert f.complete and f.reached == [1, 2, 3, 4, 5], (f.reached, f.texts[-5:])
    assert depth is not None and depth < 1.0  # on the surface (the climb ends at depth 0)


def test_wrong_home_is_refused_at_start(tmp_path):
    """The same mission with the vehicle's home left in Zurich: the first way-point is ~9,500 km
    away, so MISSION_START is refused with the reason (PX4's MIS_DIST_1WP rule)."""
    items = wpl_items(ARDUSUB / "sub_mission_short.txt")
    s = ServiceProcess(tmp_path, speedup=0)
    try:
        g = s.gcs()
        g.upload(items)
        assert g.arm() == 0
        assert g.mission_start() != 0
        assert g.said("mission.max_first_distance", 3.0)
    finally:
        s.stop()
