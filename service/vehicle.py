"""What the mission stage needs to know of the vehicle: cruise speed, top speed, minimum turn radius.

All are derived from the preset (its lumped torpedo parameters (3.49), actuators
and cruise speed), so another preset gets its own figures:

* **Top speed** the propeller can hold: d1 u + d_u u^2 = 0.8 X_max (a 20 %
  thrust reserve for the controller's transients).
* **Minimum turn radius** at the held speed U. In a steady turn (r = U / R) the
  sway equation of (3.49) with v_dot = 0 reads m1 U r + d2 v + d_v |v| v = 0:
  the Munk/centripetal term is balanced by the hull's side force, so the
  vehicle side-slips with v. The controller keeps the path only while the
  side-slip angle stays moderate; with beta_max = 12 deg (|v| = U tan beta_max)
  R_min = m1 U^2 / (d2 |v| + d_v v^2), never below two vehicle lengths.
* **Rudder authority** (actuator-model presets, whose fin moments are small and
  scale with U^2): never tighter than the steady turning circle the vehicle flies
  at 2/3 of full rudder at the held speed (simulated, ``rudder_radius``), so a third
  of the rudder's travel stays for the controller. REMUS 100 at 1.5 m/s: 28.2 m (at
  2.55 m/s, full propeller: 24.5 m - the fins' moment and the hull's damping do not
  scale alike).
* **In a current** c the path is fixed to the ground while the vehicle turns in
  the water: where the current follows, the ground speed is U + c and the same
  ground curvature needs (U + c)^2 / U^2 times the water-relative curvature. The
  radius is sized for ``mission.design_current`` (default 0.3 m/s, an ordinary
  tidal current): R = R_min,water ((U + c) / U)^2. Measured: the 60 x 10 m
  lawnmower and random 3-D sets in 0.3 m/s from four directions with the U-ON
  disturbances complete with R = 13 m at U = 0.63 m/s and fault repeatedly with
  the still-water 6 m.
* **Cruise speed and look-ahead** (control.speed / control.delta = "auto"): the
  preset's ``cruise_speed`` (the dissertation's 0.6344 m/s when it has none), and
  delta = 0.22 m x speed / 0.6344 m/s: the dissertation's look-ahead *time* (0.35 s)
  at the configured speed (resolved once: DO_CHANGE_SPEED keeps delta). The torpedo's
  defaults are the dissertation's exactly. For a fin-steered preset delta is also no
  shorter than the **yaw authority** allows: the law points the body at the virtual
  target d_e ~ delta ahead, so a lateral velocity v (a current across the line of sight,
  a gust, the drift before the fins bite) turns the line of sight at v / delta, while the
  vehicle turns at most U / R_rudder (the 2/3-rudder circle above). Keeping up with the
  design current c: delta >= c R_rudder / U. REMUS 100 at 1.5 m/s in 0.3 m/s: 5.64 m
  (0.52 m by the look-ahead time, and with it every flight in a current faulted within the
  first items - the line of sight swung abeam while the vehicle, at full rudder, turned
  at 0.05 rad/s).
* **tau rate limits** (``tau_rate_limits``): per DOF, the sum of what each actuator's
  rate limit allows (a column's N/s or N m/s; a fin's rad/s times its moment per rad at
  the cruise speed); None when no actuator has one. The executor narrows the law's
  limits each tick to the last tau +- rate x h, so the law never asks for a jump the
  actuators cannot make and its adaptation freezes while it is clipped.
* **Roll**: a preset whose underactuated set cannot make a roll moment (REMUS 100:
  fins and a propeller) runs the law with passive roll (control/backstepping.py).
* **tau limits** the law saturates at: per DOF, the sum of what each actuator gives
  at its limits; for actuator models at the held speed (fin moments scale with U^2,
  the propeller with the advance number there; the executor re-derives them when
  DO_CHANGE_SPEED changes the held speed, and under way gives the law those at the
  vehicle's own surge speed each tick, in 0.05 m/s steps: a law that believes in the held
  speed's limits commands what the actuators cannot give, and adapts to it).
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["max_speed", "turn_radius", "tau_limits", "tau_rate_limits", "cruise", "roll_mode", "BETA_MAX_DEG", "THRUST_RESERVE",
           "DISSERTATION_SPEED", "DISSERTATION_DELTA"]

BETA_MAX_DEG = 12.0
THRUST_RESERVE = 0.8
DISSERTATION_SPEED = 0.6344  # m/s, section 7.1.2
DISSERTATION_DELTA = 0.22  # m, section 7.1.2


def cruise(params, control: dict, design_current: float = 0.0) -> tuple[float, float]:
    """(speed, delta) of the [control] section with "auto" resolved for this preset and the
    mission's design current (the yaw-authority bound on delta; module docstring)."""
    speed = control["speed"]
    if speed == "auto":
        speed = params.cruise_speed or DISSERTATION_SPEED
    delta = control["delta"]
    if delta == "auto":
        delta = max(DISSERTATION_DELTA * (speed / DISSERTATION_SPEED),
                    design_current * rudder_radius(params, speed) / speed)
    return float(speed), float(delta)


def roll_mode(params) -> str:
    """"actuated" when the underactuated set serves the roll moment, else "passive"."""
    from ..vehicle_sim import Allocation

    return "actuated" if 3 in Allocation.from_params(params).served else "passive"


def max_speed(params) -> float:
    L = params.lumped()
    from ..vehicle_sim import Allocation

    # the largest surge force the actuator set delivers (propeller models at their nominal speed)
    x_max = float(Allocation.from_params(params).allocate(np.array([1e6, 0.0, 0.0, 0.0, 0.0, 0.0])).tau[0])
    T = THRUST_RESERVE * x_max
    a, b = L["d_u"], L["d1"]
    if T <= 0:
        return 0.0
    return (-b + math.sqrt(b * b + 4 * a * T)) / (2 * a) if a > 0 else T / b


def turn_radius(params, speed: float, current: float = 0.0) -> float:
    L = params.lumped()
    v = speed * math.tan(math.radians(BETA_MAX_DEG))
    side = L["d2"] * v + L["d_v"] * v * v
    still = max(L["m1"] * speed * speed / side, 2.0 * params.length, rudder_radius(params, speed))
    return still * ((speed + current) / speed) ** 2


_RUDDER: dict = {}


def rudder_radius(params, speed: float) -> float:
    """Steady turning radius at ``speed`` with the rudder at 2/3 of its travel, for actuator-model
    presets (0 for unit columns): propeller at the rpm that holds ``speed`` straight (thrust = the
    lumped drag), rudder = the actuator with the most yaw authority, 200 s simulated (RK4, 20 ms),
    circle fitted to the last 60 s. Cached per preset and speed."""
    acts = params.actuators.get("underactuated", ())
    if not any(getattr(a, "kind", "column") != "column" for a in acts):
        return 0.0
    key = (id(params), float(speed))
    if key not in _RUDDER:
        from ..vehicle_sim import Allocation, Simulator

        alloc = Allocation.from_params(params)
        L = params.lumped()
        nu = np.array([speed, 0.0, 0.0, 0.0, 0.0, 0.0])
        cmd = alloc.allocate(np.array([L["d1"] * speed + L["d_u"] * speed * speed, 0, 0, 0, 0, 0]), nu).command
        yaw = np.abs(alloc.effort_matrix(speed)[5] * np.maximum(np.abs(alloc.lo), np.abs(alloc.hi)))
        k = int(np.argmax(np.where([a.kind == "fin" for a in alloc.actuators], yaw, 0.0)))
        cmd[k] = 2.0 / 3.0 * alloc.hi[k]
        sim = Simulator(params, "rk4", actuators="underactuated", nu0=nu, actuator0=cmd)
        xy = sim.run_commands(cmd, 0.02, 10000)[-3000:, :2]
        A = np.column_stack([2 * xy[:, 0], 2 * xy[:, 1], np.ones(len(xy))])
        (cx, cy, c), *_ = np.linalg.lstsq(A, (xy ** 2).sum(axis=1), rcond=None)
        _RUDDER[key] = (params, math.sqrt(c + cx * cx + cy * cy))
    return _RUDDER[key][1]


def tau_limits(params, actuator_set: str = "underactuated", speed: float | None = None):
    """Per-DOF (lo, hi) of tau: unit-column actuators add their limits to their DOF; actuator models
    (fins, propellers, thrusters) give each served DOF the sum over actuators of their effort at its
    limits at ``speed`` (default the preset's cruise or nominal speed); other DOFs get (0, 0).
    ValueError for columns acting on several DOFs."""
    from ..vehicle_sim import Allocation

    acts = params.actuators.get(actuator_set, ())
    if any(getattr(a, "kind", "column") != "column" for a in acts):
        alloc = Allocation.from_params(params, actuator_set)
        U = speed or params.cruise_speed or params.nominal_speed
        B = alloc.effort_matrix(U)
        elo, ehi = alloc.lo.copy(), alloc.hi.copy()
        for k, a in enumerate(alloc.actuators):  # effort of propellers and thrusters is thrust
            if a.kind == "propeller":
                elo[k], ehi[k] = (a.thrust_torque(params.rho, U, n)[0] for n in (a.min, a.max))
            elif a.kind == "thruster":
                elo[k], ehi[k] = a.thrust(a.min), a.thrust(a.max)
        lo, hi = np.zeros(6), np.zeros(6)
        for d in alloc.served:
            ends = np.stack([B[d] * elo, B[d] * ehi])
            lo[d], hi[d] = float(ends.min(axis=0).sum()), float(ends.max(axis=0).sum())
        return np.minimum(lo, 0.0), np.maximum(hi, 0.0)
    lo, hi = np.zeros(6), np.zeros(6)
    for a in acts:
        col = np.asarray(getattr(a, "column", ()), float)
        nz = np.flatnonzero(col)
        if len(nz) != 1 or col[nz[0]] != 1.0:
            raise ValueError(f"{params.name}: actuator {a.name} is not a pure generalised force; "
                             "tau limits need an allocation-aware bound")
        lo[nz[0]] += a.min
        hi[nz[0]] += a.max
    return lo, hi


def tau_rate_limits(params, actuator_set: str = "underactuated", speed: float | None = None):
    """Per-DOF |d tau / dt| the actuators' rate limits allow (inf where unlimited), or None if none is limited."""
    from ..vehicle_sim import Allocation

    acts = params.actuators.get(actuator_set, ())
    rates = np.array([float(getattr(a, "rate_limit", np.inf)) for a in acts])
    if not np.isfinite(rates).any():
        return None
    if all(getattr(a, "kind", "column") == "column" for a in acts):
        B = np.array([a.column for a in acts], float).T
    else:
        B = Allocation.from_params(params, actuator_set).effort_matrix(speed or params.cruise_speed or params.nominal_speed)
        for k, a in enumerate(acts):  # propeller / thruster effort is thrust: per rpm (setpoint) near full thrust
            if a.kind == "propeller":
                B[:, k] *= 2.0 * a.thrust_torque(params.rho, 0.0, a.max)[0] / a.max
            elif a.kind == "thruster":
                B[:, k] *= (a.thrust(a.max) - a.thrust(a.min)) / (a.max - a.min)
    with np.errstate(invalid="ignore"):
        per = np.where(B != 0, np.abs(B) * rates, 0.0)  # inf * 0 is no contribution
    return per.sum(axis=1)

