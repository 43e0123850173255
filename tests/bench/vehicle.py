"""Vehicle simulator benchmark.

    python tests/bench/vehicle.py

Steps per second for each integrator at dt = 0.02 s and 0.01 s through the
single-step API (`Simulator.step`) and the constant-input run path
(`Simulator.run`), the real-time factor (simulated s per wall s), and the
batch path (`BatchSimulator`, vehicle-steps/s at N = 1000). The peer, measured
in the same run, is the readable numpy matrix form (`vehicle_sim.model`)
driven by the same RK4: what a straightforward implementation costs.
Then the actuator-model step cost (remus100 with propeller and fin models and
their lags integrated with the body, and the surrogate with its column
actuators as states) against the tau-level step, and the fidelity figures:
the max errors of remus100 against each of Fossen's reference runs
(tests/test_fidelity.py). Medians of 5 repeats.
"""

from __future__ import annotations

import statistics
import time

import numpy as np

from auvmission.vehicle_sim import BatchSimulator, Simulator, load_preset
from auvmission.vehicle_sim import model
from auvmission.vehicle_sim.integrators import rk4

TAU = [40.0, 0.0, 0.0, 0.2, -1.0, 2.0]


def rate(fn, n, repeats=5):
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn(n)
        out.append(n / (time.perf_counter() - t0))
    return statistics.median(out)


def main() -> None:
    p = load_preset()
    rows = []
    for name in ("euler", "bs3", "rk4"):
        for dt in (0.02, 0.01):
            sim = Simulator(p, name, nu0=[1, 0, 0, 0, 0, 0])

            def single(n, sim=sim, dt=dt):
                for _ in range(n):
                    sim.step(TAU, dt)

            def run(n, sim=sim, dt=dt):
                sim.run(TAU, dt, n)

            s1, s2 = rate(single, 5000), rate(run, 20000)
            rows.append((name, dt, s1, s2, s2 * dt))
    print("| integrator | dt (s) | step() steps/s | run() steps/s | real-time factor (run) |")
    print("|---|---|---|---|---|")
    for r in rows:
        print(f"| {r[0]} | {r[1]} | {r[2]:,.0f} | {r[3]:,.0f} | {r[4]:,.0f}x |")

    x = np.array([0, 0, 5, 0, 0, 0, 1, 0, 0, 0, 0, 0], float)
    tau = np.array(TAU)

    def peer(n):
        y = tuple(x)
        f = lambda t, s: tuple(model.state_dot(p, np.array(s), tau))  # noqa: E731
        for _ in range(n):
            y = rk4(f, 0.0, y, 0.02)

    ours = [r for r in rows if r[0] == "rk4" and r[1] == 0.02][0][3]
    ref = rate(peer, 500)
    print()
    print("| RK4, dt = 0.02 s | steps/s | us per model evaluation |")
    print("|---|---|---|")
    print(f"| generated kernel (run) | {ours:,.0f} | {1e6 / ours / 4:.1f} |")
    print(f"| numpy matrix form (peer) | {ref:,.0f} | {1e6 / ref / 4:.1f} |")
    print(f"| ratio | {ours / ref:.1f}x | |")

    print()
    print("| batch N | integrator | vehicle-steps/s |")
    print("|---|---|---|")
    for n in (1, 100, 1000, 10000):
        b = BatchSimulator(p, n, "rk4", x0=x)

        def batch(k, b=b):
            for _ in range(k):
                b.step(TAU, 0.02)

        steps = max(5, 20000 // n)
        print(f"| {n:,} | rk4 | {rate(batch, steps) * n:,.0f} |")


def actuator_table() -> None:
    print()
    print("| RK4, dt = 0.01 s | run() steps/s | us per step |")
    print("|---|---|---|")
    cases = [("torpedo-2.3m, tau level", load_preset(), None, None),
             ("remus100, tau level", load_preset("remus100"), None, None),
             ("remus100, actuator models + lags", load_preset("remus100"), "underactuated", [0.1, -0.05, 1200.0])]
    for label, p, acts, cmd in cases:
        sim = Simulator(p, "rk4", nu0=[1.5, 0, 0, 0, 0, 0], actuators=acts,
                        actuator0=None if acts is None else [0, 0, 1200.0])

        def go(n, sim=sim, cmd=cmd):
            if cmd is None:
                sim.run([20.0, 0, 0, 0, 0.1, 0.1], 0.01, n)
            else:
                sim.run_commands(cmd, 0.01, n)
            sim.reset(nu0=[1.5, 0, 0, 0, 0, 0], actuator0=None if cmd is None else [0, 0, 1200.0])

        r = rate(go, 5000)
        print(f"| {label} | {r:,.0f} | {1e6 / r:.1f} |")


def fidelity_table() -> None:
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    try:
        from test_fidelity import CASES, REF, fidelity
    except ImportError as e:  # pragma: no cover
        print(f"(fidelity table skipped: {e})")
        return
    if not REF.exists():
        print(f"(fidelity table skipped: no {REF})")
        return
    print()
    print("| reference run (Fossen, remus100) | distance (m) | position error (% of distance) | heading (deg) "
          "| roll/pitch (deg) | speed (% of peak) | u,v,w (% of peak speed) | actuators (% of range) |")
    print("|---|---|---|---|---|---|---|---|")
    for name in CASES:
        e = fidelity(name)
        print(f"| {name} | {e['distance_m']:.1f} | {e['position_pct']:.3f} | {e['heading_deg']:.3f} | "
              f"{e['roll_pitch_deg']:.3f} | {e['speed_pct']:.3f} | {e['uvw_pct']:.3f} | {e['actuator_pct']:.3f} |")


if __name__ == "__main__":
    main()
    actuator_table()
    fidelity_table()
