"""Mission-pattern matrix flown over real UDP in lockstep; prints a markdown table.

    python tests/bench/missions.py [--only NAME ...] [--jobs 2] [--preset remus100]

Per pattern (with and without the home item, in a 0.3 m/s current from four sides with the U-ON
disturbances, and on the "dvl-ins" navigation profile through the state estimator): completion, items reached in order, worst reach distance (m from the
item when MISSION_ITEM_REACHED was sent), metres flown / sum of straight legs,
time / (legs / speed), re-acquisitions, wall time. Each row is one service process
(SITL, --speedup 0) with the vehicle at the origin heading north (the Table 7.1
row starts where the dissertation starts).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from mission_patterns import PATTERNS, START, START_OF, fly, mission_items  # noqa: E402
from service_helpers import ServiceProcess  # noqa: E402

SPEED = 0.6344
CURRENTS = {"north": (0.3, 0.0, 0.0), "east": (0.0, 0.3, 0.0), "south": (-0.3, 0.0, 0.0), "west": (0.0, -0.3, 0.0)}


def cases(preset=None):
    if preset:  # another vehicle: every pattern without and with the home item, and in currents
        for name in PATTERNS:
            for home in (False, True):
                yield name, home, None, None
        for name in ("lawnmower-100x20", "random-3d-a"):
            for cur in CURRENTS:
                yield name, False, cur, None
        return
    for name in PATTERNS:
        for home in (False, True):
            yield name, home, None, None
    for name in ("lawnmower-100x20", "lawnmower-60x10", "lawnmower-30x5", "random-3d-a", "random-3d-b"):
        for cur in CURRENTS:
            yield name, False, cur, None
    for name in ("lawnmower-60x10", "box-depth-steps", "zigzag-150", "yoyo-short", "steep-dive", "random-3d-a",
                 "out-and-back", "table-7.1"):
        yield name, False, None, "dvl-ins"


PRESET: list = []  # [name] when --preset is given


def run(case):
    name, home, cur, nav = case
    start = START_OF.get(name, START)
    pts = PATTERNS[name]()
    with tempfile.TemporaryDirectory() as d:
        extra = ["--set", f"sitl.start=[{','.join(map(str, start))}]"]
        if cur:
            c = CURRENTS[cur]
            extra += ["--set", f"sitl.current=[{','.join(map(str, c))}]", "--disturbance", "u-on"]
        if nav:
            extra += ["--nav", nav]
        if PRESET:
            extra += ["--set", f"vehicle.preset={PRESET[0]}"]
        s = ServiceProcess(Path(d), *extra, speedup=0)
        try:
            f = fly(s.gcs(), mission_items(pts, home), pts, start, speed(), timeout=900.0, name=name)
        finally:
            s.stop()
    return case, f


def speed() -> float:
    if not PRESET:
        return SPEED
    from auvmission.service.vehicle import cruise
    from auvmission.vehicle_sim import load_preset

    return cruise(load_preset(PRESET[0]), {"speed": "auto", "delta": "auto"})[0]


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--only", nargs="*", default=None, help="pattern names")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--preset", help="fly another vehicle preset (its cruise speed): every pattern, two in currents")
    a = ap.parse_args()
    if a.preset:
        PRESET.append(a.preset)
    todo = [c for c in cases(a.preset) if not a.only or c[0] in a.only]
    print("| pattern | home item | current 0.3 m/s + U-ON | navigation | complete | in order | worst reach (m) |"
          " flown / legs | time / (legs / speed) | re-acquisitions | wall (s) |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    with ThreadPoolExecutor(a.jobs) as ex:
        for (name, home, cur, nav), f in ex.map(run, todo):
            ratio = f.flown / f.legs if f.complete else float("nan")
            tratio = f.duration / (f.legs / speed()) if f.complete else float("nan")
            print(f"| {name} | {'yes' if home else 'no'} | {cur or '-'} | {nav or 'exact'} | {'yes' if f.complete else 'NO'} | "
                  f"{'yes' if f.in_order else 'NO'} | {f.worst_reach:.2f} | {ratio:.2f} | {tratio:.2f} | "
                  f"{f.reacquisitions} | {f.wall:.0f} |" + (f" {f.faults[0]}" if f.faults else ""), flush=True)


if __name__ == "__main__":
    main()
