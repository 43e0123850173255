"""remus100 against Fossen's published model (PythonVehicleSimulator, commit c717e073).

Oracles: tests/reference/remus100-{coast,thrust_from_rest,rudder_step}.csv,
Fossen's own outputs (forward Euler, h = 0.01 s, rows every 0.1 s), and the
commanded actuator inputs beside them. Our model replays the same commands
(RK4, dt = 0.02 s) from the same initial velocity and actuator states.

Stated tolerance: position error <= 2 % of the distance travelled, heading
<= 2 deg, roll and pitch <= 2 deg, speed (|(u, v, w)|) and each of u, v, w
<= 2 % of the run's peak speed, actuator states <= 2 % of their range. The
measured errors are far smaller (README, "Vehicle model"); what is left is the
difference between Fossen's Euler step and RK4 (and where the input switches
within a step).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from auvmission.service.cli import main
from auvmission.vehicle_sim.replay import STATE_COLUMNS, manoeuvre, replay

REF = Path(__file__).resolve().parent / "reference"  # copied from the project's shared/reference (README there)
CASES = ["coast", "thrust_from_rest", "rudder_step"]


def _load(name):
    path = REF / f"remus100-{name}.csv"
    if not path.exists():
        pytest.skip(f"reference data {path} not present")
    return np.loadtxt(path, delimiter=",", comments="#", skiprows=3)


def fidelity(name, dt=0.02):
    """Max errors of our remus100 against one reference file."""
    ref = _load(name)
    res = replay(REF / f"remus100-{name}-inputs.csv", "remus100", None, nu0=ref[0, 7:13], dt=dt,
                 actuator0=ref[0, 13:16])
    got = res.data
    assert res.columns == STATE_COLUMNS + ["delta_r", "delta_s", "n_rpm"]
    assert len(got) == len(ref) and np.allclose(got[:, 0], ref[:, 0])
    dist = np.linalg.norm(np.diff(ref[:, 1:4], axis=0), axis=1).sum()
    U = np.linalg.norm(ref[:, 7:10], axis=1)
    ang = lambda a, b: np.degrees(np.abs(np.remainder(a - b + math.pi, 2 * math.pi) - math.pi))  # noqa: E731
    return {
        "distance_m": dist,
        "position_pct": 100 * np.linalg.norm(got[:, 1:4] - ref[:, 1:4], axis=1).max() / dist,
        "heading_deg": ang(got[:, 6], ref[:, 6]).max(),
        "roll_pitch_deg": max(ang(got[:, 4], ref[:, 4]).max(), ang(got[:, 5], ref[:, 5]).max()),
        "speed_pct": 100 * np.abs(np.linalg.norm(got[:, 7:10], axis=1) - U).max() / U.max(),
        "uvw_pct": 100 * np.abs(got[:, 7:10] - ref[:, 7:10]).max() / U.max(),
        "actuator_pct": 100 * (np.abs(got[:, 13:16] - ref[:, 13:16]).max(0) / np.array([math.radians(30), math.radians(30), 3050])).max(),
    }


@pytest.mark.parametrize("name", CASES)
def test_remus100_follows_fossens_published_model(name):
    e = fidelity(name)
    assert e["position_pct"] <= 2.0, e
    assert e["heading_deg"] <= 2.0, e
    assert e["roll_pitch_deg"] <= 2.0, e
    assert e["speed_pct"] <= 2.0, e
    assert e["uvw_pct"] <= 2.0, e
    assert e["actuator_pct"] <= 2.0, e
    # regression guard well inside the stated tolerance (measured: <= 0.17 %, 0.09 deg, 0.2 %)
    assert e["position_pct"] < 0.5 and e["heading_deg"] < 0.5 and e["speed_pct"] < 0.5, e


def test_coast_down_no_longer_diverges():
    """The issue's symptom: yaw rate swung to -0.35 rad/s within 1 s; Fossen's decays to ~0.0065."""
    ref = _load("coast")
    res = replay(REF / "remus100-coast-inputs.csv", "remus100", None, nu0=ref[0, 7:13], dt=0.02)
    r, u, t = res.column("r"), res.column("u"), res.column("t")
    assert abs(r[np.searchsorted(t, 1.0)] - ref[10, 12]) < 1e-3
    assert u[np.searchsorted(t, 5.0)] == pytest.approx(ref[50, 7], rel=0.01)


def test_manoeuvre_figures():
    tc = manoeuvre("turning-circle", "remus100")
    assert 30 < tc["tactical_diameter_m"] < 70 and tc["advance_m"] > tc["transfer_m"] > 0
    assert tc["steady_turning_diameter_m"] == pytest.approx(tc["tactical_diameter_m"], rel=0.1)
    zz = manoeuvre("zig-zag", "remus100")
    assert 0 < zz["first_overshoot_deg"] < 10 and 0 < zz["second_overshoot_deg"] < 10
    ss = manoeuvre("stern-step", "remus100")
    assert ss["steady_pitch_deg"] < 0 and ss["depth_change_30s_m"] > 0  # positive stern planes: nose down, dive


def test_cli_replay_and_bad_input(tmp_path, capsys):
    if not (REF / "remus100-coast-inputs.csv").exists():
        pytest.skip("reference data not present")
    out = tmp_path / "traj.csv"
    rc = main(["vehicle-sim", "--replay", str(REF / "remus100-coast-inputs.csv"), "--preset", "remus100",
               "--out", str(out), "--nu0", "1.5,0.1,0.05,0,0,0.05", "--dt", "0.05"])
    assert rc == 0
    lines = [ln for ln in out.read_text().splitlines() if not ln.startswith("#")]
    assert lines[0] == "t,x,y,z,phi,theta,psi,u,v,w,p,q,r,delta_r,delta_s,n_rpm"
    assert len(lines) == 1 + 301 and lines[-1].startswith("30,")

    tau = tmp_path / "tau.csv"
    tau.write_text("# surge force then a yaw moment\nt,tau_X,tau_Y,tau_Z,tau_K,tau_M,tau_N\n0,40,0,0,0,0,0\n5,40,0,0,0,0,2\n10,0,0,0,0,0,0\n")
    assert main(["vehicle-sim", "--replay", str(tau), "--out", str(tmp_path / "t2.csv")]) == 0
    data = np.loadtxt(tmp_path / "t2.csv", delimiter=",", comments="#", skiprows=3)
    assert data.shape == (101, 13) and data[-1, 7] > 0.5 and data[-1, 6] > 0
    capsys.readouterr()

    cases = {
        "t,delta_r,delta_s\n0,0,0\n1,0,0\n": ("bad.csv:1", "n_rpm"),
        "t,delta_r,delta_s,n_rpm\n0,0,0,0\n1,nan,0,0\n": ("bad.csv:3", "'delta_r'"),
        "t,delta_r,delta_s,n_rpm\n0,0,0,0\n1,0,x,0\n": ("bad.csv:3", "'delta_s'"),
        "t,delta_r,delta_s,n_rpm\n0,0,0,0\n0,0,0,0\n": ("bad.csv:3", "'t'"),
        "t,delta_r,delta_s,n_rpm\n0,0,0\n": ("bad.csv:2", "3 values"),
    }
    for text, (where, what) in cases.items():
        bad = tmp_path / "bad.csv"
        bad.write_text(text)
        assert main(["vehicle-sim", "--replay", str(bad), "--preset", "remus100", "--out", str(tmp_path / "o.csv")]) == 2
        err = capsys.readouterr().err
        assert where in err and what in err and "Traceback" not in err, err
    good = tmp_path / "good.csv"
    good.write_text("t,delta_r,delta_s,n_rpm\n0,0,0,0\n1,0,0,0\n")
    assert main(["vehicle-sim", "--replay", str(good), "--preset", "nope", "--out", str(tmp_path / "o.csv")]) == 2
    assert "unknown preset" in capsys.readouterr().err
    # the surrogate's actuators are generalised forces: it takes tau columns, not fin angles
    assert main(["vehicle-sim", "--replay", str(good), "--preset", "torpedo-2.3m", "--out", str(tmp_path / "o.csv")]) == 2
    assert "tau_X" in capsys.readouterr().err
    with pytest.raises(SystemExit) as e:
        main(["vehicle-sim", "--replay", str(good), "--nu0", "1,2"])
    assert e.value.code == 2
    assert main(["vehicle-sim", "--manoeuvre", "zig-zag", "--preset", "remus100"]) == 0
    assert "first_overshoot_deg" in capsys.readouterr().out
