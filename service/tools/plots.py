"""Figures like the dissertation's (optional extra: ``pip install auvmission[plot]``)."""

from __future__ import annotations

import numpy as np

__all__ = ["have_matplotlib", "plot_path"]


def have_matplotlib() -> bool:
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        return False
    return True


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_path(filename, waypoints: np.ndarray, path_xyz: np.ndarray, title: str = "", track: np.ndarray | None = None):
    """XY and 3D view of way-points and the planned path (cf. figs. 2.5, 7.6, 7.10)."""
    plt = _plt()
    fig = plt.figure(figsize=(11, 5))
    ax = fig.add_subplot(1, 2, 1)
    ax.plot(path_xyz[:, 1], path_xyz[:, 0], "-", lw=1.2, label="path p_d")
    ax.plot(waypoints[:, 1], waypoints[:, 0], "o", ms=3, label="way-points")
    if track is not None:
        ax.plot(track[:, 1], track[:, 0], "--", lw=1, label="vehicle")
    ax.set_xlabel("y east (m)")
    ax.set_ylabel("x north (m)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    ax3 = fig.add_subplot(1, 2, 2, projection="3d")
    ax3.plot(path_xyz[:, 1], path_xyz[:, 0], -path_xyz[:, 2], lw=1.2)
    ax3.plot(waypoints[:, 1], waypoints[:, 0], -waypoints[:, 2], "o", ms=2)
    if track is not None:
        ax3.plot(track[:, 1], track[:, 0], -track[:, 2], "--", lw=1)
    ax3.set_xlabel("y (m)")
    ax3.set_ylabel("x (m)")
    ax3.set_zlabel("-depth (m)")
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(filename, dpi=110)
    plt.close(fig)


def plot_underactuated(out_dir, series: dict, title: str) -> list[str]:
    """Figures like 7.1-7.10: XY and 3D paths, velocities vs u0, inputs, errors."""
    from pathlib import Path

    plt = _plt()
    out = Path(out_dir)
    s = series
    t, eta, nu, tau = s["t"], s["eta"], s["nu"], s["tau"]
    files = []
    fig = plt.figure(figsize=(11, 5))
    ax = fig.add_subplot(1, 2, 1)
    ax.plot(s["p_d"][:, 1], s["p_d"][:, 0], lw=1.2, label="reference p_d")
    ax.plot(eta[:, 1], eta[:, 0], "--", lw=1, label="vehicle")
    ax.set_xlabel("y east (m)"), ax.set_ylabel("x north (m)"), ax.set_aspect("equal", adjustable="datalim")
    ax.legend(fontsize=8), ax.grid(alpha=0.3)
    ax3 = fig.add_subplot(1, 2, 2, projection="3d")
    ax3.plot(s["p_d"][:, 1], s["p_d"][:, 0], -s["p_d"][:, 2], lw=1.2)
    ax3.plot(eta[:, 1], eta[:, 0], -eta[:, 2], "--", lw=1)
    ax3.set_xlabel("y (m)"), ax3.set_ylabel("x (m)"), ax3.set_zlabel("-depth (m)")
    fig.suptitle(f"{title}: path (cf. figs. 7.1/7.5, 7.6/7.10)")
    files.append(_save(fig, out / "path.png", plt))

    fig, axs = plt.subplots(3, 1, figsize=(10, 7), sharex=True)
    axs[0].plot(t, nu[:, 0], label="u"), axs[0].plot(t, s["u0"], "--", label="u0 (reference)")
    axs[0].plot(t, s["u_d"], ":", label="u_d (virtual)"), axs[0].set_ylabel("m/s"), axs[0].legend(fontsize=8)
    axs[1].plot(t, nu[:, 1]), axs[1].set_ylabel("v (m/s)")
    axs[2].plot(t, nu[:, 2]), axs[2].set_ylabel("w (m/s)"), axs[2].set_xlabel("t (s)")
    fig.suptitle(f"{title}: velocities (cf. figs. 7.2/7.7)")
    files.append(_save(fig, out / "velocities.png", plt))

    fig, axs = plt.subplots(4, 1, figsize=(10, 8), sharex=True)
    for ax, i, nm in zip(axs, (0, 3, 4, 5), ("tau_u (N)", "tau_p (N m)", "tau_q (N m)", "tau_r (N m)")):
        ax.plot(t, tau[:, i], lw=0.8), ax.set_ylabel(nm), ax.grid(alpha=0.3)
    axs[-1].set_xlabel("t (s)")
    fig.suptitle(f"{title}: control inputs (cf. figs. 7.3/7.8)")
    files.append(_save(fig, out / "inputs.png", plt))

    fig, axs = plt.subplots(3, 1, figsize=(10, 7), sharex=True)
    axs[0].plot(t, s["d_e"], label="d_e"), axs[0].plot(t, s["path_error"], label="distance to path")
    axs[0].set_ylabel("m"), axs[0].legend(fontsize=8), axs[0].set_yscale("log")
    axs[1].plot(t, s["u_tilde"]), axs[1].set_ylabel("u~ (m/s)")
    for k, nm in enumerate(("phi", "gamma_1", "gamma_2")):
        axs[2].plot(t, s["eta_gamma"][:, k], label=nm)
    axs[2].set_ylabel("rad"), axs[2].legend(fontsize=8), axs[2].set_xlabel("t (s)")
    fig.suptitle(f"{title}: errors (cf. figs. 7.4/7.9)")
    files.append(_save(fig, out / "errors.png", plt))
    return files


def plot_fully_actuated(out_dir, series: dict, title: str) -> list[str]:
    """Figures like 9.2-9.7: tracking of eta_d and the six inputs."""
    from pathlib import Path

    plt = _plt()
    out = Path(out_dir)
    t, eta, eta_d, tau = series["t"], series["eta"], series["eta_d"], series["tau"]
    names = ["x (m)", "y (m)", "z (m)", "phi (rad)", "theta (rad)", "psi (rad)"]
    fig, axs = plt.subplots(6, 1, figsize=(10, 11), sharex=True)
    for i, ax in enumerate(axs):
        ax.plot(t, eta_d[:, i], lw=1.2, label="reference"), ax.plot(t, eta[:, i], "--", lw=1, label="vehicle")
        ax.set_ylabel(names[i])
    axs[0].legend(fontsize=8), axs[-1].set_xlabel("t (s)")
    fig.suptitle(f"{title}: tracking (cf. figs. 9.2/9.5)")
    files = [_save(fig, out / "tracking.png", plt)]
    fig, axs = plt.subplots(6, 1, figsize=(10, 11), sharex=True)
    for i, (ax, nm) in enumerate(zip(axs, ["X (N)", "Y (N)", "Z (N)", "K (N m)", "M (N m)", "N (N m)"])):
        ax.plot(t, tau[:, i], lw=0.8), ax.set_ylabel(nm)
    axs[-1].set_xlabel("t (s)")
    fig.suptitle(f"{title}: inputs (cf. figs. 9.3-9.4/9.6-9.7)")
    files.append(_save(fig, out / "inputs.png", plt))
    return files


def _save(fig, path, plt) -> str:
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return str(path)
