"""Open-loop replay of commanded actuator (or tau) time series, and standard manoeuvres.

``replay(inputs_csv, preset, out_csv)`` reads INPUTS with columns
``t, delta_r, delta_s, n_rpm`` (rad, rad, rpm: a propeller-and-fins preset; every
fin whose lift acts along body y takes delta_r, along z delta_s, every propeller
n_rpm) or ``t, tau_X, tau_Y, tau_Z, tau_K, tau_M, tau_N`` (N, N m: any preset).
Lines starting with ``#`` are comments. Each row's values are held from its t
to the next row's t (zero-order hold); the last row's t ends the run. The
vehicle starts at the origin, level, heading north, with body velocity nu0, and
its actuators settled at the first row's values. Times are taken on the step
grid k dt (RK4, dt = 0.01 s unless given). The output has one row every
``record_dt`` (0.1 s) and at the end: ``t,x,y,z,phi,theta,psi,u,v,w,p,q,r`` and
the actual actuator states (named by their input column).

Manoeuvres (``manoeuvre(name, preset)``), from a straight run at steady speed:

* ``turning-circle``: rudder 2/3 of its limit to starboard (10 deg on REMUS; 1/10
  of the yaw-moment limit for a column preset, whose limits are generous); advance and transfer
  at 90 deg heading change, tactical diameter (transfer at 180 deg), steady
  turning diameter, speed loss and yaw rate.
* ``zig-zag``: 10/10 (rudder +-10 deg, or 1/10 of the limit, switched at +-10 deg
  heading); first and second overshoot angles, initial turning time, period.
* ``stern-step``: stern planes 1/3 of the limit (5 deg on REMUS, Fossen's step;
  1/100 of the pitch-moment limit for a column preset) for 30 s;
  steady pitch, peak pitch and depth change.

For a preset without fin and propeller models the rudder, stern planes and
propulsion are its yaw, pitch and surge column actuators (tau level).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .actuators import ActuatorSet
from .params import VehicleParams, load_preset
from .simulator import SimulationError, Simulator

__all__ = ["ReplayError", "ReplayResult", "replay", "read_inputs", "manoeuvre", "MANOEUVRES", "STATE_COLUMNS"]

STATE_COLUMNS = ["t", "x", "y", "z", "phi", "theta", "psi", "u", "v", "w", "p", "q", "r"]
ACT_COLUMNS = ["delta_r", "delta_s", "n_rpm"]
TAU_COLUMNS = ["tau_X", "tau_Y", "tau_Z", "tau_K", "tau_M", "tau_N"]
MANOEUVRES = ("turning-circle", "zig-zag", "stern-step")


class ReplayError(ValueError):
    """Bad replay input; the message names the file, line and column."""


@dataclass
class ReplayResult:
    columns: list[str]
    data: np.ndarray  # (rows, columns)

    def column(self, name: str) -> np.ndarray:
        return self.data[:, self.columns.index(name)]


def read_inputs(path) -> tuple[str, list[str], np.ndarray]:
    """(mode 'actuators' | 'tau', value columns, (rows, 1 + k) array with t first); ReplayError on bad input."""
    p = Path(path)
    try:
        lines = p.read_text(encoding="utf-8").splitlines()
    except OSError as e:
        raise ReplayError(f"{p}: cannot read: {e.strerror or e}") from None
    except UnicodeDecodeError:
        raise ReplayError(f"{p}: not a UTF-8 text file") from None
    header, hline, rows = None, 0, []
    for no, line in enumerate(lines, 1):
        s = line.strip()
        if not s or s.startswith("#"):
            continue
        cells = [c.strip() for c in s.split(",")]
        if header is None:
            header, hline = cells, no
            continue
        if len(cells) != len(header):
            raise ReplayError(f"{p}:{no}: {len(cells)} values, the header (line {hline}) has {len(header)}")
        vals = []
        for name, c in zip(header, cells):
            try:
                v = float(c)
            except ValueError:
                raise ReplayError(f"{p}:{no}: column {name!r}: {c!r} is not a number") from None
            if not math.isfinite(v):
                raise ReplayError(f"{p}:{no}: column {name!r}: {c} is not finite")
            vals.append(v)
        rows.append((no, vals))
    if header is None:
        raise ReplayError(f"{p}: no header line (expected t,{','.join(ACT_COLUMNS)} or t,{','.join(TAU_COLUMNS)})")
    if len(set(header)) != len(header):
        raise ReplayError(f"{p}:{hline}: duplicate column names in {header}")
    if "t" not in header:
        raise ReplayError(f"{p}:{hline}: missing column 't'")
    if set(ACT_COLUMNS) <= set(header):
        mode, cols = "actuators", ACT_COLUMNS
    elif set(TAU_COLUMNS) <= set(header):
        mode, cols = "tau", TAU_COLUMNS
    else:
        have = set(header)
        miss_a, miss_t = [c for c in ACT_COLUMNS if c not in have], [c for c in TAU_COLUMNS if c not in have]
        raise ReplayError(f"{p}:{hline}: missing column(s) {', '.join(miss_a)} (actuator inputs) "
                          f"or {', '.join(miss_t)} (tau inputs)")
    if len(rows) < 2:
        raise ReplayError(f"{p}: needs at least two rows (each row holds until the next; the last row's t ends the run)")
    idx = [header.index("t")] + [header.index(c) for c in cols]
    data = np.array([[v[i] for i in idx] for _, v in rows])
    for k in range(1, len(rows)):
        if not data[k, 0] > data[k - 1, 0]:
            raise ReplayError(f"{p}:{rows[k][0]}: column 't': {data[k, 0]} does not increase (previous {data[k - 1, 0]})")
    return mode, cols, data


def _input_map(params: VehicleParams, acts: ActuatorSet) -> list[int]:
    """For each actuator of the set, the index into ACT_COLUMNS that drives it."""
    out = []
    for a in acts.actuators:
        if a.kind == "propeller":
            out.append(2)
        elif a.kind == "fin":
            ax = np.abs(a.lift_axis)
            out.append(0 if ax[1] >= ax[2] else 1)
        else:
            raise ReplayError(f"preset {params.name}: actuator {a.name!r} ({a.kind}) cannot be driven by "
                              f"{', '.join(ACT_COLUMNS)}; give tau_X..tau_N columns instead")
    return out


def _parse_nu0(nu0) -> np.ndarray:
    v = np.zeros(6) if nu0 is None else np.asarray(nu0, float)
    if v.shape != (6,) or not np.all(np.isfinite(v)):
        raise ReplayError(f"nu0 must be 6 finite numbers u,v,w,p,q,r, got {nu0!r}")
    return v


def replay(inputs_csv, preset, out_csv=None, nu0=None, dt=None, record_dt: float = 0.1,
           integrator: str = "rk4", actuator0=None) -> ReplayResult:
    """Replay INPUTS on ``preset``; ``actuator0`` (delta_r, delta_s, n_rpm) overrides the settled start
    (e.g. a propeller spun up from rest)."""
    params = preset if isinstance(preset, VehicleParams) else load_preset(preset)
    mode, cols, data = read_inputs(inputs_csv)
    h = 0.01 if dt is None else float(dt)
    if not (h > 0 and math.isfinite(h)):
        raise ReplayError(f"dt must be > 0, got {dt!r}")
    nu = _parse_nu0(nu0)
    t0 = data[0, 0]
    grid = np.rint((data[:, 0] - t0) / h).astype(int)  # switching steps
    every = max(1, int(round(record_dt / h)))
    if mode == "actuators":
        acts = ActuatorSet.from_params(params, "underactuated") if "underactuated" in params.actuators else None
        if acts is None:
            raise ReplayError(f"preset {params.name} has no 'underactuated' actuator set")
        imap = _input_map(params, acts)
        cmd_rows = [np.array([row[1 + j] for j in imap]) for row in data]
        a0 = cmd_rows[0]
        if actuator0 is not None:
            v = np.asarray(actuator0, float)
            if v.shape != (3,) or not np.all(np.isfinite(v)):
                raise ReplayError(f"actuator0 must be 3 finite numbers {','.join(ACT_COLUMNS)}, got {actuator0!r}")
            a0 = np.array([v[j] for j in imap])
        sim = Simulator(params, integrator, nu0=nu, t0=t0, actuators="underactuated", actuator0=a0)
        names = []
        for j, a in zip(imap, acts.actuators):
            nm = ACT_COLUMNS[j]
            names.append(nm if imap.count(j) == 1 else f"{nm}:{a.name}")
    else:
        sim = Simulator(params, integrator, nu0=nu, t0=t0)
        names = []
    out = []

    def record():
        out.append([sim.t] + list(sim._x))

    record()
    k = 0
    for i in range(len(data) - 1):
        n = int(grid[i + 1] - k)
        if mode == "actuators":
            sim.command = sim._check_command(cmd_rows[i])
            f = sim._deriv(tuple([0.0] * 6))
        else:
            f = sim._deriv(tuple(float(v) for v in data[i, 1:]))
        for _ in range(n):
            sim._advance(f, h, 1)
            k += 1
            sim.t = t0 + k * h
            if k % every == 0 or k == grid[-1]:
                record()
    res = ReplayResult(STATE_COLUMNS + names, np.array(out))
    if out_csv is not None:
        write_csv(res, out_csv, f"auvmission vehicle-sim replay of {Path(inputs_csv).name}: preset {params.name}, "
                                f"{integrator} dt = {h} s, nu0 = {','.join(repr(float(v)) for v in nu)}")
    return res


def write_csv(res: ReplayResult, path, comment: str = "") -> None:
    with open(path, "w", encoding="utf-8") as fh:
        if comment:
            fh.write(f"# {comment}\n")
        fh.write("# units: s, m, rad, m/s, rad/s; actuator states in their units (rad, rpm)\n")
        fh.write(",".join(res.columns) + "\n")
        for row in res.data:
            fh.write(",".join(f"{v:.9g}" for v in row) + "\n")


# -- manoeuvres ------------------------------------------------------------------------------
class _Plant:
    """Rudder / stern planes / propulsion of a preset, in actuator models or its column actuators."""

    def __init__(self, params: VehicleParams, dt: float):
        self.params, self.dt = params, dt
        acts = params.actuators.get("underactuated", ())
        self.models = bool(acts) and all(a.kind in ("fin", "propeller") for a in acts)
        if self.models:
            self.set = ActuatorSet(params, acts)
            self.imap = _input_map(params, self.set)
            fins = [a for a, j in zip(acts, self.imap) if j == 0]
            planes = [a for a, j in zip(acts, self.imap) if j == 1]
            props = [a for a, j in zip(acts, self.imap) if j == 2]
            if not (fins and planes and props):
                raise ReplayError(f"preset {params.name}: manoeuvres need a rudder, stern planes and a propeller")
            self.rudder_max = min(a.max for a in fins)
            self.plane_max = min(a.max for a in planes)
            self.prop = max(a.max for a in props)
            self.sim = Simulator(params, "rk4", actuators="underactuated")
        else:
            cols = {}
            for a in acts:
                c = np.asarray(getattr(a, "column", np.zeros(6)))
                for dof in (0, 4, 5):
                    if c[dof] and not np.any(np.delete(c, [dof, 1, 2])):
                        cols.setdefault(dof, a)
            if len(cols) < 3:
                raise ReplayError(f"preset {params.name}: manoeuvres need surge, pitch and yaw actuators")
            self.cols = cols
            self.rudder_max = cols[5].max / cols[5].column[5]
            self.plane_max = cols[4].max / cols[4].column[4]
            self.prop = None
            self.sim = Simulator(params, "rk4")

    def thrust_for_nominal(self) -> float:
        u = self.params.nominal_speed
        d = float(self.params.D_l[0, 0]) * u + float(self.params.d_quad[0]) * u * u
        return min(d, self.cols[0].max)

    def step(self, rudder: float, plane: float) -> None:
        if self.models:
            cmd = [(rudder, plane, self.prop)[j] for j in self.imap]
            self.sim.step_commands(cmd, self.dt)
        else:
            tau = np.zeros(6)
            tau[0] = self.thrust_for_nominal()
            tau[4], tau[5] = plane, rudder
            self.sim.step(tau, self.dt)


def _settle(pl: _Plant, seconds: float = 60.0) -> None:
    for _ in range(int(seconds / pl.dt)):
        pl.step(0.0, 0.0)
    x = pl.sim._x
    pl.sim._x = (0.0,) * 6 + x[6:]  # restart from the origin, heading north, at the steady speed
    pl.sim.t = 0.0


def manoeuvre(name: str, preset, dt: float = 0.02) -> dict:
    """Run a named manoeuvre; returns its figures (and the trajectory under 'trajectory')."""
    try:
        return _manoeuvre(name, preset, dt)
    except SimulationError as e:
        raise ReplayError(f"manoeuvre {name}: {e}") from None


def _manoeuvre(name: str, preset, dt: float) -> dict:
    if name not in MANOEUVRES:
        raise ReplayError(f"unknown manoeuvre {name!r}; choose one of {', '.join(MANOEUVRES)}")
    params = preset if isinstance(preset, VehicleParams) else load_preset(preset)
    pl = _Plant(params, dt)
    _settle(pl)
    sim = pl.sim
    U0 = float(np.linalg.norm(sim.nu[:3]))
    traj = [sim.state]
    fig: dict = {"manoeuvre": name, "preset": params.name, "approach_speed_m_s": U0}
    if name == "turning-circle":
        rud = (2.0 / 3.0 if pl.models else 0.1) * pl.rudder_max
        fig["rudder"] = rud
        psi_acc, last = 0.0, 0.0
        at90 = at180 = None
        acc = [0.0]
        while psi_acc < math.radians(720) and sim.t < 900:
            pl.step(rud, 0.0)
            st = sim.state
            psi_acc += abs(math.remainder(st[5] - last, 2 * math.pi))
            last = st[5]
            traj.append(st)
            acc.append(psi_acc)
            if at90 is None and psi_acc >= math.pi / 2:
                at90 = st
            if at180 is None and psi_acc >= math.pi:
                at180 = st
        tr = np.array(traj)
        if psi_acc < math.radians(720):
            raise ReplayError(f"preset {params.name}: the turn did not complete two circles within 900 s")
        fig["advance_m"] = float(at90[0])
        fig["transfer_m"] = float(abs(at90[1]))
        fig["tactical_diameter_m"] = float(abs(at180[1]))
        steady = tr[np.array(acc) >= 2 * math.pi]  # the second circle
        A = np.column_stack([2 * steady[:, 0], 2 * steady[:, 1], np.ones(len(steady))])
        (a, b, c), *_ = np.linalg.lstsq(A, steady[:, 0] ** 2 + steady[:, 1] ** 2, rcond=None)  # circle fit
        fig["steady_turning_diameter_m"] = float(2 * math.sqrt(c + a * a + b * b))
        fig["steady_speed_m_s"] = float(np.linalg.norm(steady[-1, 6:9]))
        fig["steady_yaw_rate_deg_s"] = float(math.degrees(steady[-1, 11]))
    elif name == "zig-zag":
        rud = min(math.radians(10.0), 2.0 / 3.0 * pl.rudder_max) if pl.models else 0.1 * pl.rudder_max
        sw = math.radians(10.0)
        fig["rudder"], fig["switch_heading_deg"] = rud, 10.0
        sign, psi_acc, last = 1.0, 0.0, 0.0
        switches, extremes, ext = [], [], 0.0
        while len(extremes) < 3 and sim.t < 600 and abs(psi_acc) < 4 * math.pi:
            pl.step(sign * rud, 0.0)
            st = sim.state
            psi_acc += math.remainder(st[5] - last, 2 * math.pi)
            last = st[5]
            traj.append(st)
            if sign * psi_acc >= sw:
                switches.append(sim.t)
                if len(switches) > 1:
                    extremes.append(ext)
                sign, ext = -sign, psi_acc
            if switches:
                ext = max(ext, psi_acc) if sign < 0 else min(ext, psi_acc)
        fig["initial_turning_time_s"] = switches[0] if switches else None
        for k, key in enumerate(("first_overshoot_deg", "second_overshoot_deg")):
            fig[key] = abs(math.degrees(extremes[k])) - 10.0 if len(extremes) > k else None
        if len(extremes) < 2:
            fig["note"] = ("the heading did not come back within two turns: the preset is directionally unstable at this "
                           "rudder (e.g. the full Munk moment without hull lift)")
        if len(switches) >= 3:
            fig["period_s"] = switches[2] - switches[0]
    else:
        plane = (1.0 / 3.0 if pl.models else 0.01) * pl.plane_max
        fig["stern_planes"] = plane
        for _ in range(int(30.0 / dt)):
            pl.step(0.0, plane)
            traj.append(sim.state)
        tr = np.array(traj)
        fig["steady_pitch_deg"] = float(math.degrees(tr[-1, 4]))
        fig["peak_pitch_deg"] = float(math.degrees(tr[np.argmax(np.abs(tr[:, 4])), 4]))
        fig["depth_change_30s_m"] = float(tr[-1, 2] - tr[0, 2])
        fig["steady_speed_m_s"] = float(np.linalg.norm(tr[-1, 6:9]))
    fig["trajectory"] = np.array(traj)
    return fig
