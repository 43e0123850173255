"""Vehicle parameters as data: typed, unit-checked, validated on load.

Symbols (dissertation ch. 3): M_RB rigid-body and M_A added-mass inertia
(3.6)-(3.14), D_l linear and D_n quadratic damping (3.30)-(3.37), W = m g and
B = rho g volume with CG r_g and CB r_b for the restoring forces (3.38)-(3.41).
Coefficients are stored as SNAME hydrodynamic derivatives (X_udot, X_u, X_u|u|
... all <= 0), as the dissertation writes them; the matrices are their negatives.
A preset file is TOML; every value carries its unit and source.

Optional hydrodynamic terms of the general model (Fossen 2021, ch. 8), each
off unless the preset has its table:

* ``hydrodynamics.munk``: "full" (default) keeps the whole added-mass Coriolis
  C_A(nu_r) nu_r; "zero_pitch" zeroes its entries CA[4][0], CA[0][4], CA[4][2],
  CA[2][4] (the pitch Munk moment and its counterparts), "zero_pitch_yaw" also
  CA[5][0], CA[0][5], CA[5][1], CA[1][5] (yaw), as Fossen's remus100 does: the
  Munk moment destabilises a model that lacks quadratic rotational damping.
* ``hydrodynamics.linear_damping_decay`` (s/m): D_l,ii scaled by exp(-c_i U_r),
  U_r = |(u_r, v_r, w_r)| (Fossen's low-speed linear damping).
* ``[hydrodynamics.hull_lift_drag]``: the hull as a low-aspect-ratio wing of
  span b and area S (Beard & McLain 2012; Fossen 2021 eq. 8.?): alpha =
  atan2(w_r, u_r), CL = CL_alpha alpha, CL_alpha = pi AR / (1 + sqrt(1 + (AR/2)^2)),
  AR = b^2 / S, CD = CD_0 + CL^2 / (pi e AR); lift and drag at 1/2 rho U_r^2 S
  rotated from flow to body axes (X, Z).
* ``[hydrodynamics.cross_flow]``: cross-flow drag by strip theory with the 2-D
  Hoerner coefficient: Y = -1/2 rho T Cd_2D sum_i |v_r + x_i r|(v_r + x_i r) dx,
  N = -1/2 rho T Cd_2D sum_i x_i |.|(.) dx over strips+1 stations x_i = -L/2 + i dx,
  dx = L / strips (Fossen's sum); the vertical plane (Z, M with w_r - x_i q and
  width B) when planes include "vertical".
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

__all__ = ["ParameterError", "Actuator", "HullLiftDrag", "CrossFlow", "VehicleParams", "load_preset", "preset_names",
           "skew", "hoerner", "MUNK_ZEROED"]

# (row, col) entries of C_A(nu_r) that each Munk option sets to zero
MUNK_ZEROED = {
    "full": (),
    "zero_pitch": ((4, 0), (0, 4), (4, 2), (2, 4)),
    "zero_pitch_yaw": ((4, 0), (0, 4), (4, 2), (2, 4), (5, 0), (0, 5), (5, 1), (1, 5)),
}

_HOERNER = (  # B / 2T -> 2-D cross-flow drag coefficient, digitised from Hoerner (1965) as in Fossen (2021)
    (0.0109, 0.1766, 0.3530, 0.4519, 0.4728, 0.4929, 0.4933, 0.5585, 0.6464, 0.8336,
     0.9880, 1.3081, 1.6392, 1.8600, 2.3129, 2.6000, 3.0088, 3.4508, 3.7379, 4.0031),
    (1.9661, 1.9657, 1.8976, 1.7872, 1.5837, 1.2786, 1.2108, 1.0836, 0.9986, 0.8796,
     0.8284, 0.7599, 0.6914, 0.6571, 0.6307, 0.5962, 0.5868, 0.5859, 0.5599, 0.5593),
)


def hoerner(beam: float, draft: float) -> float:
    """Hoerner's 2-D cross-flow drag coefficient for a section of beam B and draft T."""
    return float(np.interp(beam / (2.0 * draft), *_HOERNER))

_LIN = ["kg", "kg", "kg", "kg m^2", "kg m^2", "kg m^2"]


class ParameterError(ValueError):
    """A preset value is missing, malformed or physically invalid; names the field."""

    def __init__(self, where: str, fieldname: str, message: str):
        super().__init__(f"{where}: {fieldname}: {message}")
        self.field = fieldname


def skew(a) -> np.ndarray:
    """S(a) with S(a) b = a x b."""
    return np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])


@dataclass(frozen=True)
class Actuator:
    """One actuator: tau += column * command, command limited to [min, max] (unit)."""

    name: str
    column: tuple[float, ...]
    unit: str
    min: float
    max: float
    source: str = ""
    time_constant: float = 0.0  # s; 0: the command acts at once (no dynamics)
    rate_limit: float = np.inf  # unit/s

    kind = "column"


@dataclass(frozen=True)
class HullLiftDrag:
    """Hull lift and drag as a low-aspect-ratio wing (module docstring)."""

    span: float  # b (m)
    area: float  # S (m^2)
    cd0: float  # parasitic drag coefficient CD_0 (-)
    oswald: float  # Oswald efficiency e (-)

    @property
    def aspect_ratio(self) -> float:
        return self.span ** 2 / self.area

    @property
    def cl_alpha(self) -> float:
        ar = self.aspect_ratio
        return float(np.pi * ar / (1.0 + np.sqrt(1.0 + (ar / 2.0) ** 2)))


@dataclass(frozen=True)
class CrossFlow:
    """Cross-flow drag by strip theory (module docstring)."""

    length: float  # m
    beam: float  # B (m): width of the section, used in the vertical plane
    draft: float  # T (m): height of the section, used in the horizontal plane
    cd_2d: float  # Hoerner 2-D coefficient (-)
    strips: int = 20
    planes: tuple[str, ...] = ("horizontal",)

    @property
    def stations(self) -> np.ndarray:
        dx = self.length / self.strips
        return -self.length / 2 + dx * np.arange(self.strips + 1)


@dataclass(frozen=True)
class VehicleParams:
    name: str
    provenance: str  # "derived" or "published"
    rho: float
    g: float
    length: float
    radius: float
    mass: float
    inertia: np.ndarray  # (3, 3) about the CG
    r_g: np.ndarray  # CG in body axes from the body origin (m)
    r_b: np.ndarray  # CB
    volume: float
    added_mass: np.ndarray  # (6, 6) SNAME derivatives, <= 0 on the diagonal
    linear_damping: np.ndarray  # (6, 6) SNAME derivatives X_u ... N_r
    quadratic_damping: np.ndarray  # (6,) X_u|u| ... N_r|r|
    actuators: dict[str, tuple] = field(default_factory=dict)  # Actuator or actuators.* models
    description: str = ""
    munk: str = "full"  # see MUNK_ZEROED
    damping_decay: np.ndarray = field(default_factory=lambda: np.zeros(6))  # s/m
    hull: HullLiftDrag | None = None
    cross_flow: CrossFlow | None = None
    nominal_speed: float = 1.5  # m/s: speed at which allocation linearises fins when none is given
    cruise_speed: float | None = None  # m/s: the speed missions are flown at (control.speed = "auto"); None: the dissertation's

    # -- derived matrices --------------------------------------------------
    @property
    def W(self) -> float:
        return self.mass * self.g

    @property
    def B(self) -> float:
        """Buoyancy rho g volume; a volume within 1e-12 of m / rho is neutral (B = W
        exactly), so that float rounding of the preset does not create a net force."""
        if abs(self.volume * self.rho - self.mass) <= 1e-12 * self.mass:
            return self.W
        return self.rho * self.g * self.volume

    @property
    def M_RB(self) -> np.ndarray:
        """Rigid-body inertia about the body origin (3.6; Fossen 3.44), parallel-axis inertia."""
        m, S = self.mass, skew(self.r_g)
        Io = self.inertia - m * S @ S
        return np.block([[m * np.eye(3), -m * S], [m * S, Io]])

    @property
    def M_A(self) -> np.ndarray:
        """Added mass (3.11): M_A = -[X_udot ...]."""
        return -self.added_mass

    @property
    def M(self) -> np.ndarray:
        return self.M_RB + self.M_A

    @property
    def D_l(self) -> np.ndarray:
        """Linear damping matrix (3.30)."""
        return -self.linear_damping

    @property
    def d_quad(self) -> np.ndarray:
        """Quadratic damping coefficients d_u ... d_r (3.31), >= 0."""
        return -self.quadratic_damping

    def lumped(self) -> dict[str, float]:
        """The 19 parameters of the simplified model (3.49): m1..m6, d1..d6, du..dr, alpha_g.

        Exact for the symmetric torpedo of Remarks 3.2.1-3.2.5 (origin at the CG, diagonal M and D); any
        other preset gets the symmetric-torpedo approximation about its CG (``lumped_about_cg``), or a
        ParameterError naming why the controller cannot serve it.
        """
        where = self.name
        exact = (not np.any(self.r_g != 0) and not np.any(self.r_b[:2] != 0) and self.hull is None
                 and self.cross_flow is None and not np.any(self.damping_decay))
        if not exact:
            return self.lumped_about_cg()
        if np.any(self.r_g != 0) or np.any(self.r_b[:2] != 0):
            raise ParameterError(where, "r_g/r_b", "the simplified model needs the origin at the CG and x_B = y_B = 0")
        for nm, A in (("M", self.M), ("linear_damping", self.D_l)):
            if np.any(A - np.diag(np.diag(A))):
                raise ParameterError(where, nm, "the simplified model needs a diagonal matrix")
        if abs(self.W - self.B) > 1e-9 * self.W:
            raise ParameterError(where, "volume", "the simplified model needs neutral buoyancy W = B")
        m, d, dq = np.diag(self.M), np.diag(self.D_l), self.d_quad
        out = {f"m{i + 1}": float(m[i]) for i in range(6)} | {f"d{i + 1}": float(d[i]) for i in range(6)}
        out |= {f"d_{c}": float(v) for c, v in zip("uvwpqr", dq)}
        out["alpha_g"] = float((self.r_g[2] - self.r_b[2]) * self.W)
        return out


    def lumped_about_cg(self, speed: float | None = None, coupling_limit: float = 0.25) -> dict[str, float]:
        """The 19 lumped parameters of (3.49) for a general preset: the symmetric-torpedo approximation.

        * M and D_l are moved to the CG, M_CG = H(-r_g)^T M H(-r_g) (Fossen 2021, (3.45)), and their
          diagonals kept; an off-diagonal coupling |A_ij| / sqrt(A_ii A_jj) above ``coupling_limit``
          (after the move) is refused.
        * Speed-dependent terms are linearised at ``speed`` (default the preset's nominal speed): the
          decaying linear damping at exp(-c U); hull drag adds d_u = 1/2 rho S CD_0, hull lift the
          linear heave damping 1/2 rho S (CL_alpha + CD_0) U; cross-flow strips add
          d_v = 1/2 rho T Cd sum dx and d_r = 1/2 rho T Cd sum |x_i|^3 dx (vertical plane: d_w, d_q
          with B). A hull with cross-flow in the horizontal plane only is taken as axisymmetric:
          d_w, d_q copy d_v, d_r (the symmetric torpedo's vertical plane equals its horizontal one).
        * alpha_g = (z_G - z_B) W; the CB must lie straight above the CG and W = B.
        * The 'underactuated' actuator set must produce X, M and N (a roll moment it cannot make
          independently is left to the adaptation).
        The controller's adaptation absorbs the rest (cross-couplings, Munk terms, fin side forces).
        """
        where = self.name
        if abs(self.W - self.B) > 1e-9 * self.W:
            raise ParameterError(where, "volume", f"the controller needs neutral buoyancy W = B (W - B = {self.W - self.B:.3g} N)")
        if np.any(np.abs(self.r_g[:2] - self.r_b[:2]) > 1e-9):
            raise ParameterError(where, "r_g/r_b", "the controller needs the CB straight above the CG "
                                 f"(x_G - x_B, y_G - y_B = {(self.r_g[:2] - self.r_b[:2]).tolist()} m)")
        bgz = float(self.r_g[2] - self.r_b[2])
        if not bgz > 0:
            raise ParameterError(where, "r_g/r_b", f"the controller needs the CB above the CG (BG_z = {bgz} m <= 0)")
        U = self.nominal_speed if speed is None else float(speed)
        Hm = np.eye(6)
        Hm[:3, 3:] = skew(-self.r_g).T
        M = Hm.T @ self.M @ Hm
        D = Hm.T @ self.D_l @ Hm
        for nm, A in (("M", M), ("linear_damping", D)):
            d = np.sqrt(np.abs(np.outer(np.diag(A), np.diag(A))))
            with np.errstate(divide="ignore", invalid="ignore"):
                ratio = np.where(d > 0, np.abs(A - np.diag(np.diag(A))) / d, 0.0)
            if ratio.max() > coupling_limit:
                i, j = np.unravel_index(np.argmax(ratio), ratio.shape)
                raise ParameterError(where, nm, f"coupling ({i}, {j}) about the CG is {ratio.max():.2f} of the diagonal "
                                     f"(> {coupling_limit}): the symmetric-torpedo approximation does not hold")
        m = np.diag(M).copy()
        d = np.diag(D) * np.exp(-self.damping_decay * U)
        dq = self.d_quad.copy()
        if self.hull is not None:
            h = self.hull
            dq[0] += 0.5 * self.rho * h.area * h.cd0
            d[2] += 0.5 * self.rho * h.area * (h.cl_alpha + h.cd0) * U
        cf = self.cross_flow
        if cf is not None:
            x, dx = cf.stations, cf.length / cf.strips
            for plane, width, (iv, ir) in (("horizontal", cf.draft, (1, 5)), ("vertical", cf.beam, (2, 4))):
                if plane in cf.planes:
                    c = 0.5 * self.rho * width * cf.cd_2d * dx
                    dq[iv] += c * len(x)
                    dq[ir] += c * float(np.sum(np.abs(x) ** 3))
            if "vertical" not in cf.planes:
                dq[2], dq[4] = max(dq[2], dq[1]), max(dq[4], dq[5])
        if "underactuated" not in self.actuators:
            raise ParameterError(where, "actuators", "the controller needs an 'underactuated' actuator set")
        from .actuators import Allocation

        served = Allocation.from_params(self, "underactuated").served
        missing = [n for k, n in zip((0, 4, 5), "XMN") if k not in served]
        if missing:
            raise ParameterError(where, "actuators.underactuated", f"cannot produce {', '.join(missing)} "
                                 "(the path-following controller needs surge force, pitch and yaw moments)")
        out = {f"m{i + 1}": float(m[i]) for i in range(6)} | {f"d{i + 1}": float(d[i]) for i in range(6)}
        out |= {f"d_{c}": float(v) for c, v in zip("uvwpqr", dq)}
        out["alpha_g"] = bgz * self.W
        return out


# -- loading -------------------------------------------------------------------
_PRESETS = Path(__file__).parent / "presets"


def preset_names() -> list[str]:
    return sorted(p.stem for p in _PRESETS.glob("*.toml"))


def load_preset(name_or_path: str | Path = "torpedo-2.3m") -> VehicleParams:
    """Load a shipped preset by name, or a TOML file by path; validate it."""
    p = Path(name_or_path)
    if p.suffix == ".toml" or p.exists():
        text, where = p.read_text(encoding="utf-8"), str(p)
    else:
        res = _PRESETS / f"{name_or_path}.toml"
        if not res.is_file():
            raise ParameterError(str(name_or_path), "preset", f"unknown preset; available: {', '.join(preset_names())}")
        text, where = res.read_text(encoding="utf-8"), f"preset {name_or_path}"
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ParameterError(where, "file", f"invalid TOML: {e}") from None
    return _parse(data, where)


def _entry(data: dict, section: str, key: str, where: str) -> dict:
    sec = data.get(section)
    if not isinstance(sec, dict) or key not in sec:
        raise ParameterError(where, f"{section}.{key}", "missing (no silent defaults)")
    e = sec[key]
    if not isinstance(e, dict) or not {"value", "unit", "source"} <= e.keys():
        raise ParameterError(where, f"{section}.{key}", "must be a table with value, unit and source")
    return e


def _value(data, section, key, where, unit, shape_options):
    e = _entry(data, section, key, where)
    name = f"{section}.{key}"
    if e["unit"] != unit:
        raise ParameterError(where, name, f"unit {e['unit']!r}, expected {unit!r}")
    try:
        v = np.asarray(e["value"], dtype=float)
    except (TypeError, ValueError):
        raise ParameterError(where, name, "value must be numeric") from None
    if v.shape not in shape_options:
        raise ParameterError(where, name, f"shape {v.shape}, expected one of {shape_options}")
    if not np.all(np.isfinite(v)):
        raise ParameterError(where, name, "value must be finite")
    return v


def _parse(data: dict, where: str) -> VehicleParams:
    veh = data.get("vehicle", {})
    if not isinstance(veh, dict) or "name" not in veh or veh.get("provenance") not in ("derived", "published"):
        raise ParameterError(where, "vehicle", "needs name and provenance = 'derived' | 'published'")
    sc = lambda s, k, u: float(_value(data, s, k, where, u, [()]))  # noqa: E731
    rho, g = sc("environment", "rho", "kg/m^3"), sc("environment", "g", "m/s^2")
    length, radius = sc("geometry", "length", "m"), sc("geometry", "radius", "m")
    mass, volume = sc("rigid_body", "mass", "kg"), sc("rigid_body", "volume", "m^3")
    for nm, v in (("environment.rho", rho), ("environment.g", g), ("geometry.length", length),
                  ("geometry.radius", radius), ("rigid_body.mass", mass), ("rigid_body.volume", volume)):
        if not v > 0:
            raise ParameterError(where, nm, f"must be > 0, got {v}")
    inertia = _value(data, "rigid_body", "inertia", where, "kg m^2", [(3,), (3, 3)])
    if _entry(data, "rigid_body", "inertia", where).get("about", "CG") != "CG":
        raise ParameterError(where, "rigid_body.inertia", "must be given about the CG (about = 'CG')")
    inertia = np.diag(inertia) if inertia.ndim == 1 else inertia
    if not np.allclose(inertia, inertia.T, rtol=0, atol=1e-12 * np.abs(inertia).max()):
        raise ParameterError(where, "rigid_body.inertia", "inertia tensor must be symmetric")
    ev = np.linalg.eigvalsh(inertia)
    if ev.min() <= 0:
        raise ParameterError(where, "rigid_body.inertia", f"must be positive definite (eigenvalues {ev})")
    r_g = _value(data, "rigid_body", "r_g", where, "m", [(3,)])
    r_b = _value(data, "rigid_body", "r_b", where, "m", [(3,)])

    def six(key, unit_diag, sign_name):
        e = _entry(data, "hydrodynamics", key, where)
        unit = unit_diag if np.asarray(e["value"], dtype=object).ndim == 1 else "SI"
        v = _value(data, "hydrodynamics", key, where, unit, [(6,), (6, 6)])
        v = np.diag(v) if v.ndim == 1 else v
        bad = np.flatnonzero(np.diag(v) > 0)
        if bad.size:
            raise ParameterError(where, f"hydrodynamics.{key}",
                                 f"{sign_name}[{bad[0]}] = {np.diag(v)[bad[0]]} > 0: SNAME derivatives are <= 0 ((3.27)/(3.35))")
        if not np.allclose(v, v.T, rtol=0, atol=1e-12 * max(np.abs(v).max(), 1.0)) and key == "added_mass":
            raise ParameterError(where, "hydrodynamics.added_mass", "added-mass matrix must be symmetric")
        return v

    added = six("added_mass", _LIN, "added mass derivative")
    lin = six("linear_damping", ["kg/s"] * 3 + ["kg m^2/s"] * 3, "linear damping derivative")
    quad = _value(data, "hydrodynamics", "quadratic_damping", where, ["kg/m"] * 3 + ["kg m^2"] * 3, [(6,)])
    if np.any(quad > 0):
        i = int(np.flatnonzero(quad > 0)[0])
        raise ParameterError(where, "hydrodynamics.quadratic_damping", f"[{i}] = {quad[i]} > 0: SNAME derivatives are <= 0 ((3.35))")
    hyd = data.get("hydrodynamics", {})
    munk = "full"
    if "munk" in hyd:
        e = _entry(data, "hydrodynamics", "munk", where)
        if e["value"] not in MUNK_ZEROED:
            raise ParameterError(where, "hydrodynamics.munk", f"{e['value']!r}: one of {sorted(MUNK_ZEROED)}")
        munk = e["value"]
    decay = np.zeros(6)
    if "linear_damping_decay" in hyd:
        decay = _value(data, "hydrodynamics", "linear_damping_decay", where, "s/m", [(6,)])
        if np.any(decay < 0):
            raise ParameterError(where, "hydrodynamics.linear_damping_decay", "must be >= 0")
    hull = cross = None
    if "hull_lift_drag" in hyd:
        sub = {"t": hyd["hull_lift_drag"]}
        f = lambda k, u: float(_value(sub, "t", k, f"{where}: hydrodynamics.hull_lift_drag", u, [()]))  # noqa: E731
        hull = HullLiftDrag(f("span", "m"), f("area", "m^2"), f("CD_0", "-"), f("oswald", "-"))
        if not (hull.span > 0 and hull.area > 0 and hull.cd0 >= 0 and 0 < hull.oswald <= 1):
            raise ParameterError(where, "hydrodynamics.hull_lift_drag", "needs span, area > 0, CD_0 >= 0, 0 < oswald <= 1")
    if "cross_flow" in hyd:
        cf = hyd["cross_flow"]
        sub = {"t": cf}
        f = lambda k, u: float(_value(sub, "t", k, f"{where}: hydrodynamics.cross_flow", u, [()]))  # noqa: E731
        planes = tuple(cf.get("planes", ["horizontal"]))
        strips = cf.get("strips", 20)
        if not (isinstance(strips, int) and strips >= 1) or not planes or not set(planes) <= {"horizontal", "vertical"}:
            raise ParameterError(where, "hydrodynamics.cross_flow", "strips must be an integer >= 1 and planes a "
                                 "non-empty subset of ['horizontal', 'vertical']")
        cross = CrossFlow(f("length", "m"), f("beam", "m"), f("draft", "m"), f("Cd_2D", "-"), strips, planes)
        if not (cross.length > 0 and cross.beam > 0 and cross.draft > 0 and cross.cd_2d >= 0):
            raise ParameterError(where, "hydrodynamics.cross_flow", "length, beam, draft must be > 0 and Cd_2D >= 0")
    nominal = 1.5
    if "nominal_speed" in veh:
        nominal = float(veh["nominal_speed"])
        if not nominal > 0:
            raise ParameterError(where, "vehicle.nominal_speed", "must be > 0 (m/s)")
    cruise = None
    if "cruise_speed" in veh:
        cruise = veh["cruise_speed"]
        if isinstance(cruise, bool) or not isinstance(cruise, (int, float)) or not cruise > 0:
            raise ParameterError(where, "vehicle.cruise_speed", f"must be > 0 (m/s), got {cruise!r}")
        cruise = float(cruise)
    from .actuators import parse_actuator

    actuators = {}
    for set_name, items in (data.get("actuators") or {}).items():
        acts = []
        for k, a in enumerate(items):
            nm = f"actuators.{set_name}[{k}]"
            if isinstance(a, dict) and a.get("type", "column") != "column":
                acts.append(parse_actuator(a, where, nm, rho))
                continue
            try:
                col = tuple(float(c) for c in a["column"])
                act = Actuator(str(a["name"]), col, str(a["unit"]), float(a["min"]), float(a["max"]), str(a.get("source", "")),
                               float(a.get("time_constant", 0.0)), float(a.get("rate_limit", np.inf)))
            except (KeyError, TypeError, ValueError) as e:
                raise ParameterError(where, nm, f"needs name, column (6), unit, min, max: {e}") from None
            if len(col) != 6 or not all(np.isfinite(col)) or not any(col):
                raise ParameterError(where, nm, "column must be 6 finite numbers, not all zero")
            if not (np.isfinite(act.min) and np.isfinite(act.max) and act.min <= 0 <= act.max and act.min < act.max):
                raise ParameterError(where, nm, f"limits must satisfy min <= 0 <= max, got [{act.min}, {act.max}]")
            acts.append(act)
        actuators[set_name] = tuple(acts)
    params = VehicleParams(str(veh["name"]), veh["provenance"], rho, g, length, radius, mass, inertia, r_g, r_b,
                           volume, added, lin, quad, actuators, str(veh.get("description", "")),
                           munk, decay, hull, cross, nominal, cruise)
    try:
        np.linalg.cholesky(params.M)
    except np.linalg.LinAlgError:
        raise ParameterError(where, "M", "M = M_RB + M_A is not symmetric positive definite") from None
    if not np.allclose(params.M, params.M.T, rtol=0, atol=1e-9 * np.abs(params.M).max()):
        raise ParameterError(where, "M", "M = M_RB + M_A is not symmetric")
    return params
