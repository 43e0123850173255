"""The command line: help, sim (scenario files and figures), demo."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from auvmission.service.cli import main

ROOT = Path(__file__).resolve().parents[1]


def test_help_reads_well():
    out = subprocess.run([sys.executable, "-m", "auvmission.service.cli", "--help"], capture_output=True, text=True)
    assert out.returncode == 0
    for cmd in ("plan", "sim", "sitl", "serve", "demo"):
        assert cmd in out.stdout
    sitl = subprocess.run([sys.executable, "-m", "auvmission.service.cli", "sitl", "--help"], capture_output=True, text=True)
    assert "--demo" in sitl.stdout and "--speedup" in sitl.stdout


def test_sim_writes_metrics_series_and_figures(tmp_path, capsys):
    assert main(["sim", "--list"]) == 0
    assert "U-ON-ILOS" in capsys.readouterr().out
    assert main(["sim", "U-OFF", "--t-end", "6", "--out-dir", str(tmp_path)]) == 0
    d = tmp_path / "U-OFF"
    m = json.loads((d / "metrics.json").read_text())
    assert m["scenario"] == "U-OFF" and m["t_end_s"] >= 5.9 and m["n_faults"] == 0
    s = np.load(d / "series.npz")
    assert s["eta"].shape[1] == 6 and len(s["t"]) > 50
    assert (d / "series.csv").stat().st_size > 1000
    for f in ("path.png", "velocities.png", "inputs.png", "errors.png"):
        assert (d / f).stat().st_size > 10_000
    assert main(["sim", "F-NOM", "--t-end", "20", "--out-dir", str(tmp_path), "--no-plot"]) == 0
    assert abs(json.loads((tmp_path / "F-NOM" / "metrics.json").read_text())["F-NOM"]["K_P"] - 0.25) < 1e-12
    assert main(["sim", "NOPE"]) == 2


def test_sim_at_a_fixed_rate_reports_the_gain_check(tmp_path, capsys):
    assert main(["sim", "U-OFF", "--t-end", "3", "--rate", "50", "--out-dir", str(tmp_path), "--no-plot"]) == 0
    assert "rate_check" in capsys.readouterr().err


def test_demo_plans_table_7_1(tmp_path):
    assert main(["demo", "--out-dir", str(tmp_path)]) == 0
    data = np.loadtxt(tmp_path / "table-7.1-path.csv", delimiter=",", skiprows=1)
    assert data[-1, 0] == 75.0 and (tmp_path / "table-7.1-path.png").exists()


def test_plan_refuses_bad_options_cleanly_and_creates_output_folders(tmp_path, capsys):
    wpl = str(ROOT / "deploy" / "missions" / "table-7.1.waypoints")
    assert main(["plan", wpl, "--global-sigma", "-o", str(tmp_path / "a.csv")]) == 2
    assert "--kind quintic" in capsys.readouterr().err and not (tmp_path / "a.csv").exists()
    assert main(["plan", wpl, "--plot", str(tmp_path / "p.jpgx"), "-o", str(tmp_path / "b.csv")]) == 2
    assert "unknown figure format 'jpgx'" in capsys.readouterr().err and not (tmp_path / "b.csv").exists()
    out, fig = tmp_path / "new" / "c.csv", tmp_path / "other" / "c.png"
    assert main(["plan", wpl, "-o", str(out), "--plot", str(fig)]) == 0
    assert out.exists() and fig.exists()


def test_integer_config_keys_take_integral_floats():
    from auvmission.service.config import ConfigError, load_config

    assert load_config(None, ["control.window=7.0"])["control"]["window"] == 7
    with pytest.raises(ConfigError, match="control.window must be an integer"):
        load_config(None, ["control.window=7.5"])


def test_sitl_demo_ends_with_the_vehicles_reason_when_it_holds(tmp_path):
    """`sitl --demo` stops (exit 1, the vehicle's STATUSTEXT in the log) when the vehicle pauses
    the mission, instead of waiting for a completion that never comes. The case is remus100 in
    a 0.3 m/s cross current with the look-ahead sized for still water (mission.design_current = 0:
    delta 0.52 m instead of 5.64 m, and the turn radius 28.2 m instead of 40.5 m), which faults
    within the first items (service/vehicle.py)."""
    out = subprocess.run([sys.executable, "-m", "auvmission.service.cli", "sitl", "--demo", "--speedup", "0",
                          "--set", "vehicle.preset=remus100", "--set", "sitl.current=[0.0,0.3,0.0]",
                          "--set", "mission.design_current=0",
                          "--set", f"store.path=\"{tmp_path / 'store.json'}\"",
                          "--set", "mavlink.listen=\"127.0.0.1:0\""],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 1, out.stderr[-2000:]
    assert "stopped the mission and holds (controller fault" in out.stderr + out.stdout
