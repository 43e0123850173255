"""Mission files (WPL 110, CSV), geodetic conversion, and the `plan` CLI."""

import math

import numpy as np
import pytest

from auvmission.service.cli import main
from auvmission.service.mission.geodesy import Home, geodetic_to_ned, ned_to_geodetic
from auvmission.service.mission.files import MissionFileError, read_csv, read_mission, read_wpl, write_wpl

HOME = Home(47.3977, 8.5456, 488.0)


def wpl(rows, header="QGC WPL 110"):
    return header + "\n" + "\n".join("\t".join(str(v) for v in r) for r in rows) + "\n"


def exact_ned(home: Home, lat, lon, alt):
    """Exact geodetic -> local tangent plane via ECEF (WGS-84); down from altitude."""
    a, e2 = 6378137.0, 6.69437999014e-3

    def ecef(la, lo, h):
        la, lo = math.radians(la), math.radians(lo)
        n = a / math.sqrt(1 - e2 * math.sin(la) ** 2)
        return np.array([(n + h) * math.cos(la) * math.cos(lo), (n + h) * math.cos(la) * math.sin(lo),
                         (n * (1 - e2) + h) * math.sin(la)])

    d = ecef(lat, lon, home.alt) - ecef(home.lat, home.lon, home.alt)
    la, lo = math.radians(home.lat), math.radians(home.lon)
    north = -math.sin(la) * math.cos(lo) * d[0] - math.sin(la) * math.sin(lo) * d[1] + math.cos(la) * d[2]
    east = -math.sin(lo) * d[0] + math.cos(lo) * d[1]
    return north, east


@pytest.mark.parametrize("dist", [100.0, 1000.0, 3000.0])
@pytest.mark.parametrize("bearing", [0.0, 0.8, 2.4, 4.0])
def test_flat_earth_error_within_the_stated_bound(dist, bearing):
    n0, e0 = dist * math.cos(bearing), dist * math.sin(bearing)
    lat, lon, alt = ned_to_geodetic(HOME, n0, e0, 10.0)
    x, y, z = geodetic_to_ned(HOME, lat, lon, alt)
    assert (x, y, z) == pytest.approx((n0, e0, 10.0), abs=1e-6)  # round trip
    ne, ee = exact_ned(HOME, lat, lon, alt)
    bound = dist**2 * math.tan(math.radians(abs(HOME.lat))) / 6.37e6 + dist**3 / 6.37e6**2
    assert math.hypot(x - ne, y - ee) <= bound


def test_wpl_with_home_row_relative_and_local_items(tmp_path):
    f = tmp_path / "m.waypoints"
    lat, lon, _ = ned_to_geodetic(HOME, 100.0, 50.0, 0.0)
    f.write_text(wpl([
        [0, 1, 0, 16, 0, 0, 0, 0, HOME.lat, HOME.lon, HOME.alt, 1],
        [1, 0, 3, 16, 0, 2.0, 0, 0, lat, lon, -5.0, 1],
        [2, 0, 2, 178, 1, 0.8, -1, 0, 0, 0, 0, 1],
        [3, 0, 1, 16, 0, 0, 0, 0, 10.0, 20.0, 7.5, 1],
        [4, 0, 0, 16, 0, 0, 0, 0, lat, lon, HOME.alt - 3.0, 1],
    ]))
    m = read_wpl(f)
    assert m.home == HOME
    wps = m.waypoints()
    assert [w.seq for w in wps] == [0, 2, 3]
    assert wps[0].ned == pytest.approx((100.0, 50.0, 5.0), abs=1e-6)
    assert wps[0].acceptance_radius == 2.0
    assert wps[1].ned == (10.0, 20.0, 7.5)
    assert m.items[1].command == 178 and m.items[1].param2 == 0.8  # the speed change before it
    assert wps[2].ned == pytest.approx((100.0, 50.0, 3.0), abs=1e-6)
    # write and read back: same items
    g = tmp_path / "back.waypoints"
    write_wpl(g, m)
    m2 = read_wpl(g)
    assert m2.items == m.items and m2.home == m.home


@pytest.mark.parametrize("row,line,msg", [
    ([1, 0, 3, 16, 0, 0, 0, 0, 95.1, 8.5, -1, 1], 3, "latitude 95.1 out of range"),
    ([1, 0, 3, 16, 0, 0, 0, 0, 47.0, 181.0, -1, 1], 3, "longitude 181.0"),
    ([1, 0, 3, 16, 0, 0, 0, 0, 47.0, 8.5, 4.0, 1], 3, "above the surface"),
    ([1, 0, 3, 16, 0, 0, 0, 0, "nan", 8.5, -1, 1], 3, "latitude nan"),
    ([1, 0, 3, 16, 0, 0, 0, 0, 47.0, 8.5, 1], 3, "expected 12 fields, got 11"),
    ([1, 0, 3, 16, 0, "x", 0, 0, 47.0, 8.5, -1, 1], 3, "'x' is not a number"),
    ([1, 0, 3, 183, 0, 0, 0, 0, 47.0, 8.5, -1, 1], 3, "command 183 is not supported"),
    ([1, 0, 11, 16, 0, 0, 0, 0, 47.0, 8.5, -1, 1], 3, "frame 11 is not supported"),
    ([5, 0, 3, 16, 0, 0, 0, 0, 47.0, 8.5, -1, 1], 3, "sequence number 5, expected 1"),
])
def test_malformed_wpl_lines_name_line_and_problem(tmp_path, row, line, msg):
    f = tmp_path / "bad.waypoints"
    f.write_text(wpl([[0, 1, 0, 16, 0, 0, 0, 0, HOME.lat, HOME.lon, HOME.alt, 1], row]))
    with pytest.raises(MissionFileError, match=msg) as e:
        read_wpl(f)
    assert e.value.line == line and f"bad.waypoints:{line}:" in str(e.value)


def test_wpl_header_required(tmp_path):
    f = tmp_path / "m.waypoints"
    f.write_text("QGC WPL 100\n")
    with pytest.raises(MissionFileError, match="header"):
        read_wpl(f)


def test_global_items_without_home_are_refused(tmp_path):
    f = tmp_path / "m.waypoints"
    f.write_text(wpl([[0, 0, 3, 16, 0, 0, 0, 0, 47.0, 8.5, -1, 1]]))
    with pytest.raises(ValueError, match="home"):
        read_wpl(f).waypoints()
    assert read_wpl(f, Home(47.0, 8.5)).waypoints()[0].ned == pytest.approx((0, 0, 1))


def test_csv(tmp_path):
    f = tmp_path / "m.csv"
    f.write_text("x,y,z\n# comment\n0,0,1\n10,0,2,0.7\n20,5,3\n")
    m = read_csv(f)
    wps = m.waypoints()
    assert [w.ned for w in wps] == [(0, 0, 1), (10, 0, 2), (20, 5, 3)]
    assert [(i.command, i.param2) for i in m.items[1:3]] == [(178, 0.7), (16, 0.0)]  # speed change, then way-point
    for text, msg in [("0,0\n", "expected x,y,z"), ("0,0,-1\n", "above the surface"), ("0,a,1\n", "'a'"),
                      ("0,0,inf\n", "not finite"), ("", "no way-points")]:
        f.write_text(text)
        with pytest.raises(MissionFileError, match=msg):
            read_mission(f)


def test_plan_cli_writes_path_csv_and_plot(tmp_path):
    from auvmission.planner import table_7_1

    f = tmp_path / "t71.csv"
    np.savetxt(f, table_7_1(), delimiter=",", header="x,y,z", comments="")
    out, fig = tmp_path / "path.csv", tmp_path / "path.png"
    assert main(["plan", str(f), "--window", "7", "-o", str(out), "--plot", str(fig), "--step", "0.5"]) == 0
    data = np.loadtxt(out, delimiter=",", skiprows=1)
    assert data.shape == (151, 13)
    on_wp = data[::2]
    assert np.abs(on_wp[:, 1:4] - table_7_1()).max() < 1e-8  # CSV has 10 significant digits
    assert fig.stat().st_size > 10_000


def test_plan_cli_reports_errors_without_traceback(tmp_path, capsys):
    f = tmp_path / "dup.csv"
    f.write_text("0,0,1\n0,0,1\n")
    assert main(["plan", str(f)]) == 2
    assert "way-point 1: duplicates way-point 0" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["plan", str(f), "--window", "3"])


def test_deploy_examples_stay_valid():
    from pathlib import Path

    from auvmission.planner import table_7_1
    from auvmission.service.config import DEFAULTS, load_config

    root = Path(__file__).resolve().parents[1] / "deploy"
    assert load_config(str(root / "config.example.toml")) == DEFAULTS
    wps = np.array([w.ned for w in read_mission(root / "missions" / "table-7.1.waypoints").waypoints()])
    assert np.abs(wps - table_7_1()).max() < 1e-3  # 1e-7 deg WPL precision ~ 1 cm at most


def test_qgc_plan_round_trip_and_errors(tmp_path):
    import json

    from auvmission.planner import table_7_1
    from auvmission.service.tools.gcs import items_from_ned
    from auvmission.service.mission.files import Mission, read_plan, write_plan

    m = Mission(items_from_ned(table_7_1()[:5], HOME, speed=0.8), HOME)
    f = tmp_path / "m.plan"
    write_plan(f, m)
    back = read_mission(f)
    assert back.home == HOME and repr(back.items) == repr(m.items)  # NaN param4 survives as null
    assert np.abs(np.array([w.ned for w in back.waypoints()]) - table_7_1()[:5]).max() < 1e-6
    data = json.loads(f.read_text())
    data["mission"]["items"][2]["params"][6] = 4.0  # above the surface
    f.write_text(json.dumps(data))
    with pytest.raises(MissionFileError, match="mission item 2: .*above the surface"):
        read_plan(f)
    data["mission"]["items"][2] = {"type": "ComplexItem", "complexItemType": "survey"}
    f.write_text(json.dumps(data))
    with pytest.raises(MissionFileError, match="only SimpleItem"):
        read_plan(f)
    f.write_text("{not json")
    with pytest.raises(MissionFileError, match="invalid plan file"):
        read_plan(f)


def test_wpl_item_numbers_are_the_files_seq_column(tmp_path):
    f = tmp_path / "bad.waypoints"
    f.write_text(wpl([[0, 1, 0, 16, 0, 0, 0, 0, HOME.lat, HOME.lon, HOME.alt, 1],
                      [1, 0, 3, 16, 0, 0, 0, 0, 47.0, 8.5, -1, 1],
                      [2, 0, 3, 16, 0, 0, 0, 0, 95.1, 8.5, -1, 1]]))
    with pytest.raises(MissionFileError) as e:
        read_wpl(f)
    assert e.value.line == 4 and "item 2: latitude 95.1" in str(e.value) and "item 1:" not in str(e.value)


def plan_text(items, home=(47.3977, 8.5456, 488.0)):
    import json

    return json.dumps({"fileType": "Plan", "version": 1, "groundStation": "test",
                       "mission": {"version": 2, "plannedHomePosition": list(home), "items": items}}, indent=4)


def simple(**kw):
    it = {"type": "SimpleItem", "command": 16, "frame": 3, "autoContinue": True,
          "params": [0, 0, 0, None, 47.3978, 8.5457, -2.0]}
    it.update(kw)
    return {k: v for k, v in it.items() if v is not ...}


@pytest.mark.parametrize("bad,msg", [
    (simple(params=...), "mission item 1: missing field 'params'"),
    (simple(command=...), "mission item 1: missing field 'command'"),
    (simple(frame=...), "mission item 1: missing field 'frame'"),
    (simple(frame="three"), "mission item 1: field 'frame' is 'three', not an integer"),
    (simple(command=16.5), "mission item 1: field 'command' is 16.5, not an integer"),
    (simple(params=[0, 0, 0]), "mission item 1: field 'params' has 3 values, expected 7"),
    (simple(params="0,0,0"), "mission item 1: field 'params' is '0,0,0', not a list of 7 numbers"),
    (simple(params=[0, 0, 0, 0, "a", 8.5, -2]), r"mission item 1: params\[4\] \(x / latitude\) is 'a', not a number"),
    (simple(autoContinue="yes"), "mission item 1: field 'autoContinue' is 'yes', not true/false"),
    ("text", "mission item 1: expected an object"),
])
def test_plan_problems_name_the_item_the_field_and_the_line(tmp_path, bad, msg):
    f = tmp_path / "m.plan"
    f.write_text(plan_text([simple(), bad]))
    with pytest.raises(MissionFileError, match=msg) as e:
        read_mission(f)
    text = f.read_text().splitlines()
    assert e.value.line > 1 and text[e.value.line - 1].strip().startswith(("{", '"text"'))  # where item 1 begins
    assert "KeyError" not in str(e.value) and f"m.plan:{e.value.line}:" in str(e.value)


@pytest.mark.parametrize("text,msg,line", [
    ('{"fileType": "Plan", "version": 1}', "no 'mission' section", 1),
    ('{"fileType": "Plan",\n "mission": []}', "'mission' is a list, not an object", 2),
    ('{"fileType": "Plan",\n "mission": {"items": {}}}', "'mission.items' is an object, not a list", 2),
    ('{"fileType": "Plan",\n "mission": {"items": []},\n\n "x": }', "invalid JSON", 4),
    ('[1, 2]', "not a QGroundControl plan", 1),
    ('{"fileType": "Plan", "mission": {"items": [], "plannedHomePosition": [47]}}', "plannedHomePosition", 1),
])
def test_plan_structure_errors_are_clear(tmp_path, text, msg, line):
    f = tmp_path / "m.plan"
    f.write_text(text)
    with pytest.raises(MissionFileError, match=msg) as e:
        read_plan_(f)
    assert e.value.line == line and "KeyError" not in str(e.value)


def read_plan_(f):
    from auvmission.service.mission.files import read_plan

    return read_plan(f)


@pytest.mark.parametrize("name,text,line,prev", [
    ("dup.csv", "0,0,1\n10,0,1\n\n10,0,1\n", 4, 2),
    ("dup.waypoints", wpl([[0, 1, 0, 16, 0, 0, 0, 0, HOME.lat, HOME.lon, HOME.alt, 1],
                          [1, 0, 1, 16, 0, 0, 0, 0, 5.0, 0.0, 1.0, 1],
                          [2, 0, 2, 178, 1, 0.8, -1, 0, 0, 0, 0, 1],
                          [3, 0, 1, 16, 0, 0, 0, 0, 5.0, 0.0, 1.0, 1]]), 5, 3),
])
def test_duplicate_way_point_names_file_and_line(tmp_path, capsys, name, text, line, prev):
    f = tmp_path / name
    f.write_text(text)
    with pytest.raises(MissionFileError) as e:
        read_mission(f).waypoints()
    assert e.value.line == line and f"{name}:{line}:" in str(e.value)
    assert "duplicates way-point" in str(e.value) and f"line {prev}" in str(e.value)
    assert main(["plan", str(f)]) == 2
    assert f"{name}:{line}:" in capsys.readouterr().err


def test_duplicate_way_point_in_a_plan_names_its_line(tmp_path):
    f = tmp_path / "dup.plan"
    f.write_text(plan_text([simple(), simple()]))
    with pytest.raises(MissionFileError, match="mission item 1: .*duplicates") as e:
        read_mission(f).waypoints()
    assert f.read_text().splitlines()[e.value.line - 1].strip() == "{" and e.value.line > 5
