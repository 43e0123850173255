"""Fast evaluator of the model (3.49), generated from the parameters.

The equations are those of ``model.py`` (same symbols, same order); the
constant matrices M_RB, M_A, D_l, M^-1 and the restoring constants are folded
in and their zero entries dropped, so the symmetric torpedo of Remarks
3.2.1-3.2.5 gets the closed form automatically while a preset with CG offset
or full added mass keeps every term. The optional terms (Munk option, damping
decay, hull lift/drag, cross-flow strips) are emitted only when the preset has
them, so a preset without them gets exactly the code it had before. M^-1 is computed once from a Cholesky
factorisation of the constant M (an explicit precomputed solve).

The generated function works on Python floats (math.cos) for the single-
vehicle step, where small-array numpy overhead would dominate, and on numpy
arrays (np.cos) for the batch path: one source, two namespaces.
"""

from __future__ import annotations

import math

import numpy as np
import scipy.linalg

from .model import MUNK_ENTRY
from .params import MUNK_ZEROED, VehicleParams

__all__ = ["make_rhs", "rhs_source"]

STATE = ["x", "y", "z", "phi", "th", "psi", "u", "v", "w", "p", "q", "r"]
FORCE = ["X", "Y", "Z", "K", "M", "N"]


def _term(c: float, expr: str) -> str | None:
    if c == 0:
        return None
    if c == 1:
        return f"+ {expr}"
    if c == -1:
        return f"- {expr}"
    return f"+ {c!r} * {expr}" if c > 0 else f"- {-c!r} * {expr}"


def _sum(terms) -> str:
    t = [s for s in terms if s]
    if not t:
        return "0.0"
    out = " ".join(t)
    return out[2:] if out.startswith("+ ") else "-" + out[2:]


def _lin(row, names) -> str:
    return _sum(_term(float(c), n) for c, n in zip(row, names))


def rhs_source(params: VehicleParams, with_current: bool) -> str:
    M_RB, M_A, D_l, dq = params.M_RB, params.M_A, params.D_l, params.d_quad
    Minv = scipy.linalg.cho_solve(scipy.linalg.cho_factor(params.M), np.eye(6))
    Minv[np.abs(Minv) < 1e-15 * np.abs(Minv).max()] = 0.0
    W, B = params.W, params.B
    xg, yg, zg = (params.r_g * W - params.r_b * B).tolist()
    vel = ["u", "v", "w", "p", "q", "r"]
    rel = ["ur", "vr", "wr", "p", "q", "r"] if with_current else vel
    L = [f"def rhs({', '.join(STATE)}, {', '.join(FORCE)}{', vcn, vce, vcd' if with_current else ''}):",
         "    cf = cos(phi); sf = sin(phi); ct = cos(th); st = sin(th); cp = cos(psi); sp = sin(psi)",
         "    j11 = cp * ct; j12 = sf * st * cp - sp * cf; j13 = sp * sf + st * cp * cf",
         "    j21 = sp * ct; j22 = cp * cf + sf * st * sp; j23 = st * sp * cf - cp * sf",
         "    j31 = -st; j32 = sf * ct; j33 = cf * ct",
         "    a = (sf * q + cf * r) / ct"]
    if with_current:
        L += ["    uc = j11 * vcn + j21 * vce + j31 * vcd",
              "    vc = j12 * vcn + j22 * vce + j32 * vcd",
              "    wc = j13 * vcn + j23 * vce + j33 * vcd",
              "    ur = u - uc; vr = v - vc; wr = w - wc",
              "    c0 = r * vc - q * wc; c1 = p * wc - r * uc; c2 = q * uc - p * vc"]  # nu_c_dot = -w x nu_c
    for i in range(6):
        L.append(f"    P{i} = {_lin(M_RB[i], vel)}")
    for i in range(6):
        L.append(f"    A{i} = {_lin(M_A[i], rel)}")
    ur, vr, wr = rel[:3]
    cor = [  # C_RB(nu) nu + C_A(nu_r) nu_r, Kirchhoff form
        "q * P2 - r * P1 + q * A2 - r * A1",
        "r * P0 - p * P2 + r * A0 - p * A2",
        "p * P1 - q * P0 + p * A1 - q * A0",
        f"v * P2 - w * P1 + q * P5 - r * P4 + {vr} * A2 - {wr} * A1 + q * A5 - r * A4",
        f"w * P0 - u * P2 + r * P3 - p * P5 + {wr} * A0 - {ur} * A2 + r * A3 - p * A5",
        f"u * P1 - v * P0 + p * P4 - q * P3 + {ur} * A1 - {vr} * A0 + p * A4 - q * A3",
    ]
    g = [  # restoring (3.41)
        _sum([_term(W - B, "st")]),
        _sum([_term(-(W - B), "ct * sf")]),
        _sum([_term(-(W - B), "ct * cf")]),
        _sum([_term(-yg, "ct * cf"), _term(zg, "ct * sf")]),
        _sum([_term(zg, "st"), _term(xg, "ct * cf")]),
        _sum([_term(-xg, "ct * sf"), _term(-yg, "st")]),
    ]
    decay = params.damping_decay
    add = [[] for _ in range(6)]  # optional terms of the general model
    if np.any(decay) or params.hull is not None:
        L.append(f"    U2 = {ur} * {ur} + {vr} * {vr} + {wr} * {wr}")
    if np.any(decay):
        L.append("    U = sqrt(U2)")
    for i, j in MUNK_ZEROED[params.munk]:
        sign, k = MUNK_ENTRY[(i, j)]
        add[i].append(f"{'+' if sign > 0 else '-'} A{k} * {rel[j]}")
    h = params.hull
    if h is not None:
        L += [f"    al = atan2({wr}, {ur}); ca = cos(al); sa = sin(al)",
              f"    qS = {0.5 * params.rho * h.area!r} * U2",
              f"    CL = {h.cl_alpha!r} * al",
              f"    hd = qS * ({h.cd0!r} + {1.0 / (math.pi * h.oswald * h.aspect_ratio)!r} * CL * CL); hl = qS * CL"]
        add[0].append("+ (sa * hl - ca * hd)")
        add[2].append("- (sa * hd + ca * hl)")
    cf = params.cross_flow
    if cf is not None:
        dx = cf.length / cf.strips
        for plane, (vel, rate, sgn, width, fi, mi) in (("horizontal", (vr, "r", "+", cf.draft, 1, 5)),
                                                        ("vertical", (wr, "q", "-", cf.beam, 2, 4))):
            if plane not in cf.planes:
                continue
            c = -0.5 * params.rho * width * cf.cd_2d * dx
            tag = "h" if plane == "horizontal" else "v"
            names = []
            for k, x in enumerate(cf.stations.tolist()):
                sx = f"{vel}" if x == 0 else f"{vel} {sgn} {x!r} * {rate}" if x > 0 else f"{vel} {'-' if sgn == '+' else '+'} {-x!r} * {rate}"
                L.append(f"    s{tag}{k} = {sx}; a{tag}{k} = abs(s{tag}{k}) * s{tag}{k}")
                names.append((x, f"a{tag}{k}"))
            L.append(f"    cf{tag}F = {c!r} * ({' + '.join(n for _, n in names)})")
            msum = " + ".join(f"{x!r} * {n}" if x > 0 else f"{x!r} * {n}" for x, n in names if x != 0).replace("+ -", "- ")
            L.append(f"    cf{tag}M = {c if plane == 'horizontal' else -c!r} * ({msum})")
            add[fi].append(f"+ cf{tag}F")
            add[mi].append(f"+ cf{tag}M")
    for i in range(6):
        lin = _sum([_term(float(c), n) for c, n in zip(D_l[i], rel)])
        quad = _term(float(dq[i]), f"abs({rel[i]}) * {rel[i]}")
        if decay[i]:
            damp = _sum([f"+ ({lin}) * exp({-float(decay[i])!r} * U)", quad])
        else:
            damp = _sum([_term(float(c), n) for c, n in zip(D_l[i], rel)] + [quad])
        extra = f" + ({_lin(M_A[i, :3], ['c0', 'c1', 'c2'])})" if with_current else ""
        more = (" " + " ".join(add[i])) if add[i] else ""
        L.append(f"    F{i} = {FORCE[i]} - ({cor[i]}) - ({damp}) - ({g[i]}){extra}{more}")
    L += ["    return (j11 * u + j12 * v + j13 * w, j21 * u + j22 * v + j23 * w, j31 * u + j32 * v + j33 * w,",
          "            p + a * st, cf * q - sf * r, a,"]
    acc = [_lin(Minv[i], [f"F{k}" for k in range(6)]) for i in range(6)]
    L.append("            " + ", ".join(acc) + ")")
    return "\n".join(L) + "\n"


def make_rhs(params: VehicleParams, with_current: bool = False, batch: bool = False):
    """Compile the state derivative f(*state12, *force6[, *current_ned3]) -> 12-tuple."""
    ns = ({"cos": np.cos, "sin": np.sin, "sqrt": np.sqrt, "exp": np.exp, "atan2": np.arctan2} if batch else
          {"cos": math.cos, "sin": math.sin, "sqrt": math.sqrt, "exp": math.exp, "atan2": math.atan2})
    src = rhs_source(params, with_current)
    exec(compile(src, f"<vehicle_sim.kernel {params.name}>", "exec"), ns)
    fn = ns["rhs"]
    fn.source = src
    return fn


def make_batch_rhs(params: VehicleParams, with_current: bool = False):
    """State derivative of N vehicles on stacked arrays: f(X (12, N), tau (6, N)[, v_c NED (3,)]) -> (12, N).

    The same equations as ``model.py`` with the constant matrices applied by
    matrix products (M_RB nu, M_A nu_r, D_l nu_r, M^-1 F), so a step costs a few
    dozen numpy operations whatever the vehicle (the batch path's cost is the
    number of operations, not their size). Optional terms use ``model``'s
    functions.
    """
    from . import model

    M_RB, M_A, D_l = params.M_RB, params.M_A, params.D_l
    Mtot = params.M
    Minv = scipy.linalg.cho_solve(scipy.linalg.cho_factor(params.M), np.eye(6))
    dq = params.d_quad[:, None]
    quad = bool(np.any(params.d_quad))
    decay = params.damping_decay[:, None]
    W, B = params.W, params.B
    xg, yg, zg = (params.r_g * W - params.r_b * B).tolist()
    WB = W - B
    optional = params.munk != "full" or params.hull is not None or params.cross_flow is not None

    def f(X, tau, vc=None):
        phi, th, psi = X[3], X[4], X[5]
        c = np.cos(X[3:6])
        s = np.sin(X[3:6])
        cf, ct, cp = c
        sf, st, sp = s
        u, v, w, p, q, r = X[6:12]
        out = np.empty_like(X)
        sfst, cfst = sf * st, cf * st
        j11 = cp * ct; j12 = sfst * cp - sp * cf; j13 = sp * sf + cfst * cp
        j21 = sp * ct; j22 = cp * cf + sfst * sp; j23 = cfst * sp - cp * sf
        j32 = sf * ct; j33 = cf * ct
        out[0] = j11 * u + j12 * v + j13 * w
        out[1] = j21 * u + j22 * v + j23 * w
        out[2] = j32 * v + j33 * w - st * u
        a = (sf * q + cf * r) / ct
        out[3] = p + a * st
        out[4] = cf * q - sf * r
        out[5] = a
        nu = X[6:12]
        if with_current:
            vn, ve, vd = vc
            uc = j11 * vn + j21 * ve - st * vd
            vcb = j12 * vn + j22 * ve + j32 * vd
            wc = j13 * vn + j23 * ve + j33 * vd
            nu_r = nu.copy()
            nu_r[0] -= uc; nu_r[1] -= vcb; nu_r[2] -= wc
            Pm, Am = M_RB @ nu, M_A @ nu_r
            ur, vr, wr = nu_r[0], nu_r[1], nu_r[2]
            C = np.empty_like(nu)  # C_RB(nu) nu + C_A(nu_r) nu_r (Kirchhoff form)
            C[0] = q * (Pm[2] + Am[2]) - r * (Pm[1] + Am[1])
            C[1] = r * (Pm[0] + Am[0]) - p * (Pm[2] + Am[2])
            C[2] = p * (Pm[1] + Am[1]) - q * (Pm[0] + Am[0])
            C[3] = v * Pm[2] - w * Pm[1] + vr * Am[2] - wr * Am[1] + q * (Pm[5] + Am[5]) - r * (Pm[4] + Am[4])
            C[4] = w * Pm[0] - u * Pm[2] + wr * Am[0] - ur * Am[2] + r * (Pm[3] + Am[3]) - p * (Pm[5] + Am[5])
            C[5] = u * Pm[1] - v * Pm[0] + ur * Am[1] - vr * Am[0] + p * (Pm[4] + Am[4]) - q * (Pm[3] + Am[3])
            ncd = np.zeros_like(nu)  # nu_c_dot = (-w x nu_c, 0)
            ncd[0] = r * vcb - q * wc; ncd[1] = p * wc - r * uc; ncd[2] = q * uc - p * vcb
            F = tau - C + M_A @ ncd
        else:
            nu_r = nu
            T = Mtot @ nu  # C_RB and C_A share nu: the Kirchhoff form with M = M_RB + M_A
            C = np.empty_like(nu)
            C[0] = q * T[2] - r * T[1]
            C[1] = r * T[0] - p * T[2]
            C[2] = p * T[1] - q * T[0]
            C[3] = v * T[2] - w * T[1] + q * T[5] - r * T[4]
            C[4] = w * T[0] - u * T[2] + r * T[3] - p * T[5]
            C[5] = u * T[1] - v * T[0] + p * T[4] - q * T[3]
            F = tau - C
        lin = D_l @ nu_r
        if decay.any():
            lin = lin * np.exp(-decay * np.sqrt((nu_r[:3] ** 2).sum(0)))
        F -= lin
        if quad:
            F -= dq * np.abs(nu_r) * nu_r
        ctsf, ctcf = ct * sf, j33
        if WB:
            F[0] -= WB * st; F[1] += WB * ctsf; F[2] += WB * ctcf
        if yg or zg:
            F[3] -= -yg * ctcf + zg * ctsf
        F[4] -= zg * st + xg * ctcf if xg else zg * st
        if xg or yg:
            F[5] -= -xg * ctsf - yg * st
        if optional:
            nr = nu_r.T
            F += (model.munk_removed(params, nr) + model.hull_lift_drag(params, nr) + model.cross_flow(params, nr)).T
        out[6:12] = Minv @ F
        return out

    return f
