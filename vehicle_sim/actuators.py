"""Actuators as models, and allocation tau -> actuator commands that inverts them.

An actuator set of a preset (``[[actuators.<set>]]``) lists actuators by type:

* ``column`` (default): a generalised-force actuator, tau += column * command;
  what the dissertation's idealised vehicle has. Without a time constant the
  command acts at once, exactly as before the actuator models existed.
* ``propeller``: thrust and torque from the shaft speed n (rpm) and the advance
  number J = V_a / (n D), V_a = (1 - w) U_r (wake fraction w), with the linear
  open-water fits K_T(J) = K_T0 + K_TJ J, K_Q(J) = K_Q0 + K_QJ J (Fossen 2021,
  ch. 9; Wageningen B-series values for REMUS): for n > 0
  T = rho D^4 (K_T0 |n| n + K_TJ (V_a / D) |n|), Q = rho D^5 (K_Q0 |n| n + K_QJ (V_a / D) |n|),
  for n <= 0 (astern, braking) the bollard coefficients only. The hull sees
  X = (1 - t) T (thrust deduction t) and K = torque_scale * Q about the shaft axis.
* ``fin``: a control surface at ``position`` deflected by delta (rad). Lift
  1/2 rho U_f^2 A CL_delta delta along ``lift_axis`` and drag
  1/2 rho U_f^2 A CD_delta delta^2 along -x, where U_f^2 = |v_r|^2 - (v_r . s)^2 is
  the local flow speed in the fin's plane (s = ``span_axis``, v_r the hull's
  relative linear velocity); the moment is position x force.
* ``thruster``: thrust from a normalised setpoint in [-1, 1] through a
  piecewise-linear thrust curve, along ``direction`` at ``position``.

Each actuator has first-order dynamics x_dot = (c - x) / T (``time_constant`` T
> 0), limited to |x_dot| <= ``rate_limit``, and amplitude limits [min, max]
applied to the command (so the state never leaves them).

Allocation (Fossen 2021, ch. 11): for a set of column actuators without
dynamics, u = B_c^+ tau_c on the commanded DOFs, clipped, as before. For a set
with models, the actuators are linearised at the current (or nominal) speed into
effort columns (fin: force per rad at U_f; propeller and thruster: per newton of
thrust); the commanded DOFs the set can serve independently are chosen by
authority (e.g. X, M, N for a propeller-and-fins torpedo: its roll moment is a
by-product of the propeller), efforts solved by the pseudo-inverse, mapped back
to commands through the exact model (rpm from thrust, setpoint from the thrust
curve), clipped, and refined twice on the model's actual forces (fin drag, side
forces). ``AllocationResult.tau`` is what the model produces from the clipped
commands; ``saturated`` flags commands that hit a limit.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from .params import Actuator, ParameterError, VehicleParams

__all__ = ["Allocation", "AllocationResult", "ActuatorSet", "LagInverse", "Propeller", "Fin", "Thruster", "parse_actuator",
           "UNDERACTUATED_DOFS"]

UNDERACTUATED_DOFS = (0, 3, 4, 5)  # surge force, roll/pitch/yaw moments (3.46)


def _cross(a, b):
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


@dataclass(frozen=True)
class Propeller:
    name: str
    diameter: float  # m
    kt0: float
    ktj: float  # dK_T/dJ
    kq0: float
    kqj: float  # dK_Q/dJ
    thrust_deduction: float
    wake_fraction: float
    torque_scale: float
    min: float  # rpm
    max: float
    time_constant: float = 0.0
    rate_limit: float = np.inf
    source: str = ""
    unit = "rpm"
    kind = "propeller"

    def thrust_torque(self, rho: float, speed: float, n_rpm: float) -> tuple[float, float]:
        n = n_rpm / 60.0
        va = (1.0 - self.wake_fraction) * speed
        D = self.diameter
        pos = 1.0 if n > 0 else 0.0
        T = rho * D ** 4 * (self.kt0 * abs(n) * n + pos * self.ktj * (va / D) * abs(n))
        Q = rho * D ** 5 * (self.kq0 * abs(n) * n + pos * self.kqj * (va / D) * abs(n))
        return T, Q

    def rpm_for_thrust(self, rho: float, speed: float, thrust: float) -> float:
        """Inverse of thrust_torque's T (the n > 0 branch where it reaches thrust)."""
        D = self.diameter
        va = (1.0 - self.wake_fraction) * speed
        tp = thrust / (rho * D ** 4)
        b = self.ktj * va / D
        disc = b * b + 4.0 * self.kt0 * tp
        if disc >= 0 and (tp >= 0 or b < 0):
            n = (-b + math.sqrt(disc)) / (2.0 * self.kt0)
            if n > 0:
                return 60.0 * n
        return -60.0 * math.sqrt(max(-tp, 0.0) / self.kt0)


@dataclass(frozen=True)
class Fin:
    name: str
    area: float  # m^2
    cl_delta: float  # 1/rad
    cd_delta: float  # 1/rad^2
    position: tuple[float, float, float]
    lift_axis: tuple[float, float, float]
    span_axis: tuple[float, float, float]
    min: float  # rad
    max: float
    time_constant: float = 0.0
    rate_limit: float = np.inf
    source: str = ""
    unit = "rad"
    kind = "fin"


@dataclass(frozen=True)
class Thruster:
    name: str
    position: tuple[float, float, float]
    direction: tuple[float, float, float]
    curve: tuple[tuple[float, ...], tuple[float, ...]]  # setpoints (increasing), thrust (N)
    min: float = -1.0
    max: float = 1.0
    time_constant: float = 0.0
    rate_limit: float = np.inf
    source: str = ""
    unit = "-"
    kind = "thruster"

    def thrust(self, s: float) -> float:
        return float(np.interp(s, *self.curve))

    def setpoint_for(self, thrust: float) -> float:
        xs, ys = self.curve
        return float(np.interp(thrust, ys, xs))  # the curve is monotonic (checked on load)


def _vec3(a, key, where, nm, unit_vector=False):
    try:
        v = tuple(float(c) for c in a[key])
    except (KeyError, TypeError, ValueError):
        raise ParameterError(where, f"{nm}.{key}", "needs 3 numbers") from None
    if len(v) != 3 or not all(map(math.isfinite, v)):
        raise ParameterError(where, f"{nm}.{key}", "needs 3 finite numbers")
    if unit_vector:
        n = math.sqrt(sum(c * c for c in v))
        if abs(n - 1.0) > 1e-9:
            raise ParameterError(where, f"{nm}.{key}", f"must be a unit vector, |v| = {n}")
    return v


def _num(a, key, where, nm, default=None, positive=False, nonneg=False):
    if key not in a:
        if default is None:
            raise ParameterError(where, f"{nm}.{key}", "missing (no silent defaults)")
        return default
    try:
        v = float(a[key])
    except (TypeError, ValueError):
        raise ParameterError(where, f"{nm}.{key}", "must be a number") from None
    if math.isnan(v) or (positive and not v > 0) or (nonneg and not v >= 0):
        raise ParameterError(where, f"{nm}.{key}", f"must be {'> 0' if positive else '>= 0'}, got {v}")
    return v


def parse_actuator(a: dict, where: str, nm: str, rho: float):
    """One ``[[actuators.<set>]]`` entry of a model type (propeller, fin, thruster)."""
    kind = a.get("type")
    if "name" not in a:
        raise ParameterError(where, nm, "needs a name")
    common = dict(time_constant=_num(a, "time_constant", where, nm, 0.0, nonneg=True),
                  rate_limit=_num(a, "rate_limit", where, nm, math.inf, positive=True),
                  source=str(a.get("source", "")))
    lo, hi = _num(a, "min", where, nm), _num(a, "max", where, nm)
    if not (math.isfinite(lo) and math.isfinite(hi) and lo <= 0 <= hi and lo < hi):
        raise ParameterError(where, nm, f"limits must satisfy min <= 0 <= max, got [{lo}, {hi}]")
    if kind == "propeller":
        D = _num(a, "diameter", where, nm, positive=True)
        jmax = _num(a, "J_max", where, nm, positive=True)
        kt0, kq0 = _num(a, "KT_0", where, nm, positive=True), _num(a, "KQ_0", where, nm, positive=True)
        ktm, kqm = _num(a, "KT_Jmax", where, nm), _num(a, "KQ_Jmax", where, nm)
        return Propeller(str(a["name"]), D, kt0, (ktm - kt0) / jmax, kq0, (kqm - kq0) / jmax,
                         _num(a, "thrust_deduction", where, nm, nonneg=True), _num(a, "wake_fraction", where, nm, nonneg=True),
                         _num(a, "torque_scale", where, nm, 1.0), lo, hi, **common)
    if kind == "fin":
        return Fin(str(a["name"]), _num(a, "area", where, nm, positive=True), _num(a, "CL_delta", where, nm, positive=True),
                   _num(a, "CD_delta", where, nm, nonneg=True), _vec3(a, "position", where, nm),
                   _vec3(a, "lift_axis", where, nm, True), _vec3(a, "span_axis", where, nm, True), lo, hi, **common)
    if kind == "thruster":
        try:
            xs, ys = (tuple(float(v) for v in col) for col in zip(*a["curve"]))
        except (KeyError, TypeError, ValueError):
            raise ParameterError(where, f"{nm}.curve", "needs [[setpoint, thrust N], ...]") from None
        if len(xs) < 2 or np.any(np.diff(xs) <= 0) or np.any(np.diff(ys) <= 0):
            raise ParameterError(where, f"{nm}.curve", "setpoints and thrusts must both increase")
        return Thruster(str(a["name"]), _vec3(a, "position", where, nm), _vec3(a, "direction", where, nm, True),
                        (xs, ys), lo, hi, **common)
    raise ParameterError(where, f"{nm}.type", f"unknown actuator type {kind!r}: column, propeller, fin or thruster")


# -- the set: forces (readable and generated), dynamics ---------------------------------------
class ActuatorSet:
    """The actuators of one preset set: forces from their states, first-order dynamics."""

    def __init__(self, params: VehicleParams, actuators: Sequence):
        self.params = params
        self.actuators = tuple(actuators)
        self.names = [a.name for a in self.actuators]
        self.lo = np.array([a.min for a in self.actuators], float)
        self.hi = np.array([a.max for a in self.actuators], float)
        self.tc = np.array([a.time_constant for a in self.actuators], float)
        self.rate = np.array([a.rate_limit for a in self.actuators], float)
        self.units = [a.unit for a in self.actuators]

    @classmethod
    def from_params(cls, params: VehicleParams, name: str = "underactuated") -> "ActuatorSet":
        if name not in params.actuators:
            raise ValueError(f"preset {params.name} has no actuator set {name!r}; it has {sorted(params.actuators)}")
        return cls(params, params.actuators[name])

    @property
    def n(self) -> int:
        return len(self.actuators)

    @property
    def is_ideal(self) -> bool:
        """Only column actuators without dynamics: tau = B u, as the dissertation assumes."""
        return all(a.kind == "column" and a.time_constant == 0 for a in self.actuators)

    def clip(self, command) -> np.ndarray:
        return np.clip(np.asarray(command, float), self.lo, self.hi)

    def state_rate(self, state, command) -> np.ndarray:
        """x_dot = clip((c - x) / T, -rate, rate) for actuators with T > 0, else 0 (x follows c at once)."""
        state, command = np.asarray(state, float), self.clip(command)
        with np.errstate(divide="ignore", invalid="ignore"):
            r = np.where(self.tc > 0, (command - state) / np.where(self.tc > 0, self.tc, 1.0), 0.0)
        return np.clip(r, -self.rate, self.rate)

    # readable reference ------------------------------------------------------------------
    def forces(self, nu_r, state) -> np.ndarray:
        """Generalised force (6,) from actuator states at relative velocity nu_r."""
        nu_r, state = np.asarray(nu_r, float), np.asarray(state, float)
        rho, v = self.params.rho, nu_r[:3]
        out = np.zeros(6)
        for a, x in zip(self.actuators, state):
            if a.kind == "column":
                out += np.asarray(a.column) * x
            elif a.kind == "propeller":
                T, Q = a.thrust_torque(rho, float(np.linalg.norm(v)), float(x))
                out[0] += (1.0 - a.thrust_deduction) * T
                out[3] += a.torque_scale * Q
            elif a.kind == "fin":
                s = np.asarray(a.span_axis)
                qA = 0.5 * rho * (v @ v - (v @ s) ** 2) * a.area
                F = qA * a.cl_delta * x * np.asarray(a.lift_axis) - qA * a.cd_delta * x * x * np.array([1.0, 0, 0])
                out[:3] += F
                out[3:] += _cross(a.position, F)
            else:
                d = np.asarray(a.direction)
                F = a.thrust(float(x)) * d
                out[:3] += F
                out[3:] += _cross(a.position, F)
        return out

    # generated fast form -----------------------------------------------------------------
    def force_source(self, batch: bool) -> str:
        """Python source of act(ur, vr, wr, x0..x{n-1}) -> (X, Y, Z, K, M, N), constants folded."""
        rho = self.params.rho
        acc = [[] for _ in range(6)]
        L = [f"def act(ur, vr, wr{''.join(f', x{i}' for i in range(self.n))}):"]
        need_U = any(a.kind == "propeller" for a in self.actuators)
        if need_U:
            L.append("    U = sqrt(ur * ur + vr * vr + wr * wr)")
        for i, a in enumerate(self.actuators):
            x = f"x{i}"
            if a.kind == "column":
                for k, c in enumerate(a.column):
                    if c:
                        acc[k].append(f"{float(c)!r} * {x}")
            elif a.kind == "propeller":
                D = a.diameter
                L.append(f"    n{i} = {x} * {1 / 60.0!r}; an{i} = abs(n{i})")
                L.append(f"    pos{i} = " + (f"(n{i} > 0) * 1.0" if batch else f"1.0 if n{i} > 0 else 0.0"))
                L.append(f"    j{i} = {(1 - a.wake_fraction) / D!r} * U * an{i} * pos{i}")  # (V_a / D) |n| on n > 0
                acc[0].append(f"{(1 - a.thrust_deduction) * rho * D ** 4!r} * ({a.kt0!r} * an{i} * n{i} + {a.ktj!r} * j{i})")
                acc[3].append(f"{a.torque_scale * rho * D ** 5!r} * ({a.kq0!r} * an{i} * n{i} + {a.kqj!r} * j{i})")
            elif a.kind == "fin":
                s = a.span_axis
                vs = " + ".join(f"{c!r} * {n}" for c, n in zip(s, ("ur", "vr", "wr")) if c)
                L.append(f"    vs{i} = {vs or '0.0'}")
                L.append(f"    qa{i} = {0.5 * rho * a.area!r} * (ur * ur + vr * vr + wr * wr - vs{i} * vs{i})")
                L.append(f"    l{i} = qa{i} * {x}; d{i} = l{i} * {x}")
                lift = np.asarray(a.lift_axis) * a.cl_delta
                drag = np.array([-a.cd_delta, 0.0, 0.0])
                r = a.position
                for k in range(3):
                    if lift[k]:
                        acc[k].append(f"{float(lift[k])!r} * l{i}")
                    if drag[k]:
                        acc[k].append(f"{float(drag[k])!r} * d{i}")
                ml, md = _cross(r, lift), _cross(r, drag)
                for k in range(3):
                    if ml[k]:
                        acc[3 + k].append(f"{float(ml[k])!r} * l{i}")
                    if md[k]:
                        acc[3 + k].append(f"{float(md[k])!r} * d{i}")
            else:
                L.append(f"    t{i} = thrust{i}({x})")
                d = np.asarray(a.direction)
                col = np.concatenate([d, _cross(a.position, d)])
                for k in range(6):
                    if col[k]:
                        acc[k].append(f"{float(col[k])!r} * t{i}")
        zero = "0.0 * ur" if batch else "0.0"
        L.append("    return (" + ", ".join(" + ".join(t) if t else zero for t in acc) + ")")
        return "\n".join(L) + "\n"

    def make_force_fn(self, batch: bool = False):
        ns = {"sqrt": np.sqrt if batch else math.sqrt}
        for i, a in enumerate(self.actuators):
            if a.kind == "thruster":
                xs, ys = a.curve
                if batch:
                    ns[f"thrust{i}"] = lambda s, xs=xs, ys=ys: np.interp(s, xs, ys)
                else:
                    ns[f"thrust{i}"] = _piecewise(xs, ys)
        src = self.force_source(batch)
        exec(compile(src, f"<vehicle_sim.actuators {self.params.name}>", "exec"), ns)
        fn = ns["act"]
        fn.source = src
        return fn


def _piecewise(xs, ys):
    xs, ys = list(xs), list(ys)

    def f(s):
        if s <= xs[0]:
            return ys[0]
        if s >= xs[-1]:
            return ys[-1]
        k = bisect.bisect_right(xs, s) - 1
        return ys[k] + (ys[k + 1] - ys[k]) * (s - xs[k]) / (xs[k + 1] - xs[k])
    return f


# -- allocation -----------------------------------------------------------------------------
class LagInverse:
    """Feed-forward through the actuators' first-order lags: the command that brings each actuator
    (time constant T, command held over h) to the allocated setpoint within one control period
    where its limits allow: c = x + (x_set - x) / (1 - exp(-h / T)), clipped to [min, max], with x
    the lag model's prediction of the actuator state (actuators report none). Actuators without
    dynamics get the setpoint. Measured on remus100 (propeller T = 1 s): without it the surge
    loop, whose bandwidth is ~1.5 rad/s, overshoots the held speed by 60 % after a start and
    slows to where the fins no longer steer."""

    def __init__(self, aset: "ActuatorSet"):
        self.set = aset
        self.x = np.zeros(aset.n)
        self._motor = np.array([a.kind in ("propeller", "thruster") for a in aset.actuators])

    def __call__(self, setpoint, h: float, feed_forward: bool = True) -> np.ndarray:
        """The command for this period (``feed_forward=False``: the setpoint itself, e.g. zero in the
        safe state; the prediction follows either way). For propellers and thrusters the feed-forward
        never reverses the setpoint's sign (no full reverse to reach zero thrust sooner); fins may
        cross zero to reach a smaller deflection in time."""
        a = self.set
        sp = a.clip(setpoint)
        lagged = a.tc > 0
        gain = np.where(lagged, -np.expm1(-h / np.where(lagged, a.tc, 1.0)), 1.0)  # 1 - exp(-h/T)
        c = sp
        if feed_forward:
            c = a.clip(np.where(lagged, self.x + (sp - self.x) / gain, sp))
            keep = np.where(sp >= 0, np.maximum(c, 0.0), np.minimum(c, 0.0))
            c = np.where(self._motor, keep, c)
        step = np.clip(gain * (c - self.x), -a.rate * h, a.rate * h)
        self.x = np.where(lagged, self.x + step, c)
        return c


@dataclass(frozen=True)
class AllocationResult:
    command: np.ndarray  # saturated commands, actuator units
    normalised: np.ndarray  # in [-1, 1]: command / max (>= 0) or / -min (< 0)
    saturated: np.ndarray  # bool per actuator
    tau: np.ndarray  # achieved generalised force (6,)

    @property
    def any_saturated(self) -> bool:
        return bool(self.saturated.any())


class Allocation:
    def __init__(self, actuators: Sequence, dofs: Sequence[int] = UNDERACTUATED_DOFS, params: VehicleParams | None = None):
        if not actuators:
            raise ValueError("no actuators")
        self.actuators = tuple(actuators)
        self.names = [a.name for a in actuators]
        self.dofs = tuple(dofs)
        self.lo = np.array([a.min for a in actuators], float)
        self.hi = np.array([a.max for a in actuators], float)
        self.model = not all(a.kind == "column" for a in self.actuators)
        if self.model:
            if params is None:
                raise ValueError("actuator models need the vehicle parameters (Allocation.from_params)")
            self.set = ActuatorSet(params, self.actuators)
            self._force = self.set.make_force_fn()  # the simulator's generated force function
            self.params = params
            self.B = self.effort_matrix(params.nominal_speed)
            self.served = self._served_dofs(self.B)
            self._served_slow = self._served_dofs(self.effort_matrix(0.0))  # fins without flow: no authority
            return
        self.B = np.array([a.column for a in actuators], float).T  # (6, n)
        Bc = self.B[list(self.dofs)]
        if np.linalg.matrix_rank(Bc) < len(self.dofs):
            raise ValueError(f"actuators {self.names} cannot produce every commanded DOF {self.dofs}")
        self._pinv = np.linalg.pinv(Bc)
        self.served = self.dofs

    @classmethod
    def from_params(cls, params: VehicleParams, name: str = "underactuated") -> "Allocation":
        if name not in params.actuators:
            raise ValueError(f"preset {params.name} has no actuator set {name!r}; it has {sorted(params.actuators)}")
        dofs = UNDERACTUATED_DOFS if name == "underactuated" else tuple(range(6))
        return cls(params.actuators[name], dofs, params)

    @classmethod
    def ideal(cls, dofs: Sequence[int] = UNDERACTUATED_DOFS) -> "Allocation":
        """Unlimited generalised-force actuators on ``dofs`` (the dissertation's assumption)."""
        acts = [Actuator(f"tau_{i}", tuple(float(i == j) for j in range(6)), "N or N m", -np.inf, np.inf) for i in dofs]
        return cls(acts, dofs)

    # model linearisation -------------------------------------------------------------------
    def effort_matrix(self, speed: float) -> np.ndarray:
        """(6, n): generalised force per unit effort (fin: per rad at U_f = speed; propeller/thruster: per N)."""
        cols = []
        rho = self.params.rho
        for a in self.actuators:
            if a.kind == "column":
                cols.append(np.asarray(a.column, float))
            elif a.kind == "propeller":
                ratio = a.torque_scale * a.diameter * a.kq0 / a.kt0
                cols.append(np.array([1.0 - a.thrust_deduction, 0, 0, ratio, 0, 0]))
            elif a.kind == "fin":
                F = 0.5 * rho * speed ** 2 * a.area * a.cl_delta * np.asarray(a.lift_axis)
                cols.append(np.concatenate([F, _cross(a.position, F)]))
            else:
                d = np.asarray(a.direction)
                cols.append(np.concatenate([d, _cross(a.position, d)]))
        return np.array(cols).T

    def _served_dofs(self, B) -> tuple[int, ...]:
        """The commanded DOFs served independently, chosen greedily by authority (|row| x limits)."""
        span = np.maximum(np.abs(self.lo), np.abs(self.hi))
        span = np.where(np.isfinite(span), span, 1.0)
        for k, a in enumerate(self.actuators):  # propeller effort is thrust: its span is the thrust at max rpm
            if a.kind == "propeller":
                span[k] = abs(a.thrust_torque(self.params.rho, 0.0, a.max)[0])
            elif a.kind == "thruster":
                span[k] = max(abs(a.curve[1][0]), abs(a.curve[1][-1]))
        authority = {d: float(np.abs(B[d] * span).max()) for d in self.dofs}
        chosen: list[int] = []
        for d in sorted(self.dofs, key=lambda d: -authority[d]):
            if authority[d] <= 0:
                continue
            if np.linalg.matrix_rank(B[chosen + [d]], tol=1e-9 * authority[d]) > len(chosen):
                chosen.append(d)
        return tuple(sorted(chosen))

    def _commands(self, effort, speed) -> np.ndarray:
        out = np.array(effort, float)
        for k, a in enumerate(self.actuators):
            if a.kind == "propeller":
                out[k] = a.rpm_for_thrust(self.params.rho, speed, effort[k])
            elif a.kind == "thruster":
                out[k] = a.setpoint_for(effort[k])
        return out

    def allocate(self, tau, nu=None) -> AllocationResult:
        """tau (6,) -> commands; ``nu`` (body velocity, for actuator models) defaults to the nominal speed ahead."""
        tau = np.asarray(tau, float)
        if tau.shape != (6,) or not np.all(np.isfinite(tau)):
            raise ValueError(f"tau must be 6 finite numbers, got {tau!r}")
        if not self.model:
            u = self._pinv @ tau[list(self.dofs)]
            sat = np.clip(u, self.lo, self.hi)
            return AllocationResult(sat, self.normalise(sat), (u < self.lo) | (u > self.hi), self.B @ sat)
        nu_r = np.array([self.params.nominal_speed, 0, 0, 0, 0, 0]) if nu is None else np.asarray(nu, float)
        speed = float(np.linalg.norm(nu_r[:3]))
        B = self.effort_matrix(speed) if nu is not None else self.B
        # which DOFs are served changes only where fins lose their authority (U^2): below 10 % of the
        # nominal speed (1 % of the fin authority) they count as absent
        if nu is None or speed >= 0.1 * self.params.nominal_speed:
            served = self.served
        else:
            served = self._served_slow
        if not served:  # e.g. fins only at rest
            cmd = np.zeros(len(self.actuators))
            return AllocationResult(cmd, cmd, np.zeros(len(cmd), bool), self.set.forces(nu_r, cmd))
        rows = list(served)
        Bs = B[rows]
        P = np.linalg.inv(Bs) if Bs.shape[0] == Bs.shape[1] else np.linalg.pinv(Bs)  # small: 3 x 3 for a torpedo
        target = tau[rows]
        effort = P @ target
        u, v, w = (float(x) for x in nu_r[:3])
        scale = np.abs(target).max() + 1e-9
        for _ in range(3):  # refine on the model's actual forces (fin drag, side forces, K_T(J))
            raw = self._commands(effort, speed)
            cmd = np.clip(raw, self.lo, self.hi)
            res = target - np.array(self._force(u, v, w, *cmd.tolist()))[rows]
            if np.abs(res).max() <= 1e-9 * scale:
                break
            effort = effort + P @ res
        raw = self._commands(effort, speed)
        cmd = np.clip(raw, self.lo, self.hi)
        sat = (raw < self.lo - 1e-12 * np.abs(self.lo)) | (raw > self.hi + 1e-12 * np.abs(self.hi))
        return AllocationResult(cmd, self.normalise(cmd), sat, np.array(self._force(u, v, w, *cmd.tolist())))

    def normalise(self, sat):
        with np.errstate(divide="ignore", invalid="ignore"):
            norm = np.where(sat >= 0, sat / self.hi, -sat / self.lo)
        return np.nan_to_num(norm)

    def forces(self, command, nu=None) -> np.ndarray:
        """Generalised force from (already limited) actuator commands."""
        c = np.clip(np.asarray(command, float), self.lo, self.hi)
        if not self.model:
            return self.B @ c
        u, v, w = (self.params.nominal_speed, 0.0, 0.0) if nu is None else (float(x) for x in nu[:3])
        return np.array(self._force(u, v, w, *c.tolist()))
