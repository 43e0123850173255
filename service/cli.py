"""``auvmission`` command line."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path as FsPath

import numpy as np

from . import logs

__all__ = ["main"]


def _home(text: str):
    from .mission.geodesy import Home

    try:
        lat, lon, *alt = (float(v) for v in text.split(","))
        return Home(lat, lon, alt[0] if alt else 0.0)
    except (ValueError, TypeError) as e:
        raise argparse.ArgumentTypeError(f"home must be LAT,LON[,ALT]: {e}") from None


def _window(text: str) -> int:
    try:
        w = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"window must be an integer, got {text!r}") from None
    if w < 4:
        raise argparse.ArgumentTypeError(f"window must be >= 4, got {w}")
    return w


def _positive(text: str) -> float:
    v = float(text)
    if not v > 0:
        raise argparse.ArgumentTypeError(f"must be > 0, got {text}")
    return v


def sample_path(path, step: float) -> tuple[np.ndarray, np.ndarray]:
    lo, hi = path.sigma_range
    sigma = np.append(np.arange(lo, hi, step), hi)
    return sigma, path.evaluate(sigma, 3)


def write_path_csv(filename, sigma: np.ndarray, d: np.ndarray) -> None:
    cols = ["sigma"] + [f"{p}{a}" for p in ("", "d", "dd", "ddd") for a in ("x", "y", "z")]
    data = np.column_stack([sigma, d[0], d[1], d[2], d[3]])
    np.savetxt(filename, data, delimiter=",", header=",".join(cols), comments="", fmt="%.10g")


def _plan_and_report(waypoints: np.ndarray, kind: str, window: int, out: FsPath, plot: FsPath | None,
                     step: float, title: str, global_sigma: bool = False):
    """Plan, write the sampled path as CSV (and a figure); returns the committed path."""
    from ..planner import StreamingPlanner

    planner = StreamingPlanner(kind, window, global_sigma=global_sigma)
    for q in waypoints:
        planner.push(q)
    planner.finish()
    sigma, d = sample_path(planner.path, step)
    write_path_csv(out, sigma, d)
    err = np.abs(planner.path.evaluate(np.arange(len(waypoints)) + planner.path.sigma_range[0])[0] - waypoints).max()
    logs.event("planned", kind=kind, window=window, waypoints=len(waypoints), segments=planner.path.n_segments,
               sigma_end=planner.path.sigma_range[1], max_waypoint_error_m=float(err), csv=str(out))
    if plot is not None:
        from .tools.plots import have_matplotlib, plot_path

        if not have_matplotlib():
            logs.event("plot_skipped", reason="matplotlib not installed (pip install 'auvmission[plot]')")
        else:
            plot_path(plot, waypoints, d[0], title)
            logs.event("plot_written", file=str(plot))
    return planner.path


def cmd_plan(args) -> int:
    from ..planner import PlannerError
    from .mission.files import MissionFileError, read_mission
    from .mission import MissionError

    if args.global_sigma and args.kind != "quintic":
        print("auvmission plan: error: --global-sigma is the printed absolute-sigma quintic: use it with "
              "--kind quintic", file=sys.stderr)
        return 2
    if args.plot is not None:
        fmt = FsPath(args.plot).suffix.lstrip(".").lower()
        try:
            from matplotlib.figure import Figure

            known = Figure().canvas.get_supported_filetypes()
        except ImportError:
            known = None  # no matplotlib: the figure is skipped with a message
        if known is not None and fmt not in known:
            print(f"auvmission plan: error: --plot {args.plot}: unknown figure format {fmt!r} "
                  f"(one of {', '.join(sorted(known))})", file=sys.stderr)
            return 2
    try:
        mission = read_mission(args.mission, args.home)
        wps = np.array([w.ned for w in mission.waypoints()], dtype=float)
        out = args.output or FsPath(FsPath(args.mission).stem + "-path.csv")
        for f in (out, args.plot):
            if f is not None:
                FsPath(f).parent.mkdir(parents=True, exist_ok=True)
        _plan_and_report(wps, args.kind, args.window, out, args.plot, args.step,
                         f"{args.mission} ({args.kind}, W={args.window})", args.global_sigma)
        return 0
    except (MissionFileError, MissionError, PlannerError, OSError) as e:
        print(f"auvmission plan: error: {e}", file=sys.stderr)
        return 2


def cmd_demo(args) -> int:
    from ..planner import table_7_1

    out = FsPath(args.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    wps = table_7_1()
    path = _plan_and_report(wps, "bspline", 7, out / "table-7.1-path.csv", out / "table-7.1-path.png", 0.02,
                            "Table 7.1 way-points, cubic B-spline window W=7")
    xyz = path.evaluate(np.linspace(0, 75, 20001), 0)[0]
    r = np.hypot(xyz[:, 0], xyz[:, 1])
    logs.event("demo_summary", radius_min_m=float(r.min()), radius_max_m=float(r.max()), out_dir=str(out))
    return 0


def cmd_sim(args) -> int:
    import json
    from dataclasses import replace

    from .tools.scenarios import SCENARIOS, monte_carlo, run, scenario

    names = list(SCENARIOS) + ["F-NOM", "F-GESO"]
    if args.list or not args.scenario:
        for n in names:
            desc = SCENARIOS[n].description if n in SCENARIOS else (
                "App. 9.1.1: fully actuated, vertical manoeuvre then the quintic path of Table 9.1" if n == "F-NOM"
                else "App. 9.1.2: F-NOM with surge/yaw disturbance from 300 s, run with and without the GESO")
            print(f"{n:20s} {desc}")
        return 0
    if args.scenario not in names:
        print(f"auvmission sim: error: unknown scenario {args.scenario!r}; choose one of {', '.join(names)}",
              file=sys.stderr)
        return 2
    out = FsPath(args.out_dir) / args.scenario
    out.mkdir(parents=True, exist_ok=True)
    from .tools.plots import have_matplotlib

    plot = args.plot and have_matplotlib()
    if args.scenario in ("F-NOM", "F-GESO"):
        return _sim_fully_actuated(args, out, plot)
    sc = scenario(args.scenario)
    if args.monte_carlo:
        res = monte_carlo(args.scenario, args.monte_carlo, args.t_end or 250.0, workers=args.workers)
        (out / "monte-carlo.json").write_text(json.dumps(res, indent=2) + "\n")
        for c, r in res["results"].items():
            logs.event("monte_carlo", controller=c, runs=r["runs"], faults=r["faults"],
                       path_error_mean=r["path_error_mean"]["mean"], path_error_max=r["path_error_max"]["max"],
                       d_e_max=r["d_e_max"]["max"])
        return 0
    if args.rate:
        from ..control.sampled import admissible_gains
        from ..vehicle_sim import load_preset

        gains, rep = admissible_gains(sc.gains, load_preset(sc.preset).lumped(), args.rate, sc.disturbance_bound)
        logs.event("rate_check", detail=rep.explain().replace("\n", " |"))
        sc = replace(sc, gains=gains, h_control=1.0 / args.rate, h_plant=min(sc.h_plant, 1.0 / args.rate),
                     integrator="rk4")
    if args.nav:  # navigation model + state estimator between plant and controller, bounded commands
        sc = replace(sc, nav=args.nav, nav_seed=args.nav_seed, saturate=True)

    def progress(t, d):
        logs.event("progress", scenario=sc.name, t_s=round(t, 1), sigma=round(d["sigma"], 3),
                   sigma_end=d["sigma_end"], d_e=d["d_e"])

    res = run(sc, t_end=args.t_end, progress=progress)
    paths = res.save(out)
    m = res.metrics
    logs.event("sim_done", scenario=sc.name, wall_s=m["wall_time_s"], t_end=m["t_end_s"],
               d_e_mean=m["d_e_after_transient"]["mean"], d_e_max=m["d_e_after_transient"]["max"],
               path_error_mean=m["path_error_after_transient"]["mean"], faults=m["n_faults"], **paths)
    if plot:
        from .tools.plots import plot_underactuated

        for f in plot_underactuated(out, res.series, sc.name):
            logs.event("plot_written", file=f)
    return 0 if m["n_faults"] == 0 else 1


def _sim_fully_actuated(args, out, plot) -> int:
    import json

    from .tools.fa_scenarios import run_fully_actuated

    variants = [(args.scenario, None)] if args.scenario == "F-NOM" else [("F-GESO", False), ("F-GESO", True)]
    metrics = {}
    for name, geso in variants:
        r = run_fully_actuated(name, geso, t_end=args.t_end or 650.0)
        key = name if geso is None else f"{name}-{'with' if geso else 'without'}-geso"
        metrics[key] = r.metrics
        sub = out / key
        sub.mkdir(parents=True, exist_ok=True)
        np.savez_compressed(sub / "series.npz", **r.series)
        logs.event("sim_done", scenario=key, rms_position_error_m=r.metrics["rms_position_error_m_after_300s"],
                   rms_attitude_error_rad=r.metrics["rms_attitude_error_rad_after_300s"],
                   wall_s=r.metrics["wall_time_s"])
        if plot:
            from .tools.plots import plot_fully_actuated

            for f in plot_fully_actuated(sub, r.series, key):
                logs.event("plot_written", file=f)
    (out / "metrics.json").write_text(json.dumps(metrics, indent=2) + "\n")
    return 0


def _service_config(args, sitl: bool):
    from .config import DEFAULTS, load_config

    import copy

    base = copy.deepcopy(DEFAULTS)
    if sitl:
        base["mavlink"]["listen"] = "127.0.0.1:14550"
    over = list(args.set or [])
    if args.listen:
        over.append({"mavlink": {"listen": args.listen}})
    if getattr(args, "speedup", None) is not None:
        over.append({"sitl": {"speedup": float(args.speedup)}})
    if args.tlog is not None:
        over.append({"mavlink": {"tlog": args.tlog}})
    if args.store is not None:
        over.append({"store": {"path": args.store}})
    if getattr(args, "disturbance", None):
        over.append({"sitl": {"disturbance": args.disturbance}})
    if getattr(args, "nav", None):
        over.append({"navigation": {"profile": args.nav}})
    if getattr(args, "backend", None):
        over.append({"zenoh": {"backend": args.backend}})
    if args.rate:
        over.append({"control": {"rate_hz": float(args.rate)}})
    return load_config(args.config, over, base)


def _backend(cfg: dict, params):
    """The vehicle the loop drives: in-process SITL, a vehicle's actuators over Zenoh, or the simulator process."""
    kind = cfg["zenoh"]["backend"]
    if kind == "zenoh":
        from .zenoh.actuator_backend import ZenohActuatorBackend

        return ZenohActuatorBackend(cfg["zenoh"])
    if kind == "zenoh-sim":
        from .zenoh.sim_process import ZenohSimBackend

        return ZenohSimBackend(cfg["zenoh"], start_timeout=10.0)
    from ..vehicle_sim.navigation import NavModel
    from .sitl import SitlBackend

    s, nv = cfg["sitl"], cfg["navigation"]
    nav = None if nv["profile"] == "ideal" else NavModel(nv["profile"], nv["seed"])
    return SitlBackend(params, s["integrator"], s["plant_step"], s["disturbance"], s["current"], s["start"], nav)


def cmd_serve(args, sitl: bool = False) -> int:
    import signal

    from ..vehicle_sim import ParameterError, load_preset
    from .app import GainError, Service
    from .config import ConfigError
    from .link import Signing, SigningError, UdpLink
    from .mission.store import MissionStore

    try:
        cfg = _service_config(args, sitl)
    except ConfigError as e:
        print(f"auvmission: configuration error: {e}", file=sys.stderr)
        return 2
    logs.setup(args.log_level or cfg["log"]["level"])
    s = cfg["sitl"]
    try:
        params = load_preset(cfg["vehicle"]["preset"])
        params.lumped()  # the controller's nominal model: a preset it cannot serve is refused here
    except (ParameterError, OSError, ValueError) as e:
        print(f"auvmission: refusing to start: vehicle.preset {cfg['vehicle']['preset']!r}: {e}", file=sys.stderr)
        return 2
    try:
        backend = _backend(cfg, params)
    except Exception as e:  # a Zenoh session that cannot open, a simulator that does not answer, ...
        print(f"auvmission: cannot start the {cfg['zenoh']['backend']} backend: {e}", file=sys.stderr)
        return 2
    try:
        m = cfg["mavlink"]
        if m["tlog"]:
            FsPath(m["tlog"]).parent.mkdir(parents=True, exist_ok=True)
        link = UdpLink(m["listen"], m["sysid"], m["compid"], m["tlog"] or None, signing=Signing.from_config(m),
                       tlog_max_bytes=int(m["tlog_max_mb"] * 1e6), tlog_keep=m["tlog_keep"])
    except (OSError, ValueError, SigningError) as e:
        backend.close()
        print(f"auvmission: cannot start: {e}", file=sys.stderr)
        return 2
    speedup = s["speedup"] if cfg["zenoh"]["backend"] != "zenoh" else 1.0  # a real vehicle runs in real time
    try:
        svc = Service(cfg, backend, link, MissionStore(cfg["store"]["path"] or None), realtime=speedup > 0,
                      speedup=speedup, params=params)
    except Exception as e:  # GainError (the reason is the report), or whatever else stops the start
        link.close()
        backend.close()
        what = "refusing to start" if isinstance(e, GainError) else f"cannot start ({type(e).__name__})"
        print(f"auvmission: {what}: {e}", file=sys.stderr)
        return 2

    def stop(signum, frame):
        logs.event("signal", signal=signal.Signals(signum).name)
        svc.running = False

    signal.signal(signal.SIGINT, stop)
    signal.signal(signal.SIGTERM, stop)
    demo = None
    if getattr(args, "demo", False):
        from .tools.demo import DemoClient

        demo = DemoClient(svc, f"{link.address[0]}:{link.address[1]}")
        demo.start()
    try:
        svc.run(max_sim_time=getattr(args, "max_time", None))
    finally:
        svc.shutdown()
    if demo is not None:
        demo.join(5.0)
        return 0 if demo.ok else 1
    return 0


def _nu0(text: str):
    try:
        v = [float(c) for c in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"nu0 must be u,v,w,p,q,r (6 numbers), got {text!r}") from None
    if len(v) != 6 or not all(np.isfinite(v)):
        raise argparse.ArgumentTypeError(f"nu0 must be 6 finite numbers u,v,w,p,q,r, got {text!r}")
    return v


def cmd_vehicle_sim(args) -> int:
    """Open-loop replay of an actuator/tau time series, or a standard manoeuvre (vehicle_sim.replay);
    with --zenoh the simulator as its own process behind Zenoh (service.zenoh.sim_process)."""
    if args.zenoh:
        from .zenoh.sim_process import run_from_args

        return run_from_args(args)
    from ..vehicle_sim import ParameterError
    from ..vehicle_sim.replay import ReplayError, manoeuvre, replay

    try:
        if args.replay:
            if not args.out:
                print("auvmission vehicle-sim: --replay needs --out TRAJ.csv", file=sys.stderr)
                return 2
            res = replay(args.replay, args.preset, args.out, nu0=args.nu0, dt=args.dt)
            print(f"{args.out}: {len(res.data)} rows, t = {res.data[0, 0]:g} .. {res.data[-1, 0]:g} s, "
                  f"columns {','.join(res.columns)}")
            return 0
        fig = manoeuvre(args.manoeuvre, args.preset, **({"dt": args.dt} if args.dt else {}))
    except (ReplayError, ParameterError) as e:
        print(f"auvmission vehicle-sim: {e}", file=sys.stderr)
        return 2
    fig.pop("trajectory")
    for k, v in fig.items():
        print(f"{k}: {v:.4g}" if isinstance(v, float) else f"{k}: {v}")
    return 0


def cmd_keygen(args) -> int:
    """Write a MAVLink 2 signing key (mode 0600) and print the passphrase ground stations take."""
    from .link import SigningError, keygen

    phrase = None
    if args.passphrase_stdin:
        phrase = sys.stdin.readline().rstrip("\r\n")
    try:
        phrase = keygen(args.out, phrase, force=args.force)
    except (SigningError, OSError) as e:
        print(f"auvmission keygen: {e}", file=sys.stderr)
        return 2
    print(phrase)
    print(f"{args.out}: 32-byte key = SHA-256 of the passphrase above (mode 0600). Ground station: MAVProxy "
          f"'signing key <passphrase>', QGroundControl MAVLink signing key field; the vehicle's config: "
          f"mavlink.signing_key = \"{args.out}\"", file=sys.stderr)
    return 0


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="auvmission",
        description="MAVLink mission-execution service for underactuated AUVs: on-line path planning "
        "(cubic B-spline / quintic sliding window) and robust adaptive path following.")
    ap.add_argument("--log-level", choices=["debug", "info", "warning", "error"], help="log level (default info)")
    sub = ap.add_subparsers(dest="command", required=True, metavar="COMMAND")

    p = sub.add_parser("plan", help="plan a mission file (QGC WPL 110, QGC .plan or CSV) into a sampled C2 path",
                       description="Plan a mission file into a sampled path: CSV columns sigma, x, y, z and their "
                       "first three sigma-derivatives (local NED metres).")
    p.add_argument("mission", help="QGC WPL 110 file, QGroundControl .plan, or CSV of x,y,z NED metres")
    p.add_argument("--kind", choices=["bspline", "quintic"], default="bspline", help="segment type (default bspline)")
    p.add_argument("--window", type=_window, default=4, help="way-points per planning window, >= 4 (default 4)")
    p.add_argument("--home", type=_home, help="origin LAT,LON[,ALT] for geodetic items (default: WPL item 0)")
    p.add_argument("--step", type=_positive, default=0.05, help="sigma sampling step of the output (default 0.05)")
    p.add_argument("-o", "--output", type=FsPath, help="output CSV (default MISSION-path.csv)")
    p.add_argument("--plot", type=FsPath, help="also save an XY/3D figure (needs the plot extra)")
    p.add_argument("--global-sigma", action="store_true",
                   help="quintic only: solve in absolute sigma as printed in the dissertation (ill-conditioned)")
    p.set_defaults(func=cmd_plan)

    m = sub.add_parser("sim", help="run a dissertation scenario (U-OFF, U-ON, F-NOM, F-GESO and variants)",
                       description="Run a closed-loop scenario; writes metrics.json, series.npz/csv and, with the "
                       "plot extra, figures like the dissertation's 7.1-7.10 / 9.2-9.7.")
    m.add_argument("scenario", nargs="?", help="scenario name (see --list)")
    m.add_argument("--list", action="store_true", help="list the scenarios")
    m.add_argument("--t-end", type=_positive, help="stop after this simulated time (s)")
    m.add_argument("--out-dir", default="runs", help="output directory (default runs/)")
    m.add_argument("--no-plot", dest="plot", action="store_false", help="skip the figures")
    m.add_argument("--rate", type=_positive,
                   help="run the controller at this rate (Hz) with zero-order hold and admissible gains")
    from ..vehicle_sim.navigation import profile_names

    m.add_argument("--nav", metavar="PROFILE", choices=profile_names(),
                   help="feed the controller a navigation model's output through the state estimator, tau saturated "
                   f"at the actuator limits (profiles: {', '.join(profile_names())})")
    m.add_argument("--nav-seed", type=int, default=0, help="seed of the navigation errors (default 0)")
    m.add_argument("--monte-carlo", type=int, metavar="SEEDS", help="random parameter-error batch, both controllers")
    m.add_argument("--workers", type=int, default=2, help="processes for --monte-carlo (default 2)")
    m.set_defaults(func=cmd_sim)

    def service_opts(sp, sitl):
        sp.add_argument("--config", help="service configuration TOML (see README, 'Configuration')")
        sp.add_argument("--set", action="append", metavar="SECTION.KEY=VALUE",
                        help="override one configuration value (TOML syntax), repeatable")
        sp.add_argument("--listen", help="UDP address the vehicle binds, HOST:PORT "
                        f"(default {'127.0.0.1' if sitl else '0.0.0.0'}:14550)")
        sp.add_argument("--rate", type=_positive, help="control rate in Hz (default 50; gains are made admissible)")
        sp.add_argument("--tlog", help="write a MAVLink telemetry log (.tlog) here")
        sp.add_argument("--store", help="file that persists the mission (default auvmission-mission.json)")
        sp.add_argument("--backend", choices=["sitl", "zenoh", "zenoh-sim"],
                        help="what the loop drives: the in-process simulator (sitl, default), a vehicle's actuator "
                             "interface over Zenoh (zenoh), or `auvmission vehicle-sim --zenoh --lockstep` as its own "
                             "process (zenoh-sim); sessions from [zenoh]")

    sv = sub.add_parser("serve", help="run the mission-execution service in real time",
                        description="Run the service: MAVLink over UDP, mission protocol, planner window, "
                        "controller at a fixed rate, driving the backend of [zenoh] backend / --backend: the "
                        "in-process SITL model, a vehicle's thruster interface over Zenoh, or the simulator process.")
    service_opts(sv, False)
    sv.set_defaults(func=lambda a: cmd_serve(a, sitl=False))

    st = sub.add_parser("sitl", help="run the service with the simulated vehicle (software in the loop)",
                        description="The service with the simulated 6-DOF vehicle. --demo uploads the chapter-7 "
                        "spiral mission (Table 7.1) through its own MAVLink client, arms, starts it and prints "
                        "progress until the mission is complete.")
    service_opts(st, True)
    st.add_argument("--speedup", type=float, help="simulated seconds per wall second; 0 = as fast as possible "
                    "(lockstep). Default 1, or 0 with --demo")
    st.add_argument("--demo", action="store_true", help="upload and run the built-in Table 7.1 mission")
    st.add_argument("--disturbance", choices=["none", "u-on"], help="SITL disturbances (u-on: section 7.1.2)")
    st.add_argument("--nav", metavar="PROFILE", choices=profile_names(),
                    help="simulated navigation system: " + ", ".join(profile_names()) + " (default ideal: the exact "
                         "state every tick); the service's state estimator runs between it and the law")
    st.add_argument("--max-time", type=_positive, help="stop after this much vehicle time (s; with --speedup 0 "
                    "it advances only while a mission runs)")
    st.set_defaults(func=lambda a: cmd_serve(a, sitl=True))

    d = sub.add_parser("demo", help="plan the chapter-7 spiral (Table 7.1) and write CSV and figure")
    d.add_argument("--out-dir", default="runs/demo", help="output directory (default runs/demo)")
    d.set_defaults(func=cmd_demo)

    vs = sub.add_parser("vehicle-sim", help="open-loop vehicle model: replay actuator or tau inputs, or a manoeuvre",
                        description="Replay INPUTS.csv (columns t,delta_r,delta_s,n_rpm in rad, rad, rpm, or "
                        "t,tau_X,...,tau_N; each row held until the next, actuators settled at the first row) "
                        "from the origin with velocity --nu0 and write t,x,y,z,phi,theta,psi,u,v,w,p,q,r and the "
                        "actuator states; or run a standard manoeuvre and print its figures.")
    g = vs.add_mutually_exclusive_group(required=True)
    g.add_argument("--replay", metavar="INPUTS.csv", help="commanded time series to replay")
    g.add_argument("--manoeuvre", choices=["turning-circle", "zig-zag", "stern-step"], help="standard manoeuvre")
    g.add_argument("--zenoh", action="store_true", help="run the simulator as its own process over Zenoh: "
                   "subscribes ctl/actuator_cmd, publishes ctl/nav_state and sim/clock ([vehicle], [sitl] and "
                   "[zenoh] of --config; --preset is not used)")
    vs.add_argument("--config", help="with --zenoh: the service TOML")
    vs.add_argument("--lockstep", action="store_true", help="with --zenoh: advance only on the command for the "
                    "current step (sim/clock handshake); default real time with a command watchdog")
    vs.add_argument("--nav", choices=profile_names(), help="with --zenoh: navigation profile (default zenoh.nav)")
    vs.add_argument("--max-steps", type=int, help="with --zenoh: stop after this many steps")
    vs.add_argument("--preset", default="torpedo-2.3m", help="vehicle preset name or TOML path (default torpedo-2.3m)")
    vs.add_argument("--out", metavar="TRAJ.csv", help="trajectory output (with --replay)")
    vs.add_argument("--nu0", type=_nu0, help="initial body velocity u,v,w,p,q,r (write --nu0=-1,0,... for a "
                    "leading minus; default rest)")
    vs.add_argument("--dt", type=_positive, help="RK4 step in s (default 0.01 replay, 0.02 manoeuvres)")
    vs.set_defaults(func=cmd_vehicle_sim)

    kg = sub.add_parser("keygen", help="write a MAVLink 2 signing key and print its passphrase for ground stations",
                        description="Write a 32-byte signing key (SHA-256 of a passphrase, as MAVProxy and "
                        "QGroundControl derive it) to --out with mode 0600, atomically, and print the passphrase. "
                        "Without --passphrase-stdin a random 43-character passphrase is made.")
    kg.add_argument("--out", required=True, metavar="FILE", help="key file to write (e.g. /etc/auvmission/signing.key)")
    kg.add_argument("--passphrase-stdin", action="store_true", help="derive the key from a passphrase read from "
                    "stdin (one line, ASCII, no spaces) instead of a random one")
    kg.add_argument("--force", action="store_true", help="replace an existing key file")
    kg.set_defaults(func=cmd_keygen)
    return ap


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    if getattr(args, "demo", False) and args.command == "sitl":
        if args.speedup is None:
            args.speedup = 0.0
        if args.store is None:
            args.store = "runs/demo/mission.json"
        if args.tlog is None:
            args.tlog = "runs/demo/demo.tlog"
    logs.setup(args.log_level or "info")
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
