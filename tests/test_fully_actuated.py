"""Fully actuated control (ch. 4 / App. 9): gains, quintic, GESO, and the F scenarios."""

import math

import numpy as np
import pytest

from auvmission.control.fully_actuated import GESO, ackermann, clutch, pd_gains, vertical_quintic
from auvmission.service.tools.fa_scenarios import VehicleModel, reference_9_1, run_fully_actuated
from auvmission.vehicle_sim import load_preset


def test_pole_placement_gains_of_app_9():
    KP, KD = pd_gains(0.1, 0.95, 0.95)
    assert KD == pytest.approx(1.0) and KP == pytest.approx(0.25)
    assert pd_gains(0.1, 0.0, 0.0) == pytest.approx((1 / 0.01, 2 / 0.1))  # deadbeat
    with pytest.raises(ValueError):
        pd_gains(0.1, 1.2, 0.5)


def test_vertical_quintic():
    Tz, f = vertical_quintic(0.0, 20.0, 0.4)
    assert Tz == pytest.approx(93.75)
    ts = np.linspace(0, Tz, 2001)
    w = np.array([f(t)[1] for t in ts])
    assert w.max() == pytest.approx(0.4, rel=1e-9) and ts[w.argmax()] == pytest.approx(Tz / 2, abs=0.05)
    assert f(0)[:2] == (0.0, 0.0) and f(Tz)[0] == pytest.approx(20) and abs(f(Tz)[1]) < 1e-12
    assert f(200.0)[0] == pytest.approx(20.0)


def test_clutch():
    assert clutch(0.0) == 0.0 and clutch(6.01) == 1.0 and clutch(100) == 1.0
    s = [clutch(t) for t in np.linspace(0, 6, 100)]
    assert np.all(np.diff(s) >= 0)


@pytest.mark.parametrize("last", ["identity", "zero_as_printed"])
def test_geso_observer_poles(last):
    g = GESO(0.1, 4, last_block=last)
    poles = [0.02, 0.03, 0.04, 0.05, 0.06, 0.07]
    Acl = g.A - np.outer(g.L, g.C)
    assert np.allclose(np.poly(Acl), np.poly(poles), atol=1e-10)
    assert np.allclose(np.sort(np.linalg.eigvals(Acl).real), poles, atol=1e-4)


def test_ackermann_general():
    A = np.array([[0, 1.0], [-2, -3]])
    C = np.array([1.0, 0])
    L = ackermann(A, C, [0.1, 0.2])
    assert np.allclose(np.sort(np.linalg.eigvals(A - np.outer(L, C))), [0.1, 0.2])


def test_reference_reproduces_printed_heading():
    _, eta_d, info = reference_9_1()
    assert info["psi_f"] == pytest.approx(0.9409, abs=5e-4)
    assert info["T_z"] == pytest.approx(93.75)


def test_f_nom_tracks_to_machine_precision():
    """Euler plant, exact model, e(0) = e(1) = 0: (4.17) holds exactly, so the error stays ~1e-12."""
    r = run_fully_actuated("F-NOM", t_end=400.0, consistent_start=True)
    assert max(r.metrics["max_abs_error"]) < 1e-9
    assert r.metrics["K_P"] == pytest.approx(0.25) and r.metrics["K_D"] == pytest.approx(1.0)


def test_f_nom_error_follows_the_double_pole():
    """With an initial error, e_i(k) = (c1 + c2 k) 0.95^k exactly (4.21)."""
    r = run_fully_actuated("F-NOM", t_end=60.0, eta0_error=[0.5, -0.3, 0.2, 0.05, 0.02, -0.1], consistent_start=True)
    e = r.series["eta"] - r.series["eta_d"]
    k = np.arange(len(e))
    for i in range(6):
        c1 = e[0, i]
        c2 = e[1, i] / 0.95 - c1
        assert np.allclose(e[:, i], (c1 + c2 * k) * 0.95**k, atol=1e-9)


def test_f_geso_rejects_the_disturbance():
    off = run_fully_actuated("F-GESO", geso=False)
    on = run_fully_actuated("F-GESO", geso=True)
    ratio = off.metrics["rms_position_error_m_after_300s"] / on.metrics["rms_position_error_m_after_300s"]
    assert ratio > 100  # measured ~2e5; the spec's soft check asks for >= 3
    assert on.metrics["rms_attitude_error_rad_after_300s"] < 0.01 * off.metrics["rms_attitude_error_rad_after_300s"]
    # effort: surge within 20 %, and the observer does not cost more in total
    assert on.metrics["tau_rms_after_300s"][0] == pytest.approx(off.metrics["tau_rms_after_300s"][0], rel=0.2)
    assert np.linalg.norm(on.metrics["tau_rms_after_300s"]) <= np.linalg.norm(off.metrics["tau_rms_after_300s"])
    # q1_hat tracks J(eta(k+1)) M^-1 d(k) a few samples after the onset
    p = load_preset()
    vm = VehicleModel(p)
    s = on.series
    for k in np.flatnonzero(s["t"] >= 320)[::500]:
        tk = s["t"][k]
        d = np.array([10 * math.sin(2 * math.pi * 0.01 * tk), 0, 0, 0, 0, 10 * math.sin(2 * math.pi * 0.01 * tk)])
        eta1 = s["eta"][k + 1]
        true = vm.J(eta1) @ np.linalg.solve(p.M, d)
        assert np.allclose(s["q1_hat"][k], true, atol=0.02 * np.abs(true).max() + 1e-6)
