"""The dissertation's simulation scenarios as runnable closed loops (spec section 8).

U-OFF (7.1.1: analytic spiral (7.1)), U-ON (7.1.2: Table 7.1 fed point by point
into the cubic B-spline window, W = 7), and variants beyond the dissertation
(ocean current, larger parameter error, the ILOS baseline). The controller is
sampled every h_control with zero-order hold; the plant is integrated every
h_plant <= h_control with the scenario's integrator. The fully actuated
scenarios F-NOM / F-GESO live in ``fully_actuated_scenarios``.

Which numbers come from the dissertation and which are recommended defaults is
listed per scenario in ``SCENARIOS`` and in the README.

Navigation (issue 10): with ``nav`` set (a ``vehicle_sim.navigation`` profile name or
object) the controller no longer reads the plant's exact state: a seeded ``NavModel``
produces samples at its rate, late, with noise, bias, drift and fix jumps, and a
``control.estimator.StateEstimator`` turns them into the state at the control tick
(``estimator``: None = "exact" for the ideal profile, "predictor" otherwise; or an
``EstimatorConfig``). ``nav=None`` is the historical loop, unchanged. ``saturate`` clips
tau at the preset's actuator limits inside the control step, with the adaptation frozen
in the saturated channels. ``at_rate`` gives a scenario at a fixed control rate with
admissible gains, as ``sim --rate`` and the service do.

Metrics besides d_e: control effort (rms tau per axis after the transient, rms of its
increments per second, time in saturation per axis) and, with navigation, the exact
distance to the virtual target and the estimator's state error.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace
from typing import Callable

import numpy as np

from ...control import BacksteppingController, Diagnostics, PlannedPath, SpiralPath, UnderactuatedGains
from ...control.gains import holding
from ...planner import table_7_1
from ...planner.feeder import RawSamples, SampleFeeder
from ..config import DEFAULTS
from ..sitl import inertia_ratio, u_on_for
from ..vehicle import DISSERTATION_DELTA, DISSERTATION_SPEED, cruise, roll_mode, tau_limits
from ...vehicle_sim import Allocation, SimulationError, Simulator, load_preset
from ...vehicle_sim.actuators import LagInverse
from ...vehicle_sim.environment import Disturbance, u_off_disturbance, u_on_disturbance

__all__ = ["Scenario", "RunResult", "SCENARIOS", "run", "scenario", "monte_carlo", "path_distance", "at_rate",
           "tau_limits"]


@dataclass(frozen=True)
class Scenario:
    name: str
    description: str
    gains: UnderactuatedGains
    eta0: tuple
    t_end: float
    h_plant: float = 1e-3
    h_control: float = 1e-3
    integrator: str = "bs3"
    disturbance: Disturbance | None = None
    disturbance_bound: tuple = (1.0,) * 6
    current_ned: tuple = (0.0, 0.0, 0.0)
    estimate_error: float = 0.2
    estimate_pattern: int = 1
    transient: float = 100.0
    band: tuple = (0.08, 0.124)  # d_e band reported as "entered" (spec 8.1 / 8.2)
    path: str = "spiral"  # "spiral" or "table7.1"
    n_waypoints: int | None = None  # use only the first n way-points of Table 7.1
    planner: str = "bspline"  # window kind for the on-line path
    controller: str = "backstepping"  # or "ilos"
    preset: str = "torpedo-2.3m"
    provenance: dict = field(default_factory=dict)
    nav: object = None  # None: exact state (historical loop); a navigation profile name or NavProfile
    nav_seed: int = 0
    nav_jumps: tuple = ()  # ((t, (dx, dy, dz)), ...) injected position jumps
    estimator: object = None  # None: "exact" for the ideal profile, "predictor" otherwise; or an EstimatorConfig
    saturate: bool = False  # clip tau at the preset's actuator limits in the control step
    nu0: tuple | None = None  # initial body velocity (None: at rest)


def at_rate(sc: Scenario, rate_hz: float, h_plant: float | None = None) -> Scenario:
    """The scenario with the controller at rate_hz (ZOH), gains lowered to admissible ones
    (control.sampled.admissible_gains, as the service's build_gains does for k3 = auto) and the
    RK4 plant at h_plant (default min(h_plant, 1/rate))."""
    from ...control.sampled import admissible_gains
    from ...vehicle_sim import load_preset

    params = load_preset(sc.preset)
    gains, _ = admissible_gains(sc.gains, params.lumped(), rate_hz, sc.disturbance_bound, roll_mode(params))
    hc = 1.0 / rate_hz
    hp = min(sc.h_plant, hc) if h_plant is None else h_plant
    return replace(sc, gains=gains, h_control=hc, h_plant=hp, integrator="rk4")


@dataclass
class RunResult:
    scenario: Scenario
    metrics: dict
    series: dict

    def save(self, out_dir) -> dict:
        """Write metrics.json and series.npz / series.csv into out_dir; returns the paths."""
        import json
        from pathlib import Path

        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        (out / "metrics.json").write_text(json.dumps(self.metrics, indent=2, sort_keys=True) + "\n")
        np.savez_compressed(out / "series.npz", **self.series)
        cols = [(k, v) for k, v in self.series.items()]
        flat, names = [], []
        for k, v in cols:
            v = np.asarray(v)
            if v.ndim == 1:
                flat.append(v)
                names.append(k)
            else:
                for i in range(v.shape[1]):
                    flat.append(v[:, i])
                    names.append(f"{k}{i}")
        np.savetxt(out / "series.csv", np.column_stack(flat), delimiter=",", header=",".join(names), comments="",
                   fmt="%.8g")
        return {"metrics": str(out / "metrics.json"), "series": str(out / "series.npz")}


class _FedPath:
    """The planned path of the dissertation's way-points, streamed into the window as sigma advances."""

    def __init__(self, points, kind: str, window: int):
        self.feeder = SampleFeeder(RawSamples(points), (), kind, window)
        self.ref = PlannedPath(self.feeder.path, self.feeder.finished)

    def update(self, sigma: float) -> None:
        self.feeder.update(sigma)
        self.ref.final = self.feeder.finished


def _reference(sc: Scenario):
    if sc.path == "spiral":
        return SpiralPath(), None
    if sc.path == "table7.1":
        feeder = _FedPath(table_7_1()[: sc.n_waypoints], sc.planner, 7)
        return feeder.ref, feeder
    raise ValueError(f"unknown path {sc.path!r}")


def make_controller(sc: Scenario, lumped: dict, limits=None, roll: str = "actuated"):
    if sc.controller == "backstepping":
        return BacksteppingController(sc.gains, lumped, sc.disturbance_bound, tau_limits=limits, roll=roll)
    if sc.controller == "ilos":
        from ...control.ilos import ILOSController

        return ILOSController.for_vehicle(lumped, sc.gains.speed, delta_speed=sc.gains.delta)
    raise ValueError(f"unknown controller {sc.controller!r}")


def run(sc: Scenario, t_end: float | None = None, progress: Callable[[float, dict], None] | None = None,
        record_dt: float = 0.1, lumped_error: np.ndarray | None = None) -> RunResult:
    """Run a scenario (optionally shortened to t_end); returns metrics and time series.

    lumped_error: relative errors applied to the controller's *nominal*
    parameters (Monte-Carlo); the plant always uses the preset.
    """
    params = load_preset(sc.preset)
    lumped = params.lumped()
    nominal = dict(lumped)
    if lumped_error is not None:
        nominal = {k: v * (1.0 + e) for (k, v), e in zip(lumped.items(), lumped_error)}
    limits = tau_limits(params, speed=sc.gains.speed.u0 * math.exp(-sc.gains.speed.u3 * sc.gains.delta)) \
        if sc.saturate else None
    ctrl = make_controller(sc, nominal, limits, roll_mode(params))
    # actuator models (fins, propeller): tau -> commands at the vehicle's speed, stepped through their dynamics
    alloc = Allocation.from_params(params)
    models = alloc.model
    lag = LagInverse(alloc.set) if models else None  # the service's actuator-lag feed-forward
    ref, feeder = _reference(sc)
    nav = est = None
    if sc.nav is not None:
        from ...control.estimator import EstimatorConfig, OffsetReference, StateEstimator, shift_sigma
        from ...vehicle_sim.navigation import NavModel

        nav = NavModel(sc.nav, sc.nav_seed, sc.nav_jumps)
        cfg = sc.estimator
        if cfg is None:
            cfg = EstimatorConfig("exact" if nav._ideal else "predictor")
        elif isinstance(cfg, str):
            cfg = EstimatorConfig(cfg)
        est = StateEstimator.for_vehicle(params, cfg, max_step=sc.h_control)
        pc_used = est.position_correction
        cref = OffsetReference(ref, cfg)  # the reference the controller follows
    state = ctrl.initial_state(0.0, sc.estimate_error, sc.estimate_pattern)
    sim = Simulator(params, sc.integrator, sc.disturbance, sc.current_ned, eta0=sc.eta0, nu0=sc.nu0,
                    actuators="underactuated" if models else None)
    T = sc.t_end if t_end is None else min(t_end, sc.t_end)
    n_sub = max(1, round(sc.h_control / sc.h_plant))
    hp = sc.h_control / n_sub
    n_ctrl = int(round(T / sc.h_control))
    rec_every = max(1, int(round(record_dt / sc.h_control)))
    rows, faults, violations, e1_violations = [], [], 0, 0
    last_progress = -1e9
    wall0 = time.perf_counter()
    t = 0.0
    tau = np.zeros(6)
    effort = _Effort(sc.transient, sc.h_control, limits)
    for k in range(n_ctrl):
        t = k * sc.h_control
        x = sim._x[:12]
        if nav is None:
            tau, state, d = ctrl.step(t, x[:6], x[6:], state, ref, sc.h_control)
        else:
            xs = est.update(t, nav.sample(t, x[:6], x[6:]))
            if xs is None:  # no navigation solution yet: no thrust
                tau, d = np.zeros(6), Diagnostics()
                xs = (x[:6], x[6:])
            else:
                pc = est.position_correction
                if pc != pc_used:  # the along-track part of a position correction moves the target with it
                    dpc = (pc[0] - pc_used[0], pc[1] - pc_used[1], pc[2] - pc_used[2])
                    state = replace(state, sigma=shift_sigma(ref, state.sigma, dpc))
                    pc_used = pc
                jump = est.pop_jump()
                if jump is not None:  # a fix: the reference moves with the estimate (control.estimator)
                    state = replace(state, sigma=cref.absorb(state.sigma, jump))
                tau, state, d = ctrl.step(t, xs[0], xs[1], state, cref, sc.h_control)
            est.command(t, tau)
        effort.add(t, tau, d.saturated)
        if d.fault:
            faults.append((round(t, 4), d.fault))
        if d.invariant_violations:
            violations += 1
        if feeder is not None:
            feeder.update(state.sigma)
        if k % rec_every == 0:
            if hasattr(ctrl, "check_state") and ctrl.check_state(state):
                e1_violations += 1
            pd = ref.at(min(state.sigma, ref.sigma_range[1]))[0]
            row = (t, *x, *tau, d.d_e, d.u_tilde, *d.eta_gamma, state.sigma, d.sigma_dot, d.u0, d.u_d, *pd,
                   d.a1_over_de, d.ae_over_de, *d.cos_gamma, path_distance(ref, x[:3], state.sigma))
            if nav is not None:
                row += (*xs[0], *xs[1], math.dist(pd, x[:3]))
            rows.append(row)
            if progress is not None and t - last_progress >= 10.0:
                last_progress = t
                progress(t, {"d_e": d.d_e, "sigma": state.sigma, "sigma_end": ref.sigma_range[1]})
        try:
            if models:
                sim.step_commands(lag(alloc.allocate(tau, x[6:]).command, sc.h_control), hp)
            for _ in range(n_sub - 1 if models else n_sub):
                sim.step(np.zeros(6) if models else tau, hp)
        except SimulationError as e:
            faults.append((round(t, 4), f"plant: {e}"))
            break
        if d.arrived:
            break
        if len(faults) > 100:
            break
    wall = time.perf_counter() - wall0
    series = _series(np.array(rows))
    metrics = _metrics(sc, series, faults, violations, e1_violations, wall, t, ref, state)
    metrics |= effort.metrics()
    if nav is not None:
        metrics |= _nav_metrics(sc, series, nav, est)
    return RunResult(sc, metrics, series)


_TAU_AXES = (0, 3, 4, 5)
_TAU_NAMES = ("tau_u", "tau_v", "tau_w", "tau_p", "tau_q", "tau_r")


class _Effort:
    """Control effort at every control tick (not only at the recorded ones): rms of the
    increments per second (tau_k - tau_k-1)/h after the transient (or the second half of a
    shorter run, as the other metrics), and time in saturation per axis."""

    def __init__(self, transient: float, h: float, limits):
        self.transient, self.h, self.limits = transient, h, limits
        self.taus: list = []
        self.sat_steps = np.zeros(6, int)
        self.sat_any = 0

    def add(self, t: float, tau, saturated) -> None:
        self.taus.append(tau)
        if saturated:
            self.sat_steps[list(saturated)] += 1
            self.sat_any += 1

    def metrics(self) -> dict:
        tau = np.array(self.taus, float).reshape(-1, 6)
        t = np.arange(len(tau)) * self.h
        after = t >= self.transient
        if not after[1:].any():
            after = t >= 0.5 * t[-1] if len(t) else after
        inc = np.diff(tau, axis=0)[after[1:]] / self.h
        rms = np.sqrt(np.mean(inc * inc, axis=0)) if len(inc) else np.zeros(6)
        return {"tau_increment_rms_per_s": {_TAU_NAMES[i]: float(rms[i]) for i in _TAU_AXES},
                "saturation_time_s": {_TAU_NAMES[i]: float(self.sat_steps[i] * self.h) for i in _TAU_AXES},
                "saturation_steps": int(self.sat_any),
                "tau_limits": None if self.limits is None else
                {_TAU_NAMES[i]: [float(self.limits[0][i]), float(self.limits[1][i])] for i in _TAU_AXES}}


def _nav_metrics(sc, s, nav, est) -> dict:
    after = s["t"] >= sc.transient
    if not after.any():
        after = s["t"] >= 0.5 * s["t"][-1]
    err = np.concatenate([s["eta_est"] - s["eta"], s["nu_est"] - s["nu"]], axis=1)
    err[:, 3] = np.remainder(err[:, 3] + math.pi, 2 * math.pi) - math.pi
    err[:, 5] = np.remainder(err[:, 5] + math.pi, 2 * math.pi) - math.pi
    names = ["x", "y", "z", "phi", "theta", "psi", "u", "v", "w", "p", "q", "r"]
    p = nav.profile
    return {"navigation": {"profile": p.name, "seed": sc.nav_seed, "rate_hz": p.rate_hz, "latency_s": p.latency_s,
                           "jumps": [[tj, list(map(float, d))] for tj, d in nav.jumps],
                           "samples_taken": nav.taken, "samples_delivered": nav.delivered, "fixes": nav.fixes,
                           "estimator": est.config.kind},
            "estimate_error_abs_max": {n: float(np.nanmax(np.abs(err[:, i]))) for i, n in enumerate(names)},
            "estimate_error_rms": {n: float(np.sqrt(np.nanmean(err[:, i] ** 2))) for i, n in enumerate(names)},
            "d_e_true_after_transient": _stats(s["d_e_true"][after])}


_COLS = (["t"] + [f"eta{i}" for i in range(6)] + [f"nu{i}" for i in range(6)] + [f"tau{i}" for i in range(6)]
         + ["d_e", "u_tilde", "phi", "gamma1", "gamma2", "sigma", "sigma_dot", "u0", "u_d", "xd", "yd", "zd",
            "a1_over_de", "ae_over_de", "cos_gamma1", "cos_gamma2", "path_error"])


def _series(a: np.ndarray) -> dict:
    c = {n: a[:, i] for i, n in enumerate(_COLS)}
    extra = {}
    if a.shape[1] > len(_COLS):  # with navigation: the estimated state and the exact distance to the target
        k = len(_COLS)
        extra = {"eta_est": a[:, k:k + 6], "nu_est": a[:, k + 6:k + 12], "d_e_true": a[:, k + 12]}
    return {"t": c["t"], "eta": a[:, 1:7], "nu": a[:, 7:13], "tau": a[:, 13:19], "d_e": c["d_e"],
            "u_tilde": c["u_tilde"], "eta_gamma": np.column_stack([c["phi"], c["gamma1"], c["gamma2"]]),
            "sigma": c["sigma"], "sigma_dot": c["sigma_dot"], "u0": c["u0"], "u_d": c["u_d"],
            "p_d": np.column_stack([c["xd"], c["yd"], c["zd"]]), "a1_over_de": c["a1_over_de"],
            "ae_over_de": c["ae_over_de"], "cos_gamma": np.column_stack([c["cos_gamma1"], c["cos_gamma2"]]),
            "path_error": c["path_error"]} | extra


def path_distance(ref, pos, sigma0: float, iters: int = 6) -> float:
    """Distance from the vehicle to the closest point of the path near sigma0 (Newton on
    (p_d(s) - p) . p_d'(s) = 0): the cross-track error, comparable across controllers."""
    lo, hi = ref.sigma_range
    s = min(max(sigma0, lo), hi)
    for k in range(iters + 1):
        pd, t, a = ref.at(s)
        dx, dy, dz = pd[0] - pos[0], pd[1] - pos[1], pd[2] - pos[2]
        f = dx * t[0] + dy * t[1] + dz * t[2]
        fp = t[0] * t[0] + t[1] * t[1] + t[2] * t[2] + dx * a[0] + dy * a[1] + dz * a[2]
        if fp <= 0:  # not convex here (the path's end at rest, p' = 0): the closest of a scan behind sigma0
            if k == 0:
                grid = np.linspace(max(lo, s - 3.0), s, 31)
                s = float(grid[np.argmin([math.dist(ref.at(g)[0], pos[:3]) for g in grid])])
                continue
            break
        if k == iters:
            break
        s = min(max(s - max(-0.5, min(0.5, f / fp)), lo), hi)  # steps of at most half a sample
    pd = ref.at(s)[0]
    return math.dist(pd, pos[:3])


def _nanmin(x):
    x = np.asarray(x, float)
    return float(np.nanmin(x)) if np.isfinite(x).any() else None


def _stats(x: np.ndarray) -> dict:
    x = x[np.isfinite(x)]
    if not x.size:
        return {"min": None, "max": None, "mean": None, "std": None}
    return {"min": float(x.min()), "max": float(x.max()), "mean": float(x.mean()), "std": float(x.std())}


def _metrics(sc, s, faults, violations, e1_violations, wall, t_last, ref, state) -> dict:
    after = s["t"] >= sc.transient
    if not after.any():
        after = s["t"] >= 0.5 * s["t"][-1]
    tau = s["tau"]
    names = ["tau_u", "tau_v", "tau_w", "tau_p", "tau_q", "tau_r"]
    nu = s["nu"]
    p_end = np.array(ref.at(ref.sigma_range[1])[0]) if math.isfinite(ref.sigma_range[1]) else None
    m = {
        "scenario": sc.name,
        "controller": sc.controller,
        "t_end_s": float(t_last),
        "transient_s": float(sc.transient if (s["t"] >= sc.transient).any() else 0.5 * s["t"][-1]),
        "wall_time_s": round(wall, 2),
        "d_e_after_transient": _stats(s["d_e"][after]),
        "path_error_after_transient": _stats(s["path_error"][after]),
        "d_e_band_m": list(sc.band),
        "d_e_in_band_from_s": _band_entry(s["t"], s["d_e"], sc.band),
        "u_tilde_abs_max": float(np.nanmax(np.abs(s["u_tilde"][after]))),
        "eta_gamma_norm_max": float(np.nanmax(np.linalg.norm(s["eta_gamma"][after], axis=1))),
        "v_abs_max": float(np.abs(nu[after, 1]).max()),
        "w_abs_max": float(np.abs(nu[after, 2]).max()),
        "u_mean": float(nu[after, 0].mean()),
        "tau_rms": {n: float(np.sqrt(np.mean(tau[after, i] ** 2))) for i, n in enumerate(names) if i not in (1, 2)},
        "tau_peak": {n: float(np.abs(tau[:, i]).max()) for i, n in enumerate(names) if i not in (1, 2)},
        "tau_peak_after_transient": {n: float(np.abs(tau[after, i]).max()) for i, n in enumerate(names) if i not in (1, 2)},
        "min_a1_over_de": _nanmin(s["a1_over_de"]),
        "min_ae_over_de": _nanmin(s["ae_over_de"]),
        "min_cos_gamma": _nanmin(s["cos_gamma"]),
        "invariant_violations": int(violations),
        "estimates_outside_E1": int(e1_violations),
        "faults": faults[:10],
        "n_faults": len(faults),
        "sigma_final": float(state.sigma),
        "sigma_dot_max": float(np.abs(s["sigma_dot"]).max()),
    }
    if sc.path == "spiral":
        r = np.hypot(s["eta"][after, 0], s["eta"][after, 1])
        m["track_radius_m"] = _stats(r)
    else:
        m["distance_to_last_waypoint_m"] = float(np.linalg.norm(s["eta"][-1, :3] - p_end)) if p_end is not None else None
    return m


def _band_entry(t, de, band):
    """Time from which d_e stays inside the band to the end of the run (None if it ends outside)."""
    inside = (de >= band[0]) & (de <= band[1])
    if not inside[-1]:
        return None
    out = np.flatnonzero(~inside)
    return float(t[out[-1] + 1]) if out.size else 0.0


# -- the scenarios ----------------------------------------------------------------
_DISS = "dissertation"
_REC = "recommended default (spec)"

SCENARIOS: dict[str, Scenario] = {}


def _add(sc: Scenario) -> None:
    SCENARIOS[sc.name] = sc


_add(Scenario(
    "U-OFF", "Section 7.1.1: off-line spiral (7.1), sin(t) on every DOF, Bogacki-Shampine h = 1 ms",
    UnderactuatedGains.u_off(), (-50.0, -2.0, 0.0, 0.0, 0.0, math.pi / 2), 700.0, integrator="bs3",
    disturbance=u_off_disturbance(), path="spiral",
    provenance={"path (7.1), gains delta/k1/c_u/K2/K3/Gamma3/Gamma4, speed profile, sin(t) disturbance, ode3": _DISS,
                "vehicle (surrogate), step 1 ms, duration 700 s, start pose, Gamma1/gamma2/eps/bounds, +-20 % estimates": _REC}))
_add(Scenario(
    "U-ON", "Section 7.1.2: Table 7.1 fed on-line into the B-spline window (W = 7), disturbances from 100 s, Euler h = 1 ms",
    UnderactuatedGains.u_on(), (-2.0, 50.0, 0.4, 0.0, 0.0, 0.0), 1310.0, integrator="euler",
    disturbance=u_on_disturbance(), disturbance_bound=(1.0, 1.0, 2.0, 0.0, 0.0, 1.0), path="table7.1",
    band=(0.1, 0.27),
    provenance={"way-points (x_3 = 17.10 typo fixed), W = 7, gains, speed profile, disturbances from 100 s, ode1": _DISS,
                "vehicle (surrogate), step 1 ms, chord start velocity, feed schedule, start pose, bounds (2 N heave)": _REC}))
_REMUS = load_preset("remus100")
_R = inertia_ratio(_REMUS)
_SPEED, _DELTA = cruise(_REMUS, {"speed": "auto", "delta": "auto"}, DEFAULTS["mission"]["design_current"])
_add(at_rate(replace(
    SCENARIOS["U-ON"], name="U-ON-REMUS", preset="remus100", saturate=True, nu0=(_SPEED, 0.0, 0.0, 0.0, 0.0, 0.0),
    eta0=(-2.0 - (_DELTA - DISSERTATION_DELTA), 50.0, 0.4, 0.0, 0.0, 0.0),
    gains=holding(replace(UnderactuatedGains.u_on(), delta=_DELTA, taper_distance=2.0 * _SPEED / DISSERTATION_SPEED),
                  _SPEED),
    t_end=700.0,
    disturbance=u_on_for(_REMUS),
    disturbance_bound=tuple(float(b) for b in np.array(SCENARIOS["U-ON"].disturbance_bound) * _R),
    description="U-ON on the REMUS 100 (Fossen 2021): fins and propeller through their models and lags, passive "
                "roll, 1.5 m/s held with delta and the end taper scaled to the same look-ahead time, lag "
                "feed-forward, law at 50 Hz, RK4 plant at 5 ms, a start at cruise speed (propeller at rest), "
                "the U-ON disturbances from 100 s scaled by the inertia ratio (the same accelerations as on the "
                "dissertation's vehicle)",
    provenance={"vehicle, actuator models, cruise speed, passive roll, 50 Hz, start at cruise speed": "beyond the "
                "dissertation"}), 50.0, 0.005))
_add(replace(SCENARIOS["U-ON"], name="U-ON-CURRENT", current_ned=(0.0, 0.2, 0.0),
             description="U-ON with a constant 0.2 m/s ocean current towards east (crosswise to the initial track)",
             provenance={"current": "beyond the dissertation"}))
_add(replace(SCENARIOS["U-ON"], name="U-ON-PARAM30", estimate_error=0.3,
             description="U-ON with +-30 % error in the initial parameter estimates",
             provenance={"estimate error": "beyond the dissertation"}))
_add(replace(SCENARIOS["U-ON"], name="U-ON-ILOS", controller="ilos",
             description="U-ON path and disturbances followed by the ILOS + PID baseline",
             provenance={"controller": "baseline, beyond the dissertation"}))
_add(replace(SCENARIOS["U-ON-CURRENT"], name="U-ON-CURRENT-ILOS", controller="ilos",
             description="U-ON-CURRENT followed by the ILOS + PID baseline",
             provenance={"controller": "baseline, beyond the dissertation"}))


def scenario(name: str) -> Scenario:
    try:
        return SCENARIOS[name]
    except KeyError:
        raise ValueError(f"unknown scenario {name!r}; choose one of {', '.join(SCENARIOS)}") from None


def monte_carlo(name: str, seeds: int = 50, t_end: float = 250.0, spread: float = 0.3, workers: int = 2,
                controllers=("backstepping", "ilos")) -> dict:
    """d_e and path-distance statistics over random parameter errors, per controller.

    Seed k draws independent relative errors uniform in [-spread, spread] for the
    19 nominal parameters both controllers believe; the plant keeps the preset.
    """
    import multiprocessing as mp

    jobs = [(name, c, k, t_end, spread) for c in controllers for k in range(seeds)]
    ctx = mp.get_context("fork")
    with ctx.Pool(max(1, workers)) as pool:
        results = pool.map(_mc_job, jobs)
    out = {}
    for c in controllers:
        rows = [r for r in results if r["controller"] == c]
        de_max = np.array([r["d_e_max"] for r in rows])
        pe = np.array([r["path_error_mean"] for r in rows])
        pe_max = np.array([r["path_error_max"] for r in rows])
        out[c] = {"runs": len(rows), "faults": int(sum(r["faults"] > 0 for r in rows)),
                  "d_e_max": _stats(de_max), "path_error_mean": _stats(pe), "path_error_max": _stats(pe_max)}
    return {"scenario": name, "seeds": seeds, "t_end_s": t_end, "spread": spread, "results": out}


def _mc_job(job):
    name, ctrl, seed, t_end, spread = job
    rng = np.random.default_rng(seed)
    sc = replace(scenario(name), controller=ctrl, estimate_error=0.0)
    err = rng.uniform(-spread, spread, 19)
    r = run(sc, t_end=t_end, lumped_error=err)
    m = r.metrics
    return {"controller": ctrl, "seed": seed, "d_e_max": m["d_e_after_transient"]["max"],
            "path_error_mean": m["path_error_after_transient"]["mean"],
            "path_error_max": m["path_error_after_transient"]["max"], "faults": m["n_faults"]}
