"""The command line: help, sim (scenario files and figures), demo."""

import json
import subprocess
import sys

import numpy as np

from auvmission.service.cli import main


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
