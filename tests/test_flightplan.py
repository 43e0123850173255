"""Mission items -> legs: the home-item rule, every supported command, DO_JUMP, speed conditions."""

import math
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import common as mav

from auvmission.service.mission.flightplan import MAX_LEGS, build_plan
from auvmission.service.mission.geodesy import Home, geodetic_to_ned
from auvmission.service.mission import MissionError, MissionItem, has_home_item, validate_item

HOME = Home(47.3977, 8.5456, 0.0)
REL = mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
LOCAL = mav.MAV_FRAME_LOCAL_NED
ARDUSUB = Path(__file__).resolve().parent / "reference" / "ardusub"


def wp(seq, x, y, z, cmd=mav.MAV_CMD_NAV_WAYPOINT, p1=0.0, p2=0.0, p3=0.0, frame=LOCAL):
    return MissionItem(seq, frame, cmd, p1, p2, p3, 0.0, x, y, z)


def do(seq, cmd, p1=0.0, p2=0.0):
    return MissionItem(seq, mav.MAV_FRAME_MISSION, cmd, p1, p2)


def wpl_items(path: Path) -> list[MissionItem]:
    """Every row of a WPL file as MAVProxy's `wp load` uploads it (item 0, the home row, included)."""
    out = []
    for line in path.read_text().splitlines()[1:]:
        t = line.split()
        seq, cur, frame, cmd = (int(v) for v in t[:4])
        p = [float(v) for v in t[4:11]]
        out.append(MissionItem(seq, frame, cmd, *p, current=cur, autocontinue=int(float(t[11]))))
    return out


def test_home_item_rule():
    home = MissionItem(0, mav.MAV_FRAME_GLOBAL, mav.MAV_CMD_NAV_WAYPOINT, 0, 0, 0, 0, 47.0, 8.0, 500.0)
    body = [wp(1, 10, 0, 5, frame=REL)]
    assert has_home_item([home] + body)
    assert not has_home_item([home] + body, "no")
    assert has_home_item(body, "yes") and not has_home_item(body)
    # all items absolute: item 0 is a way-point of the mission, not a home row
    absolute = [home, MissionItem(1, mav.MAV_FRAME_GLOBAL, mav.MAV_CMD_NAV_WAYPOINT, 0, 0, 0, 0, 47.0, 8.0, 490.0)]
    assert not has_home_item(absolute)
    with pytest.raises(ValueError):
        has_home_item(body, "maybe")


@pytest.mark.parametrize("name", ["sub_mission.txt", "sub_mission_short.txt"])
def test_ardusub_autotest_missions_become_legs(name):
    items = wpl_items(ARDUSUB / name)
    for it in items:
        validate_item(it)  # NAV_LOITER_TURNS and NAV_LAND are supported now
    first = items[1]
    home = Home(first.x, first.y, 0.0)  # SITL home at the first way-point
    fp = build_plan(items, home, turn_radius=5.0, speed=0.6)
    seqs = [leg.seq for leg in fp.legs if leg.report]
    assert seqs == [1, 2, 3, 4, 5]  # the home row is never flown
    loiter = next(leg for leg in fp.legs if leg.seq == 4)
    assert loiter.orbit_turns == 1.0 and loiter.orbit_radius == 50.0 and loiter.ned[2] == pytest.approx(25.0)
    land = fp.legs[-1]
    assert land.seq == 5 and land.terminal and land.ned[2] == 0.0
    x, y, _ = geodetic_to_ned(home, items[5].x, items[5].y, 0.0)
    assert land.ned[:2] == pytest.approx((x, y))
    assert fp.legs[-2].ned == pytest.approx((x, y, 25.0))  # the way to the surfacing point at the current depth


def test_rtl_land_here_and_nothing_after():
    items = [wp(0, 10, 0, 5), do(1, mav.MAV_CMD_NAV_LAND), wp(2, 50, 0, 5)]
    fp = build_plan(items, HOME)
    assert [leg.ned for leg in fp.legs] == [(10.0, 0.0, 5.0), (10.0, 0.0, 0.0)]
    items = [wp(0, 10, 20, 5), do(1, mav.MAV_CMD_NAV_RETURN_TO_LAUNCH)]
    fp = build_plan(items, HOME)
    assert [leg.ned for leg in fp.legs] == [(10.0, 20.0, 5.0), (0.0, 0.0, 5.0), (0.0, 0.0, 0.0)]
    assert [leg.report for leg in fp.legs] == [True, False, True] and fp.legs[-1].terminal


def test_loiters_as_orbits():
    r_min, speed = 6.0, 0.5
    items = [wp(0, 10, 0, 5, cmd=mav.MAV_CMD_NAV_LOITER_TIME, p1=120.0, p3=-8.0),
             wp(1, 40, 0, 5, cmd=mav.MAV_CMD_NAV_LOITER_TURNS, p1=2.0, p3=3.0),
             wp(2, 40, 0, 15, cmd=mav.MAV_CMD_NAV_LOITER_TO_ALT, p2=10.0),
             wp(3, 80, 0, 5, p1=30.0),  # hold 30 s: an orbit of 30 s at R_min
             wp(4, 99, 0, 5, cmd=mav.MAV_CMD_NAV_LOITER_UNLIM, p3=7.0),
             wp(5, 120, 0, 5)]
    fp = build_plan(items, HOME, turn_radius=r_min, speed=speed)
    legs = fp.legs
    assert legs[0].orbit_turns == pytest.approx(120.0 * speed / (2 * math.pi * 8.0)) and legs[0].orbit_radius == -8.0
    assert legs[1].orbit_turns == 2.0 and legs[1].orbit_radius == 3.0  # the shaper enforces R_min
    assert legs[2].ned == (40.0, 0.0, 5.0) and not legs[2].report and legs[3].ned == (40.0, 0.0, 15.0)
    assert legs[4].orbit_turns == pytest.approx(30.0 * speed / (2 * math.pi * r_min))
    assert math.isinf(legs[5].orbit_turns) and legs[-1].seq == 4  # nothing after an unlimited loiter


def test_do_jump_repeats_and_is_bounded():
    items = [wp(0, 10, 0, 5), wp(1, 30, 0, 5), do(2, mav.MAV_CMD_DO_JUMP, 0, 2), wp(3, 50, 0, 5)]
    fp = build_plan(items, HOME)
    assert [leg.seq for leg in fp.legs] == [0, 1, 0, 1, 0, 1, 3]
    with pytest.raises(MissionError) as e:
        build_plan([wp(0, 10, 0, 5), do(1, mav.MAV_CMD_DO_JUMP, 7, 1)], HOME)
    assert e.value.code == mav.MAV_MISSION_INVALID_PARAM1
    with pytest.raises(MissionError) as e:
        validate_item(do(1, mav.MAV_CMD_DO_JUMP, 0, -1))  # unbounded
    assert e.value.code == mav.MAV_MISSION_INVALID_PARAM2
    survey = [wp(k, 10 + k, 0, 5) for k in range(30)] + [do(30, mav.MAV_CMD_DO_JUMP, 0, 1000)]
    with pytest.raises(MissionError) as e:
        build_plan(survey, HOME)  # 30 legs x 1001 passes
    assert e.value.code == mav.MAV_MISSION_NO_SPACE and str(MAX_LEGS) in str(e.value)


def test_speed_changes_and_their_conditions():
    items = [do(0, mav.MAV_CMD_DO_CHANGE_SPEED, 1, 0.8), wp(1, 10, 0, 5),
             do(2, mav.MAV_CMD_CONDITION_DISTANCE, 15.0), do(3, mav.MAV_CMD_DO_CHANGE_SPEED, 1, 1.0),
             wp(4, 50, 0, 5), do(5, mav.MAV_CMD_CONDITION_DELAY, 20.0), do(6, mav.MAV_CMD_DO_CHANGE_SPEED, 1, -2),
             do(7, mav.MAV_CMD_DO_CHANGE_SPEED, 1, -1), wp(8, 90, 0, 5)]
    fp = build_plan(items, HOME)
    assert [c.speed for c in fp.initial_speed] == [0.8]
    assert [(c.speed, c.distance, c.delay) for c in fp.legs[0].speed_changes] == [(1.0, 15.0, 0.0)]
    assert [(c.speed, c.delay) for c in fp.legs[1].speed_changes] == [(None, 20.0)]  # -2: default; -1: no change
    with pytest.raises(MissionError) as e:
        build_plan(items, HOME, max_speed=0.9)
    assert e.value.code == mav.MAV_MISSION_INVALID_PARAM2 and "0.90 m/s" in str(e.value)


def test_unsupported_command_is_named():
    with pytest.raises(MissionError) as e:
        validate_item(do(3, mav.MAV_CMD_DO_SET_SERVO, 1, 1500))
    assert e.value.code == mav.MAV_MISSION_UNSUPPORTED and "item 3" in str(e.value)


def test_absolute_altitude_above_the_surface_is_refused_against_home():
    home = Home(47.3977, 8.5456, 430.0)  # a lake 430 m above sea level
    ok = MissionItem(0, mav.MAV_FRAME_GLOBAL, mav.MAV_CMD_NAV_WAYPOINT, 0, 0, 0, 0, 47.3978, 8.5456, 425.0)
    assert build_plan([ok], home).legs[0].ned[2] == pytest.approx(5.0)
    above = MissionItem(0, mav.MAV_FRAME_GLOBAL, mav.MAV_CMD_NAV_WAYPOINT, 0, 0, 0, 0, 47.3978, 8.5456, 440.0)
    with pytest.raises(MissionError) as e:
        build_plan([above], home)
    assert e.value.code == mav.MAV_MISSION_INVALID_PARAM7 and "10.00 m above the surface" in str(e.value)
