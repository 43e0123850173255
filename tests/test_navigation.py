"""Navigation model (vehicle_sim.navigation): timing, latency, error statistics, fixes, jumps, dropouts.

Statistical tolerances are 4 standard errors of the estimator used (sample mean: sigma/sqrt(N);
sample std: sigma/sqrt(2 N_eff); lag-1 autocorrelation of an AR(1): sqrt((1 - rho^2)/N)),
so a correct model fails with probability < 1e-4 per check, while a factor-2 error in a
figure or a missing term fails for sure.
"""

import math

import numpy as np
import pytest

from auvmission.vehicle_sim.navigation import CHANNELS, PROFILES, NavModel, NavProfile, profile

X0 = np.array([1.0, 2.0, 3.0, 0.1, -0.2, 3.1])
V0 = np.array([0.5, 0.01, -0.02, 0.001, 0.002, -0.003])


def drive(m, T, h=0.02, eta=X0, nu=V0):
    out = []
    for k in range(int(round(T / h))):
        s = m.sample(k * h, eta, nu)
        if s is not None:
            out.append(s)
    return out


def err(samples):
    e = np.array([np.concatenate([s.eta, s.nu]) - np.concatenate([X0, V0]) for s in samples])
    e[:, [3, 5]] = np.remainder(e[:, [3, 5]] + math.pi, 2 * math.pi) - math.pi
    return e


def test_ideal_is_the_exact_state_at_every_call_without_copying():
    m = NavModel("ideal")
    for k in range(5):
        s = m.sample(0.02 * k, X0, V0)
        assert s.eta is X0 and s.nu is V0 and s.t == 0.02 * k and not s.fix


def test_rate_and_latency_on_the_call_grid():
    m = NavModel(profile("ideal", rate_hz=10.0, latency_s=0.05))
    got = drive(m, 2.0)
    stamps = np.array([s.t for s in got])
    assert np.allclose(stamps, 0.1 * np.arange(len(stamps)), atol=1e-9)  # one measurement per 0.1 s
    # delivered at the first 50 Hz call at or after stamp + 50 ms: 60 ms later
    assert np.allclose([s.received - s.t for s in got], 0.06, atol=1e-9)
    assert all(np.array_equal(s.eta, X0) for s in got)  # exact values, only late and slow
    assert len(got) == 20  # calls at 0 ... 1.98 s: the measurement of 1.9 s arrives at 1.96 s


@pytest.mark.parametrize("ch", list(CHANNELS))
def test_white_noise_has_the_stated_sigma_per_channel(ch):
    sig = 0.01
    m = NavModel(profile("ideal", rate_hz=50.0, white={ch: sig}), seed=3)
    e = err(drive(m, 200.0))  # N = 10,000 per state
    n = len(e)
    for i in range(12):
        if i in CHANNELS[ch]:
            assert abs(e[:, i].mean()) < 4 * sig / math.sqrt(n)
            assert abs(e[:, i].std() / sig - 1) < 4 / math.sqrt(2 * n)
        else:
            assert np.all(e[:, i] == 0)


def test_bias_is_first_order_gauss_markov():
    sig, tau, dt = 0.02, 10.0, 0.1
    m = NavModel(profile("ideal", rate_hz=1 / dt, bias={"depth": sig}, bias_tau_s=tau), seed=5)
    b = err(drive(m, 4000.0, h=dt))[:, 2]  # N = 40,000 samples, 400 correlation times
    n = len(b)
    rho = math.exp(-dt / tau)
    r1 = np.corrcoef(b[:-1], b[1:])[0, 1]
    assert abs(r1 - rho) < 4 * math.sqrt((1 - rho * rho) / n)
    n_eff = n * (1 - rho) / (1 + rho)
    assert abs(b.std() / sig - 1) < 4 / math.sqrt(2 * n_eff)


def test_drift_between_fixes_and_jumps_at_fixes():
    p = profile("ideal", rate_hz=10.0, drift_mps=0.01, drift_tau_s=1e6, fix_interval_s=10.0, fix_sigma_m=0.5)
    m = NavModel(p, seed=2)
    got = drive(m, 100.0, h=0.1)
    e = err(got)
    fix = np.array([s.fix for s in got])
    t = np.array([s.t for s in got])
    assert np.allclose(t[fix], 10.0 * np.arange(1, 10), atol=1e-6) and m.fixes == 9
    step = np.linalg.norm(np.diff(e[:, :2], axis=0), axis=1)
    # between fixes the position error moves by the drift: <= 5 sigma * 0.01 m/s * 0.1 s per sample
    assert step[~fix[1:]].max() < 5 * 0.01 * 0.1
    assert step[fix[1:]].min() > step[~fix[1:]].max()  # at a fix it jumps
    assert np.all(e[:, 2:] == 0)  # depth, attitude, velocity untouched


def test_injected_jump_is_flagged_and_stays():
    m = NavModel(profile("ideal", rate_hz=50.0), jumps=((1.0, (1.0, -2.0, 0.5)),))
    got = drive(m, 2.0)
    e = err(got)
    t = np.array([s.t for s in got])
    assert np.all(e[t < 1.0 - 1e-9] == 0)
    assert np.allclose(e[t >= 1.0 - 1e-9, :3], [1.0, -2.0, 0.5], atol=1e-12)
    assert [s.t for s in got if s.fix] == pytest.approx([1.0])


def test_dropouts_remove_whole_intervals():
    p = profile("ideal", rate_hz=10.0, dropout_per_s=0.05, dropout_s=2.0)
    got = drive(NavModel(p, seed=1), 400.0, h=0.1)
    gaps = np.diff([s.t for s in got])
    long = gaps[gaps > 0.15]
    # the measurement due when a dropout starts is lost, the first at or after its end is taken:
    # a gap of dropout_s + one period (more only for back-to-back dropouts)
    assert len(long) > 5 and long.min() > 2.1 - 1e-6 and np.median(long) == pytest.approx(2.1, abs=1e-6)


def test_seeded_and_deterministic_angles_wrapped():
    a = drive(NavModel("degraded", seed=7), 30.0)
    b = drive(NavModel("degraded", seed=7), 30.0)
    c = drive(NavModel("degraded", seed=8), 30.0)
    assert all(np.array_equal(x.eta, y.eta) and np.array_equal(x.nu, y.nu) and x.t == y.t for x, y in zip(a, b))
    assert not np.array_equal(a[-1].eta, c[-1].eta)
    assert all(-math.pi <= s.eta[5] <= math.pi for s in a)  # psi near pi: wrapped after the noise


def test_profiles_are_documented_and_validated():
    assert set(PROFILES) >= {"ideal", "dvl-ins", "surface-gnss", "degraded"}
    assert PROFILES["ideal"].is_ideal and not PROFILES["dvl-ins"].is_ideal
    assert all(p.source for p in PROFILES.values())
    with pytest.raises(ValueError, match="unknown navigation profile"):
        profile("gps")
    with pytest.raises(ValueError, match="channel"):
        NavProfile("x", white={"speed": 1.0})
    with pytest.raises(ValueError, match="rate_hz"):
        profile("dvl-ins", rate_hz=0.0)
    with pytest.raises(ValueError, match="decrease"):
        m = NavModel("dvl-ins")
        m.sample(1.0, X0, V0)
        m.sample(0.5, X0, V0)


def test_a_frame_shift_moves_the_undelivered_samples_with_it():
    """DO_SET_HOME moves the local frame (SitlBackend.shift_origin): samples the navigation system
    measured but has not delivered yet (latency) move with it, so the frame change is no jump."""
    import numpy as np

    from auvmission.service.sitl import SitlBackend
    from auvmission.vehicle_sim import load_preset
    from auvmission.vehicle_sim.navigation import NavModel

    be = SitlBackend(load_preset(), nav=NavModel("degraded", 3))
    d = np.array([100.0, -50.0, 0.0])
    for _ in range(2000):  # until a sample is in flight (100 ms latency)
        be.advance(0.005)
        be.read()
        if be.nav._pending:
            break
    assert be.nav._pending
    be.shift_origin(d)
    for _ in range(200):
        be.advance(0.005)
        after = be.read()
        # every state read after the shift is in the new frame: within the profile's error of the truth
        assert np.all(np.abs(after.eta[:3] - be.truth()[0][:3]) <= be.nav.error_bound(5.0)[:3] + 0.05)
