"""Mission store (service/mission/store.py): atomic writes, and no file content or path stops the service."""

import json
import os

import pytest
from pymavlink.dialects.v20 import common as mav

from auvmission.service.mission.geodesy import Home
from auvmission.service.mission import MissionItem
from auvmission.service.mission.store import MissionStore, StoreError

HOME = Home(47.3977, 8.5456, 488.0)


def items(n=3):
    return tuple(MissionItem(k, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT, mav.MAV_CMD_NAV_WAYPOINT, x=47.0 + k * 1e-4, y=8.0,
                             z=-5.0) for k in range(n))


def leftovers(d):
    return sorted(p.name for p in d.iterdir() if ".tmp" in p.name)


def test_round_trip_and_no_temp_file(tmp_path):
    st = MissionStore(tmp_path / "m.json")
    st.save(items(), HOME)
    got, home, problem = st.load()
    assert got == items() and home == HOME and problem is None
    assert leftovers(tmp_path) == []


@pytest.mark.parametrize("parent", ["file", "file/below"])
def test_parent_path_that_is_a_regular_file_is_a_store_error(tmp_path, parent):
    (tmp_path / "file").write_text("not a directory")
    st = MissionStore(tmp_path / parent / "m.json")
    with pytest.raises(StoreError, match="could not store the mission"):
        st.save(items(), HOME)
    assert st.load() == ((), None, None)  # and loading from there is "no mission", not a crash


@pytest.mark.parametrize("content", [
    "[]", "null", "42", '"text"', "true", '{"version": 1}', '{"version": 1, "items": {}}',
    '{"version": 1, "items": [1, 2]}', '{"version": 1, "items": [{"seq": 0}]}',
    '{"version": 1, "items": [], "home": [1, 2, 3]}', '{"version": 1, "items": [], "home": {"lat": "x"}}',
    '{"version": 1, "items": [], "home": {"lat": 95, "lon": 0, "alt": 0}}',
    '{"version": 2, "items": []}', '{"version": 1, "items": [{"seq": 0, "frame": 3, "command": 16, "param1": 0, '
    '"param2": 0, "param3": 0, "param4": 0, "x": 47, "y": 8, "z": -1, "current": 300, "autocontinue": 1}]}',
    "[" * 100000, b"\xff\xfe garbage",
])
def test_any_wrong_content_is_moved_aside_and_reported(tmp_path, content):
    f = tmp_path / "m.json"
    f.write_bytes(content if isinstance(content, bytes) else content.encode())
    got, home, problem = MissionStore(f).load()
    assert got == () and home is None
    assert "unreadable" in problem and "moved to m.json.corrupt-" in problem
    assert not f.exists() and len(list(tmp_path.glob("m.json.corrupt-*"))) == 1


def test_a_wrong_item_is_reported_with_its_position(tmp_path):
    f = tmp_path / "m.json"
    MissionStore(f).save(items(), HOME)
    data = json.loads(f.read_text())
    data["items"][1]["z"] = 7.0  # above the surface
    f.write_text(json.dumps(data))
    got, _, problem = MissionStore(f).load()
    assert got == () and "item 1" in problem


def test_two_corrupt_files_in_the_same_second_keep_both_copies(tmp_path, monkeypatch):
    import auvmission.service.mission.store as store

    monkeypatch.setattr(store.time, "time", lambda: 1_700_000_000.25)
    f = tmp_path / "m.json"
    problems = []
    for text in ("first", "second", "third"):
        f.write_text(text)
        problems.append(MissionStore(f).load()[2])
    copies = sorted(tmp_path.glob("m.json.corrupt-*"))
    assert sorted(p.read_text() for p in copies) == ["first", "second", "third"]
    assert len({p.split("moved to ")[1] for p in problems}) == 3  # each report names its own copy


def test_a_failed_move_is_reported_as_failed(tmp_path, monkeypatch):
    import auvmission.service.mission.store as store

    f = tmp_path / "m.json"
    f.write_text("null")

    def refuse(*a, **k):
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr(store.os, "replace", refuse)
    monkeypatch.setattr(store.os, "link", refuse)
    got, _, problem = MissionStore(f).load()
    assert got == () and "unreadable" in problem
    assert "moved to" not in problem and "could not be moved aside" in problem and "Permission denied" in problem


def test_temp_file_removed_when_the_write_fails(tmp_path, monkeypatch):
    import auvmission.service.mission.store as store

    f = tmp_path / "m.json"
    MissionStore(f).save(items(1), HOME)

    def broken_fsync(fd):
        raise OSError(5, "Input/output error")

    monkeypatch.setattr(store.os, "fsync", broken_fsync)
    with pytest.raises(StoreError, match="Input/output error"):
        MissionStore(f).save(items(3), HOME)
    monkeypatch.undo()
    assert leftovers(tmp_path) == []
    assert MissionStore(f).load()[0] == items(1)  # the previous file is intact


def test_temp_file_removed_when_serialising_fails(tmp_path):
    f = tmp_path / "m.json"
    with pytest.raises(StoreError):
        MissionStore(f).save([object()], HOME)  # not a dataclass: asdict raises TypeError
    assert leftovers(tmp_path) == [] and not f.exists()


def test_stale_temp_files_of_a_killed_writer_are_removed_at_start(tmp_path):
    f = tmp_path / "m.json"
    MissionStore(f).save(items(2), HOME)
    (tmp_path / ".m.json.tmp-12345").write_text('{"version": 1, "ite')
    (tmp_path / ".m.json.tmp-abc_def").write_text("")
    (tmp_path / ".other.json.tmp-1").write_text("")  # not ours: kept
    got, _, problem = MissionStore(f).load()
    assert got == items(2) and problem is None
    assert leftovers(tmp_path) == [".other.json.tmp-1"]


def test_atomic_write_fsyncs_file_and_directory_and_renames(tmp_path, monkeypatch):
    import auvmission.service.mission.store as store

    calls = []
    real_fsync, real_replace = os.fsync, os.replace
    monkeypatch.setattr(store.os, "fsync", lambda fd: (calls.append(("fsync", os.path.isdir(f"/proc/self/fd/{fd}"))),
                                                      real_fsync(fd)))
    monkeypatch.setattr(store.os, "replace", lambda a, b: (calls.append(("replace",)), real_replace(a, b)))
    MissionStore(tmp_path / "m.json").save(items(), HOME)
    assert calls == [("fsync", False), ("replace",), ("fsync", True)]


def test_file_is_strict_json_and_old_bare_nan_files_still_load(tmp_path):
    f = tmp_path / "m.json"
    nan_items = tuple(MissionItem(k, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT, mav.MAV_CMD_NAV_WAYPOINT, param4=float("nan"),
                                  x=47.0, y=8.0 + k * 1e-4, z=-2.0) for k in range(2))
    MissionStore(f).save(nan_items, HOME)
    json.loads(f.read_text(), parse_constant=lambda c: pytest.fail(f"bare {c} in the store file"))
    got, _, problem = MissionStore(f).load()
    assert problem is None and repr(got) == repr(nan_items)  # repr: NaN compares unequal
    f.write_text(f.read_text().replace("null", "NaN"))  # as written before
    got, _, problem = MissionStore(f).load()
    assert problem is None and repr(got) == repr(nan_items)
