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
