"""Control-step cost per controller (median / p95 over a closed-loop run).

    python tests/bench/control.py

Each controller runs in a closed loop (U-OFF for the underactuated ones, the
Table 9.1 reference for the fully actuated ones); only its step call is timed.
Target for the backstepping law: under 0.1 ms median (a straightforward version
with complex-step derivatives takes about 0.12 ms on this class of machine).
"""

from __future__ import annotations

import math
import time

import numpy as np

from auvmission.control import BacksteppingController, SpiralPath, UnderactuatedGains
from auvmission.control.ilos import ILOSController
from auvmission.service.tools.fa_scenarios import VehicleModel, reference_9_1
from auvmission.control.fully_actuated import GESO, ComputedTorquePD
from auvmission.vehicle_sim import Simulator, load_preset
from auvmission.vehicle_sim.environment import u_off_disturbance


def closed_loop_times(ctrl, steps=20000, h=1e-3):
    p = load_preset()
    sim = Simulator(p, "bs3", disturbance=u_off_disturbance(), eta0=[-50, -2, 0, 0, 0, math.pi / 2])
    st = ctrl.initial_state(0.0, 0.2, 1)
    ref = SpiralPath()
    out = np.empty(steps)
    t = 0.0
    for k in range(steps):
        x = sim._x
        t0 = time.perf_counter_ns()
        tau, st, _ = ctrl.step(t, x[:6], x[6:], st, ref, h)
        out[k] = time.perf_counter_ns() - t0
        sim.step(tau, h)
        t += h
    return out[100:] / 1e3


def fa_times(geso: bool, steps=3000):
    p = load_preset()
    T = 0.1
    _, eta_d, _ = reference_9_1(T, t_end=steps * T + 1)
    sim = Simulator(p, "euler")
    c = ComputedTorquePD(VehicleModel(p), T, geso=GESO(T) if geso else None)
    out = np.empty(steps)
    for k in range(steps):
        eta, nu = sim.eta, sim.nu
        t0 = time.perf_counter_ns()
        tau = c.step(eta, nu, eta_d[k], eta_d[k + 1], eta_d[k + 2])
        out[k] = time.perf_counter_ns() - t0
        sim.step(tau, T)
    return out / 1e3


def main() -> None:
    L = load_preset().lumped()
    rows = []
    rows.append(("backstepping (5.6), closed-form partials", closed_loop_times(BacksteppingController(UnderactuatedGains.u_off(), L))))
    rows.append(("ILOS + PID baseline", closed_loop_times(ILOSController.for_vehicle(L, UnderactuatedGains.u_off().speed))))
    rows.append(("computed-torque PD (4.18)-(4.19)", fa_times(False)))
    rows.append(("computed-torque PD + GESO (4.29)", fa_times(True)))
    print("| controller | step median (us) | step p95 (us) |")
    print("|---|---|---|")
    for name, t in rows:
        print(f"| {name} | {np.median(t):.1f} | {np.percentile(t, 95):.1f} |")


if __name__ == "__main__":
    main()
