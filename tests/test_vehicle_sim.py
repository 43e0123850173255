"""vehicle_sim: physics that can fail, integrator orders, presets, allocation."""

import dataclasses
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from auvmission.vehicle_sim import (Allocation, BatchSimulator, Disturbance, ParameterError, SimulationError,
                                    Simulator, Term, load_preset, preset_names)
from auvmission.vehicle_sim import model
from auvmission.vehicle_sim.kernel import make_rhs

PRESETS = ["torpedo-2.3m", "remus100"]


def frictionless(p):
    """No damping, W = B, CB at the CG: no dissipation, no restoring forces; full (skew) C_A."""
    return dataclasses.replace(p, linear_damping=np.zeros((6, 6)), quadratic_damping=np.zeros(6),
                               volume=p.mass / p.rho, r_b=p.r_g.copy(), hull=None, cross_flow=None, munk="full",
                               damping_decay=np.zeros(6))


def coupled(p):
    """A general preset: full symmetric added mass and off-diagonal damping, CG/CB offsets."""
    rng = np.random.default_rng(5)
    extra = rng.normal(size=(6, 6)) * 0.05 * np.abs(np.diag(p.added_mass)).max()
    added = p.added_mass - 0.5 * (extra @ extra.T) / np.abs(np.diag(p.added_mass)).max()
    lin = p.linear_damping + np.triu(rng.normal(size=(6, 6)), 1) * 0.5
    return dataclasses.replace(p, added_mass=added, linear_damping=lin, r_g=np.array([0.01, -0.02, 0.03]),
                               r_b=np.array([0.02, 0.01, -0.01]))


def kinetic(p, nu):
    return 0.5 * nu @ p.M @ nu


def test_presets_load_and_are_labelled():
    assert preset_names() == ["remus100", "torpedo-2.3m"]
    t = load_preset()
    assert t.name == "torpedo-2.3m" and t.provenance == "derived"
    assert load_preset("remus100").provenance == "published"


def test_torpedo_surrogate_values_follow_their_named_formulas():
    p = load_preset("torpedo-2.3m")
    m, l, r, rho = p.mass, p.length, p.radius, p.rho
    expect = {
        "Ixx": (p.inertia[0, 0], m * r**2 / 2), "Iyy": (p.inertia[1, 1], m * (3 * r**2 + l**2) / 12),
        "X_udot": (p.added_mass[0, 0], -0.1 * m), "Y_vdot": (p.added_mass[1, 1], -rho * math.pi * r**2 * l),
        "M_qdot": (p.added_mass[4, 4], -rho * math.pi * r**2 * l**3 / 12),
        "X_uu": (p.quadratic_damping[0], -0.5 * rho * 0.3 * math.pi * r**2),
        "Y_vv": (p.quadratic_damping[1], -0.5 * rho * 1.1 * 2 * r * l),
        "M_qq": (p.quadratic_damping[4], -0.5 * rho * 1.1 * 2 * r * l**4 / 32),
        "volume": (p.volume, m / rho),
    }
    for k, (stored, formula) in expect.items():
        assert stored == pytest.approx(formula, rel=1e-6), k
    lumped = p.lumped()
    assert [round(lumped[f"m{i}"], 1) for i in range(1, 7)] == [145.8, 299.2, 299.2, 1.5, 132.6, 132.6]
    assert lumped["alpha_g"] == pytest.approx(19.5, abs=0.01)


def test_simplified_model_is_the_special_case_of_the_general_one():
    """For the symmetric torpedo the general form reduces to (3.49) written out."""
    p = load_preset()
    L = p.lumped()
    m1, m2, m3, m4, m5, m6 = (L[f"m{i}"] for i in range(1, 7))
    rng = np.random.default_rng(1)
    for _ in range(20):
        eta, nu, tau = rng.normal(size=6) * 0.4, rng.normal(size=6) * 0.5, rng.normal(size=6) * 20
        u, v, w, pp, q, r = nu
        phi, th = eta[3], eta[4]
        d = [L["d1"] + L["d_u"] * abs(u), L["d2"] + L["d_v"] * abs(v), L["d3"] + L["d_w"] * abs(w),
             L["d4"] + L["d_p"] * abs(pp), L["d5"] + L["d_q"] * abs(q), L["d6"] + L["d_r"] * abs(r)]
        ag = L["alpha_g"]
        ref = np.array([
            (m2 * v * r - m3 * w * q - d[0] * u + tau[0]) / m1,
            (m3 * w * pp - m1 * u * r - d[1] * v + tau[1]) / m2,
            (m1 * u * q - m2 * v * pp - d[2] * w + tau[2]) / m3,
            ((m2 - m3) * v * w + (m5 - m6) * q * r - d[3] * pp - ag * math.sin(phi) * math.cos(th) + tau[3]) / m4,
            ((m3 - m1) * u * w + (m6 - m4) * pp * r - d[4] * q - ag * math.sin(th) + tau[4]) / m5,
            ((m1 - m2) * u * v + (m4 - m5) * pp * q - d[5] * r + tau[5]) / m6])
        got = model.nu_dot(p, eta, nu, tau)
        assert np.allclose(got, ref, rtol=1e-12, atol=1e-9)


@pytest.mark.parametrize("name", PRESETS)
@pytest.mark.parametrize("general", [False, True])
def test_generated_kernel_equals_matrix_form(name, general):
    p = load_preset(name)
    p = coupled(p) if general else p
    rng = np.random.default_rng(2)
    for with_current in (False, True):
        f = make_rhs(p, with_current)
        fb = make_rhs(p, with_current, batch=True)
        X = rng.normal(size=(12, 50)) * 0.5
        tau = rng.normal(size=(6, 50)) * 10
        vc = rng.normal(size=3) * 0.3 if with_current else np.zeros(3)
        ref = model.state_dot(p, X.T, tau.T, vc)
        extra = list(vc) if with_current else []
        for k in range(50):
            got = np.array(f(*X[:, k], *tau[:, k], *extra))
            assert np.allclose(got, ref[k], rtol=1e-12, atol=1e-12 * np.abs(ref[k]).max())
        batch = np.array(fb(*X, *tau, *extra)).T
        assert np.allclose(batch, ref, rtol=1e-12, atol=1e-10)


@pytest.mark.parametrize("name", PRESETS)
def test_coriolis_does_no_work(name):
    """nu^T C(nu) nu = 0: the skew-symmetry property of (3.15)-(3.29)."""
    p = coupled(load_preset(name))
    nu = np.random.default_rng(3).normal(size=(200, 6))
    for M in (p.M_RB, p.M_A):
        work = np.einsum("ki,ki->k", nu, model.coriolis_times(M, nu))
        scale = np.einsum("ki,ij,kj->k", nu, M, nu) * np.abs(nu).max(axis=1)
        assert np.all(np.abs(work) <= 1e-13 * scale)


@pytest.mark.parametrize("name", PRESETS)
def test_kinetic_energy_conserved_without_damping(name):
    p = frictionless(load_preset(name))
    nu0 = np.array([1.0, 0.1, -0.05, 0.1, 0.02, -0.05])
    drift = []
    for h in (0.02, 0.01):
        sim = Simulator(p, "rk4", nu0=nu0)
        traj = sim.run(np.zeros(6), h, int(5 / h))
        ke = np.array([kinetic(p, x[6:]) for x in traj])
        drift.append(np.abs(ke / ke[0] - 1).max())
    # RK4: global error O(h^4), so halving h divides the drift by ~16
    assert drift[1] < 1e-7
    assert 8 < drift[0] / drift[1] < 32


@pytest.mark.parametrize("name", PRESETS)
def test_kinetic_energy_strictly_decreases_with_damping(name):
    p = dataclasses.replace(load_preset(name), volume=load_preset(name).mass / load_preset(name).rho)
    p = dataclasses.replace(p, r_b=p.r_g.copy(), munk="full")  # no restoring energy exchange; zeroed Munk terms do work
    sim = Simulator(p, "rk4", nu0=[1.0, 0.2, -0.1, 0.3, 0.1, -0.2])
    ke = np.array([kinetic(p, x[6:]) for x in sim.run(np.zeros(6), 0.01, 2000)])
    assert np.all(np.diff(ke) < 0)


@pytest.mark.parametrize("name", PRESETS)
def test_cb_above_cg_rights_the_vehicle(name):
    p = load_preset(name)
    sim = Simulator(p, "rk4", eta0=[0, 0, 10, 0.3, -0.25, 0.5])
    sim.run(np.zeros(6), 0.02, int(240 / 0.02))
    assert abs(sim.eta[3]) < 0.01 and abs(sim.eta[4]) < 0.01


def test_constant_surge_force_reaches_the_analytic_steady_speed():
    p = load_preset()
    L = p.lumped()
    X = 60.0
    u_star = (-L["d1"] + math.sqrt(L["d1"] ** 2 + 4 * L["d_u"] * X)) / (2 * L["d_u"])  # X = d_u u|u| + d_1 u
    sim = Simulator(p, "rk4")
    sim.run([X, 0, 0, 0, 0, 0], 0.05, 2400)
    assert sim.nu[0] == pytest.approx(u_star, rel=1e-9)
    assert np.allclose(sim.nu[1:], 0, atol=1e-12)


@pytest.mark.parametrize("name,order", [("euler", 1), ("bs3", 3), ("rk4", 4)])
def test_observed_order_of_convergence(name, order):
    # quadratic damping |nu| nu is only C1 at nu = 0, which would cap the observed
    # order when a velocity crosses zero; the order test uses the smooth model
    p = dataclasses.replace(load_preset(), quadratic_damping=np.zeros(6))
    x0 = np.array([0, 0, 5, 0.2, -0.1, 0.3, 0.8, 0.1, -0.05, 0.2, 0.1, -0.15])
    tau = np.array([40.0, 0, 0, 0.5, -3.0, 4.0])
    T = 2.0
    ref = solve_ivp(lambda t, x: model.state_dot(p, x, tau), (0, T), x0, method="DOP853", rtol=1e-13, atol=1e-13).y[:, -1]
    errs = []
    hs = [0.04, 0.02, 0.01] if order > 1 else [0.004, 0.002, 0.001]
    for h in hs:
        sim = Simulator(p, name, eta0=x0[:6], nu0=x0[6:])
        sim.run(tau, h, round(T / h))
        errs.append(np.abs(sim.state - ref).max())
    observed = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all(np.abs(observed - order) < 0.3), observed


def test_kinematics_rotation_is_orthogonal_and_round_trips():
    rng = np.random.default_rng(4)
    eta2 = rng.uniform([-3, -1.4, -3], [3, 1.4, 3], size=(100, 3))
    R = model.J1(eta2)
    assert np.allclose(R @ np.swapaxes(R, -1, -2), np.eye(3), atol=1e-14)
    assert np.allclose(np.linalg.det(R), 1)
    v_body = rng.normal(size=(100, 3))
    v_ned = np.einsum("kij,kj->ki", R, v_body)
    assert np.allclose(np.einsum("kji,kj->ki", R, v_ned), v_body, atol=1e-14)
    # J2 maps body rates to Euler rates; its inverse (spec 1.2) maps back
    phi, th = eta2[:, 0], eta2[:, 1]
    J2inv = np.array([[np.ones_like(th), 0 * th, -np.sin(th)], [0 * th, np.cos(phi), np.sin(phi) * np.cos(th)],
                      [0 * th, -np.sin(phi), np.cos(phi) * np.cos(th)]]).transpose(2, 0, 1)
    assert np.allclose(model.J2(eta2) @ J2inv, np.eye(3), atol=1e-12)


def test_near_vertical_pitch_is_refused():
    p = frictionless(load_preset())
    sim = Simulator(p, "rk4", nu0=[0, 0, 0, 0, 1.0, 0])
    with pytest.raises(SimulationError, match="theta"):
        sim.run(np.zeros(6), 0.01, 500)


def test_deterministic_bit_for_bit_and_batch_matches_single():
    p = load_preset()
    dist = Disturbance((Term(0, 1.0, 1.0), Term.constant(2, 2.0, 1.0), Term(5, 1.0, 0.1, math.pi / 2)))
    runs = []
    for _ in range(2):
        sim = Simulator(p, "bs3", disturbance=dist, current_ned=(0.1, -0.2, 0.0))
        for k in range(300):
            sim.step([30, 0, 0, 0.1, -1.0, 2.0], 0.01)
        runs.append(sim.state)
    assert np.array_equal(runs[0], runs[1])
    b = BatchSimulator(p, 3, "bs3", disturbance=lambda t: np.array(dist(t)), current_ned=(0.1, -0.2, 0.0))
    for k in range(300):
        b.step([30, 0, 0, 0.1, -1.0, 2.0], 0.01)
    assert np.allclose(b.x.T, runs[0], rtol=1e-12, atol=1e-12)


def test_disturbance_signals_and_start_times():
    d = Disturbance((Term(0, 1.0, 0.5, 0.0, 100.0), Term.constant(2, 2.0, 100.0), Term(5, 1.0, 0.1, math.pi / 2, 100.0)))
    assert d(99.9) == [0.0] * 6
    got = d(120.0)
    assert got[0] == pytest.approx(math.sin(60.0)) and got[2] == pytest.approx(2.0)
    assert got[5] == pytest.approx(math.cos(12.0)) and got[1] == 0.0
    assert d.bound() == [1.0, 0, 2.0, 0, 0, 1.0]
    with pytest.raises(ValueError):
        Term(6, 1.0)


def test_vehicle_drifts_with_a_constant_current():
    p = load_preset()
    vc = np.array([0.2, -0.1, 0.0])
    sim = Simulator(p, "rk4", current_ned=vc, eta0=[0, 0, 5, 0, 0, 0.7])
    sim.run(np.zeros(6), 0.05, 4000)
    ground = model.J1(sim.eta[3:]) @ sim.nu[:3]
    assert np.allclose(ground, vc, atol=1e-4)


def _write(tmp_path, text):
    f = tmp_path / "bad.toml"
    f.write_text(text)
    return f


@pytest.mark.parametrize("edit,field", [
    (lambda s: s.replace('mass = { value = 132.535, unit = "kg"', 'massx = { value = 132.535, unit = "kg"'), "rigid_body.mass"),
    (lambda s: s.replace('mass = { value = 132.535, unit = "kg"', 'mass = { value = 132.535, unit = "g"'), "rigid_body.mass"),
    (lambda s: s.replace('mass = { value = 132.535', 'mass = { value = -1.0'), "rigid_body.mass"),
    (lambda s: s.replace("value = [-13.2535,", "value = [13.2535,"), "hydrodynamics.added_mass"),
    (lambda s: s.replace("value = [-5.0, -20.0", "value = [5.0, -20.0"), "hydrodynamics.linear_damping"),
    (lambda s: s.replace("value = [-10.867947,", "value = [10.867947,"), "hydrodynamics.quadratic_damping"),
    (lambda s: s.replace("value = [1.49101875,", "value = [-1.49101875,"), "rigid_body.inertia"),
    (lambda s: s.replace('min = -60.0', 'min = 10.0'), "actuators.underactuated[0]"),
    (lambda s: s.replace('provenance = "derived"', 'provenance = "guess"'), "vehicle"),
    (lambda s: s + "\n[[[", "file"),
])
def test_invalid_presets_name_the_field(tmp_path, edit, field):
    from auvmission.vehicle_sim.params import _PRESETS

    text = (_PRESETS / "torpedo-2.3m.toml").read_text()
    bad = edit(text)
    assert bad != text
    with pytest.raises(ParameterError) as e:
        load_preset(_write(tmp_path, bad))
    assert e.value.field == field and field in str(e.value)


def test_non_positive_definite_mass_matrix_is_refused(tmp_path):
    from auvmission.vehicle_sim.params import _PRESETS

    text = (_PRESETS / "torpedo-2.3m.toml").read_text()
    # diagonal signs are checked first, so break M with a large off-diagonal coupling
    full = np.diag([-13.2535, -166.6, -166.6, 0.0, -73.5, -73.5])
    full[0, 4] = full[4, 0] = -500.0
    rows = ", ".join("[" + ", ".join(repr(float(v)) for v in r) + "]" for r in full)
    bad = text.replace('added_mass = { value = [-13.2535, -166.641855, -166.641855, 0.0, -73.4612846, -73.4612846], unit = ["kg", "kg", "kg", "kg m^2", "kg m^2", "kg m^2"]',
                       f'added_mass = {{ value = [{rows}], unit = "SI"')
    assert bad != text
    with pytest.raises(ParameterError, match="not symmetric positive definite"):
        load_preset(_write(tmp_path, bad))


@pytest.mark.parametrize("name,set_name", [("torpedo-2.3m", "underactuated"), ("torpedo-2.3m", "fully_actuated"),
                                           ("remus100", "underactuated")])
def test_allocation_round_trip_and_saturation(name, set_name):
    alloc = Allocation.from_params(load_preset(name), set_name)
    dofs = list(alloc.served)  # REMUS: X, M, N (its roll moment is the propeller's by-product)
    assert dofs == ([0, 4, 5] if name == "remus100" else list(alloc.dofs))
    rng = np.random.default_rng(6)
    for _ in range(50):
        tau = np.zeros(6)
        tau[dofs] = rng.normal(size=len(dofs)) * 0.05
        res = alloc.allocate(tau)
        if not res.any_saturated:
            assert np.allclose(res.tau[dofs], tau[dofs], atol=1e-10)
        assert np.all(res.command >= alloc.lo) and np.all(res.command <= alloc.hi)
        assert np.all(np.abs(res.normalised) <= 1)
    big = np.zeros(6)
    big[dofs[0]] = 1e4
    res = alloc.allocate(big)
    assert res.any_saturated and res.tau[dofs[0]] < 1e4


def test_remus_fins_produce_their_side_forces():
    alloc = Allocation.from_params(load_preset("remus100"))
    res = alloc.allocate([0, 0, 0, 0, 0, 1.0])
    assert res.tau[5] == pytest.approx(1.0) and res.tau[1] == pytest.approx(-1.25)
    with pytest.raises(ValueError, match="actuator set"):
        Allocation.from_params(load_preset("remus100"), "fully_actuated")


# -- actuator models and the optional hydrodynamic terms ---------------------------------------
from auvmission.vehicle_sim.actuators import ActuatorSet  # noqa: E402


def with_options(p, munk, planes):
    from auvmission.vehicle_sim.params import CrossFlow, HullLiftDrag

    return dataclasses.replace(p, munk=munk, damping_decay=np.array([3.0, 2.0, 1.0, 0.0, 0.5, 0.0]),
                               hull=HullLiftDrag(2 * p.radius, 0.7 * p.length * 2 * p.radius, 0.05, 0.7),
                               cross_flow=CrossFlow(p.length, 2 * p.radius, 2 * p.radius, 1.2, 7, planes))


@pytest.mark.parametrize("munk", ["full", "zero_pitch", "zero_pitch_yaw"])
@pytest.mark.parametrize("planes", [("horizontal",), ("horizontal", "vertical")])
def test_optional_terms_kernel_equals_matrix_form(munk, planes):
    p = with_options(coupled(load_preset("torpedo-2.3m")), munk, planes)
    rng = np.random.default_rng(7)
    for with_current in (False, True):
        f, fb = make_rhs(p, with_current), make_rhs(p, with_current, batch=True)
        X, tau = rng.normal(size=(12, 30)) * 0.5, rng.normal(size=(6, 30)) * 10
        vc = rng.normal(size=3) * 0.3 if with_current else np.zeros(3)
        ref = model.state_dot(p, X.T, tau.T, vc)
        extra = list(vc) if with_current else []
        for k in range(30):
            assert np.allclose(f(*X[:, k], *tau[:, k], *extra), ref[k], rtol=1e-12, atol=1e-11 * np.abs(ref[k]).max())
        assert np.allclose(np.array(fb(*X, *tau, *extra)).T, ref, rtol=1e-12, atol=1e-10)


def test_munk_option_zeroes_exactly_fossens_entries():
    """C_A as Fossen's matrix [[0, -S(p1)], [-S(p1), -S(p2)]] with the listed entries set to zero."""
    p = coupled(load_preset("remus100"))
    nu = np.random.default_rng(8).normal(size=6)
    p1, p2 = (p.M_A @ nu)[:3], (p.M_A @ nu)[3:]
    from auvmission.vehicle_sim.params import MUNK_ZEROED, skew

    for opt in MUNK_ZEROED:
        C = np.block([[np.zeros((3, 3)), -skew(p1)], [-skew(p1), -skew(p2)]])
        for i, j in MUNK_ZEROED[opt]:
            C[i, j] = 0.0
        got = model.coriolis_times(p.M_A, nu) - model.munk_removed(dataclasses.replace(p, munk=opt), nu)
        assert np.allclose(got, C @ nu, rtol=1e-13, atol=1e-13)


def test_hull_lift_is_perpendicular_to_the_flow_and_cross_flow_opposes_sway():
    p = load_preset("remus100")
    nu = np.array([1.5, 0.0, 0.1, 0, 0, 0])
    F = model.hull_lift_drag(p, nu)
    drag_only = model.hull_lift_drag(dataclasses.replace(p, hull=dataclasses.replace(p.hull, cd0=0.0)), nu)
    assert F[0] < 0 and F[2] < 0 and F[1] == 0  # drag back, lift opposes w
    # with CD_0 = 0 what remains is lift plus induced drag; lift alone is perpendicular to the flow
    assert abs(drag_only[[0, 2]] @ nu[[0, 2]]) < abs(F[[0, 2]] @ nu[[0, 2]])
    cf = model.cross_flow(p, np.array([1.0, 0.2, 0, 0, 0, 0]))
    assert cf[1] < 0 and abs(cf[5]) < 1e-12 and cf[2] == 0


@pytest.mark.parametrize("name", PRESETS)
def test_generated_actuator_forces_equal_the_readable_model(name):
    p = load_preset(name)
    for set_name in p.actuators:
        A = ActuatorSet.from_params(p, set_name)
        f, fb = A.make_force_fn(), A.make_force_fn(batch=True)
        rng = np.random.default_rng(9)
        S = rng.uniform(A.lo, A.hi, size=(40, A.n))
        V = rng.normal(size=(40, 3)) * np.array([1.0, 0.2, 0.2]) + np.array([1.0, 0, 0])
        for k in range(40):
            ref = A.forces(np.r_[V[k], 0, 0, 0], S[k])
            assert np.allclose(f(*V[k], *S[k]), ref, rtol=1e-12, atol=1e-12)
        batch = np.array(fb(*V.T, *S.T)).T
        assert np.allclose(batch, [A.forces(np.r_[V[k], 0, 0, 0], S[k]) for k in range(40)], rtol=1e-12, atol=1e-12)


def test_remus_fins_scale_with_the_flow_and_propeller_with_the_advance_number():
    p = load_preset("remus100")
    A = ActuatorSet.from_params(p)
    rud = [0.1, 0.0, 0.0]
    f1, f2 = A.forces([1.0, 0, 0, 0, 0, 0], rud), A.forces([2.0, 0, 0, 0, 0, 0], rud)
    assert f2[1] == pytest.approx(4 * f1[1]) and f2[5] == pytest.approx(4 * f1[5])
    assert f1[5] == pytest.approx(-0.8 * f1[1]) and f1[0] < 0  # N = x_r Y, fin drag
    T0, T2 = A.forces(np.zeros(6), [0, 0, 1525.0])[0], A.forces([2.5, 0, 0, 0, 0, 0], [0, 0, 1525.0])[0]
    n = 1525 / 60
    assert T0 == pytest.approx(0.9 * 1026 * 0.14 ** 4 * 0.4566 * n * n)  # bollard, K_T0
    assert T2 == pytest.approx(0.9 * 1026 * 0.14 ** 4 * n * n * (0.4566 + (0.1798 - 0.4566) / 0.6632 * 0.944 * 2.5 / (n * 0.14)))
    alloc = Allocation.from_params(p)
    for u in (0.8, 1.5, 2.2):  # allocation inverts the speed-dependent fins
        res = alloc.allocate([10.0, 0, 0, 0, 0.5, -0.3], nu=[u, 0, 0, 0, 0, 0])
        assert not res.any_saturated and np.allclose(res.tau[[0, 4, 5]], [10.0, 0.5, -0.3], atol=1e-9)
    res = alloc.allocate([0, 0, 0, 0, 0, 50.0])
    assert res.saturated[0] and res.command[0] == pytest.approx(p.actuators["underactuated"][0].max)


def test_actuator_lag_rate_limit_and_amplitude_limit(tmp_path):
    from auvmission.vehicle_sim.params import _PRESETS

    text = (_PRESETS / "remus100.toml").read_text().replace("time_constant = 0.1\n", "time_constant = 0.1\nrate_limit = 0.1\n", 1)
    f = tmp_path / "r.toml"
    f.write_text(text)
    p = load_preset(f)
    sim = Simulator(p, "rk4", nu0=[1.5, 0, 0, 0, 0, 0], actuators="underactuated", actuator0=[0, 0, 1000.0])
    tr = sim.run_commands([1.0, 0.1, 1000.0], 0.01, 100)  # rudder command beyond its 15 deg limit
    rud, plane, n = tr[:, 12], tr[:, 13], tr[:, 14]
    assert np.all(np.diff(rud) <= 0.1 * 0.01 + 1e-12)  # rate-limited
    assert rud[-1] == pytest.approx(0.1, abs=1e-9)  # 1 s at 0.1 rad/s, not yet at the limit
    assert plane[-1] == pytest.approx(0.1 * (1 - math.exp(-10.0)), rel=1e-6)  # first-order lag, T = 0.1 s
    assert np.allclose(n, 1000.0)
    sim.run_commands([1.0, 0.1, 1000.0], 0.01, 400)
    assert sim.actuator_state[0] == pytest.approx(math.radians(15), rel=1e-6)  # amplitude limit


def test_thruster_curve_and_column_lag():
    from auvmission.vehicle_sim.actuators import Thruster

    p = load_preset()
    th = Thruster("t", (0.5, 0.0, 0.0), (0.0, 1.0, 0.0), ((-1.0, 0.0, 1.0), (-40.0, 0.0, 60.0)), time_constant=0.2)
    A = ActuatorSet(p, [th])
    assert np.allclose(A.forces(np.zeros(6), [0.5]), [0, 30, 0, 0, 0, 15])
    assert A.make_force_fn()(0, 0, 0, -0.5)[1] == pytest.approx(-20)
    alloc = Allocation([th], (1,), p)
    assert alloc.allocate([0, 30, 0, 0, 0, 0]).command[0] == pytest.approx(0.5)


def test_generated_actuated_step_equals_the_general_path():
    p = load_preset("remus100")
    kw = dict(nu0=[1.5, 0.1, 0, 0, 0, 0.05], actuators="underactuated", actuator0=[0.0, 0.0, 1000.0])
    fast = Simulator(p, "rk4", **kw).run_commands([0.1, -0.05, 1400.0], 0.01, 300)
    slow = Simulator(p, "rk4", disturbance=Disturbance(()), **kw).run_commands([0.1, -0.05, 1400.0], 0.01, 300)
    assert np.allclose(fast, slow, rtol=1e-13, atol=1e-13)


def test_lumped_parameters_of_a_general_preset_or_the_reason_why_not():
    p = load_preset("remus100")
    L = p.lumped()  # the symmetric-torpedo approximation about the CG
    assert L["alpha_g"] == pytest.approx(0.02 * p.W)
    assert L["m1"] == pytest.approx(p.mass - p.added_mass[0, 0])
    assert L["m5"] == pytest.approx(p.inertia[1, 1] - p.added_mass[4, 4] - p.added_mass[0, 0] * 0.02 ** 2, rel=1e-9)
    assert L["d_u"] == pytest.approx(0.5 * p.rho * p.hull.area * p.hull.cd0)
    assert L["d_w"] == L["d_v"] > 0 and L["d_q"] == L["d_r"] > 0
    with pytest.raises(ParameterError, match="CB straight above the CG"):
        dataclasses.replace(p, r_b=np.array([0.05, 0.0, 0.0])).lumped()
    with pytest.raises(ParameterError, match="neutral buoyancy"):
        dataclasses.replace(p, volume=p.volume * 1.1).lumped()
    fins_only = {"underactuated": tuple(a for a in p.actuators["underactuated"] if a.name != "stern_planes")}
    with pytest.raises(ParameterError, match="cannot produce M"):
        dataclasses.replace(p, actuators=fins_only).lumped()
