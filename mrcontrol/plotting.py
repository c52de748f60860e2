"""Plots in the thesis's style: error in mm, field gradient in mT/m, the actuator limit drawn.

All functions take a :class:`~mrcontrol.loop.SimulationResult` and return a matplotlib ``Figure``;
nothing is shown. Use :func:`save_figure` to write a PNG whole or not at all.
"""

import matplotlib.pyplot as plt
import numpy as np

from ._io import atomic_path
from .loop import signal
from .metrics import WALL_LIMIT, tracking_error

__all__ = ["plot_error_and_gradient", "plot_trajectory_and_gradient", "plot_run", "save_figure"]


def _gradient_axis(ax, result):
    t = result.response.time
    u = signal(result.response, "u_sat") * 1e3
    for i, name in enumerate(result.scenario.axes):
        ax.plot(t, u[i], lw=0.9, label=f"∇B {name}" if len(result.scenario.axes) > 1 else None)
    u_max = result.scenario.actuator.u_max
    if u_max is not None:
        for s in (1, -1):
            ax.axhline(s * u_max * 1e3, color="k", ls="--", lw=1.0,
                       label=f"limit ±{u_max * 1e3:g} mT/m" if s == 1 else None)
        ax.legend(loc="best", fontsize=8)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("field gradient (mT/m)")
    ax.grid(True, alpha=0.3)


def plot_error_and_gradient(result, title=None):
    """Left: position error e = p_d - p in mm (wall target ±0.7 mm dotted). Right: ∇B in mT/m."""
    fig, (ax_e, ax_u) = plt.subplots(1, 2, figsize=(11, 3.6), constrained_layout=True)
    t = result.response.time
    e = tracking_error(signal(result.response, "p_d"), signal(result.response, "p")) * 1e3
    ax_e.plot(t, e, lw=0.9, color="C0")
    lim = WALL_LIMIT * 1e3
    ax_e.axhline(lim, color="C3", ls=":", lw=0.9, label="wall target ±0.7 mm")
    if result.scenario.n_axes == 1:
        ax_e.axhline(-lim, color="C3", ls=":", lw=0.9)
    finite = e[np.isfinite(e)]
    if finite.size and np.max(np.abs(finite)) < 5 * lim:    # frame the wall target unless far off
        top = max(1.3 * lim, 1.08 * float(np.max(np.abs(finite))))
        ax_e.set_ylim(-top if result.scenario.n_axes == 1 else 0, top)
    ax_e.set_xlabel("time (s)")
    ax_e.set_ylabel("position error (mm)" if result.scenario.n_axes == 1 else "|position error| (mm)")
    ax_e.legend(loc="best", fontsize=8)
    ax_e.grid(True, alpha=0.3)
    _gradient_axis(ax_u, result)
    if title:
        fig.suptitle(title, fontsize=10)
    return fig


def plot_trajectory_and_gradient(result, title=None):
    """Left: desired (solid) and actual (dotted) position in mm. Right: ∇B in mT/m (Fig. 3-4 style)."""
    fig, (ax_p, ax_u) = plt.subplots(1, 2, figsize=(11, 3.6), constrained_layout=True)
    t = result.response.time
    p_d = signal(result.response, "p_d") * 1e3
    p = signal(result.response, "p") * 1e3
    for i, name in enumerate(result.scenario.axes):
        ax_p.plot(t, p_d[i], "k-", lw=1.0, label=f"desired {name}")
        ax_p.plot(t, p[i], ":", lw=1.6, color=f"C{i}", label=f"actual {name}")
    ax_p.set_xlabel("time (s)")
    ax_p.set_ylabel("position (mm)")
    ax_p.legend(loc="best", fontsize=8)
    ax_p.grid(True, alpha=0.3)
    _gradient_axis(ax_u, result)
    if title:
        fig.suptitle(title, fontsize=10)
    return fig


def plot_run(result, title=None, kind="error"):
    """``kind="error"`` → :func:`plot_error_and_gradient`; ``"trajectory"`` → the Fig. 3-4 style."""
    if kind == "trajectory":
        return plot_trajectory_and_gradient(result, title)
    return plot_error_and_gradient(result, title)


def save_figure(fig, path, dpi=120):
    """Save ``fig`` as PNG at ``path`` atomically (a temporary file, then a rename) and close it."""
    try:
        with atomic_path(path, suffix=".png") as tmp:
            fig.savefig(tmp, dpi=dpi, format="png")
    finally:
        plt.close(fig)
    return path
