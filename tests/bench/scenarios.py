"""Full-length scenarios: wall time and headline metrics.

    python tests/bench/scenarios.py [--out-dir runs/bench] [--seeds 50] [--mc-t-end 250]

Runs U-OFF (700 s), U-ON (to the last way-point, ~1300 s) and its variants,
F-NOM and F-GESO, then the Monte-Carlo batch over parameter errors for the
adaptive controller and the ILOS baseline; prints markdown tables and writes
every run's metrics and series under --out-dir.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from auvmission.service.tools.fa_scenarios import run_fully_actuated
from auvmission.service.tools.scenarios import SCENARIOS, monte_carlo, run


def fmt(x, nd=3):
    return "-" if x is None else f"{x:.{nd}f}"


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--out-dir", default="runs/bench")
    ap.add_argument("--seeds", type=int, default=50)
    ap.add_argument("--mc-t-end", type=float, default=250.0)
    ap.add_argument("--only", nargs="*")
    args = ap.parse_args()
    out = Path(args.out_dir)
    print("| scenario | sim time (s) | wall (s) | d_e after transient min / mean / max (m) | distance to path mean / max (m) "
          "| max abs u~ (m/s) | max norm eta_gamma (rad) | max abs v, w (m/s) | peak tau_u (N) | faults |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for name, sc in SCENARIOS.items():
        if args.only and name not in args.only:
            continue
        r = run(sc)
        r.save(out / name)
        m = r.metrics
        d, pe = m["d_e_after_transient"], m["path_error_after_transient"]
        print(f"| {name} | {m['t_end_s']:.0f} | {m['wall_time_s']:.0f} | {fmt(d['min'])} / {fmt(d['mean'])} / {fmt(d['max'])} "
              f"| {fmt(pe['mean'])} / {fmt(pe['max'])} | {fmt(m['u_tilde_abs_max'], 4)} | {fmt(m['eta_gamma_norm_max'], 4)} "
              f"| {fmt(m['v_abs_max'])}, {fmt(m['w_abs_max'])} | {m['tau_peak']['tau_u']:.1f} | {m['n_faults']} |", flush=True)
    print()
    print("| scenario | GESO | RMS position error after 300 s (m) | RMS attitude error (rad) | RMS tau (X, Y, Z, K, M, N) | wall (s) |")
    print("|---|---|---|---|---|---|")
    for name, geso in (("F-NOM", False), ("F-GESO", False), ("F-GESO", True)):
        r = run_fully_actuated(name, geso)
        m = r.metrics
        print(f"| {name} | {'yes' if geso else 'no'} | {m['rms_position_error_m_after_300s']:.3g} | "
              f"{m['rms_attitude_error_rad_after_300s']:.3g} | {', '.join(f'{v:.2f}' for v in m['tau_rms_after_300s'])} "
              f"| {m['wall_time_s']:.1f} |", flush=True)
    if args.seeds:
        print()
        for name in ("U-ON", "U-ON-CURRENT"):
            res = monte_carlo(name, args.seeds, args.mc_t_end)
            (out / f"monte-carlo-{name}.json").parent.mkdir(parents=True, exist_ok=True)
            (out / f"monte-carlo-{name}.json").write_text(json.dumps(res, indent=2))
            print(f"Monte Carlo {name}: {args.seeds} seeds, +-30 % parameter error, {args.mc_t_end:.0f} s")
            print()
            print("| controller | runs with faults | distance to path: mean of means / worst max (m) | d_e max: mean / worst (m) |")
            print("|---|---|---|---|")
            for c, rr in res["results"].items():
                print(f"| {c} | {rr['faults']} / {rr['runs']} | {fmt(rr['path_error_mean']['mean'])} / {fmt(rr['path_error_max']['max'])} "
                      f"| {fmt(rr['d_e_max']['mean'])} / {fmt(rr['d_e_max']['max'])} |", flush=True)
            print()


if __name__ == "__main__":
    main()
