"""The figures of ``mrcontrol analyze``: the desired dynamics beside the sampled loop's poles, the Ḡ limit
against the flow speed with |S|, |T|, |L|, the Bode plot of every break, and the noise paths."""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

import control
import numpy as np

from .._format import num
from ..presets import THESIS_GBARS
from .analysis_text import break_name

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = ["analysis_figures"]


def analysis_figures(result: Mapping[str, Any]) -> dict[str, Figure]:
    """The figures of an analysis, by file name (without ``.png``).

    Parameters
    ----------
    result : dict
        A result of :func:`~mrcontrol.studies.analysis_report.analyze` (with its ``"_systems"``).

    Returns
    -------
    dict
        ``desired_dynamics``, ``stability``, ``bode``, ``noise_paths`` → ``matplotlib.figure.Figure``.
    """
    return {"desired_dynamics": _plot_desired(result), "stability": _plot_stability(result),
            "bode": _plot_bode(result), "noise_paths": _plot_noise(result)}


def _plot_desired(result):
    """The desired step response, the sampled loop's poles (all, on a symlog real axis) and a zoom on the
    dominant ones beside the desired double pole."""
    import matplotlib.pyplot as plt
    fig, (ax1, ax2, ax3) = plt.subplots(1, 3, figsize=(16, 4.4), constrained_layout=True)
    tf = result["_systems"]["desired"]
    Kp = float(np.real(np.prod(-np.array(control.poles(tf)))))
    t = np.linspace(0, max(1.2, 2.0 * result["settling_time_2pct"]), 600)
    resp = control.step_response(Kp * tf, t)
    ax1.plot(resp.time, np.squeeze(resp.outputs), label="K_p/(s² + K_d s + K_p)")
    ax1.axhline(0.98, color="k", ls=":", lw=0.8, label="98 % of the final value")
    ax1.axvline(result["settling_time_2pct"], color="C3", ls="--", lw=0.8,
                label=f"2 % settling time {num(result['settling_time_2pct'], ' s')}")
    ax1.set(xlabel="time (s)", ylabel="step response (normalised)", title="desired error dynamics (eq. 2-9)")
    ax1.legend(fontsize=8, loc="lower right")
    ax1.grid(True, alpha=0.3)
    poles = np.array([complex(*p) for p in result["desired_poles"]])
    cpoles = np.array([complex(*p) for p in result["continuous_poles"]])
    cpoles = cpoles[np.isfinite(cpoles)]                # a pole at z = 0 has no continuous equivalent
    for ax in (ax2, ax3):
        ax.plot(cpoles.real, cpoles.imag, "C1x", ms=8, label="sampled loop, log(z)/L")
        ax.plot(poles.real, poles.imag, "C0o", mfc="none", ms=11, mew=1.5, label="desired double pole")
        ax.axvline(0, color="k", lw=0.8)
        ax.axhline(0, color="k", lw=0.5)
        ax.grid(True, alpha=0.3)
    big = 10.0 ** np.ceil(np.log10(max(float(np.max(np.abs(cpoles))), 10.0)) + 0.01)
    ax2.set_xscale("symlog", linthresh=10.0)
    ax2.set_yscale("symlog", linthresh=10.0)
    ax2.set(xlim=(-big, 10.0), ylim=(-big, big), xlabel="Re s (1/s, symmetric log)",
            ylabel="Im s (rad/s, symmetric log)", title="all poles of the sampled loop")
    _zoom_on_dominant(ax3, cpoles, poles)
    ax3.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    return fig


def _zoom_on_dominant(ax, cpoles, desired):
    """Limit ``ax`` to a square around the desired poles that holds the loop's dominant poles, and label
    the desired double pole."""
    r = 3.0 * float(np.max(np.abs(desired)))
    near = cpoles[np.abs(cpoles) <= r]
    span = max(r, float(np.max(np.abs(near))) * 1.2 if near.size else r)
    ax.set(xlim=(-span, 0.25 * span), ylim=(-0.6 * span, 0.6 * span), xlabel="Re s (1/s)", ylabel="Im s (rad/s)",
           title=f"zoom: |s| ≤ {r:.3g} 1/s, the dominant poles")
    d = desired[0]
    ax.annotate(f"desired double pole\ns = {d.real:.4g} (×{desired.size})", xy=(d.real, d.imag),
                xytext=(d.real - 0.05 * span, -0.35 * span), ha="center", fontsize=8,
                arrowprops=dict(arrowstyle="->", lw=0.8))
    far = cpoles.size - near.size
    if far:
        ax.text(0.02, 0.97, f"{far} of the {cpoles.size} poles are faster, outside this view",
                transform=ax.transAxes, va="top", fontsize=8)


def _plot_stability(result):
    """The Ḡ limit against the flow speed, and |S|, |T|, |L| (dB) of the break with the smallest margin."""
    import matplotlib.pyplot as plt
    sysd = result["_systems"]
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(13, 4.4), constrained_layout=True)
    rows = result["gbar_critical_by_flow"]
    v = [r["flow_speed"] * 1e3 for r in rows]
    ax1.plot(v, [r["delayed"] * 1e3 for r in rows], "C0-o", label="linear, delayed estimate")
    ax1.plot(v, [r["delayed_nonlinear"] * 1e3 for r in rows], "C0s", mfc="none", ms=10,
             label="nonlinear simulation, delayed estimate")
    ax1.plot(v, [r["central"] * 1e3 for r in rows], "C1-^", label="linear, central estimate")
    for y, lab, ls in ((result["true_tdc_gain"], "true gain m/(V M)", ":"),
                       (result["classical_tdc_limit"], "classical limit 2 m/(V M)", "-.")):
        ax1.axhline(y * 1e3, color="k", ls=ls, lw=0.9, label=f"{lab} = {y * 1e3:.4g}")
    for g in THESIS_GBARS:
        ax1.axhline(g * 1e3, color="C3", ls="--", lw=0.6)
    ax1.plot([], [], color="C3", ls="--", lw=0.6,
             label="thesis's Ḡ " + " and ".join(f"{g * 1e3:g}" for g in THESIS_GBARS) + " (Fig. 3-4)")
    ax1.set(xlabel="flow speed (mm/s)", ylabel="critical Ḡ ((mT/m)/(m/s²))",
            title="Ḡ stability limit against the flow speed")
    ax1.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    ax1.grid(True, alpha=0.3)
    Lsys = sysd["L"]
    w_n = np.pi / Lsys.dt
    w = np.logspace(0, np.log10(w_n), 400)[:-1]
    for sys_, lab in ((sysd["S"], "|S| = 1/|1 + L|"), (sysd["T"], "|T| = |L/(1 + L)|"), (Lsys, "|L|")):
        mag = np.abs(np.squeeze(control.frequency_response(sys_, w).complex))
        ax2.semilogx(w, 20 * np.log10(mag), label=lab)
    ax2.axvline(w_n, color="0.4", ls="--", lw=0.8, label=f"Nyquist frequency π/L = {w_n:.4g} rad/s")
    ax2.set_xlim(w[0], 1.3 * w_n)
    ax2.set(xlabel="ω (rad/s)", ylabel="magnitude (dB)",
            title=f"loop broken {break_name(sysd['L_at'])}: GM {num(result['gain_margin'])}, "
                  f"PM {num(result['phase_margin'], '°')}")
    ax2.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    ax2.grid(True, which="both", alpha=0.3)
    return fig


def _wrapped_phase(resp):
    """The unwrapped phase of a frequency response (deg), wrapped into (-360°, 0°], NaN at each wrap so
    that the line breaks there instead of jumping."""
    ph = np.degrees(np.unwrap(np.angle(resp)))
    wrapped = -np.mod(-ph, 360.0)                        # (-360, 0]
    jumps = np.nonzero(np.abs(np.diff(wrapped)) > 180.0)[0]
    return np.insert(wrapped, jumps + 1, np.nan), jumps


def _plot_bode(result):
    """Bode plot (dB, phase in (-360°, 0°]) of every break's L, the smallest margins and π/L marked.

    python-control's own ``display_margins`` is not used: it calls ``stability_margins``, which warns
    and finds crossovers that are not there for these loops (see ``frequency_margins``).
    """
    import matplotlib.pyplot as plt
    from matplotlib.ticker import MultipleLocator
    loops = result["_systems"]["loops"]
    any_L = next(iter(loops.values()))
    w_n = np.pi / any_L.dt
    w = np.logspace(0, np.log10(w_n), 600)[:-1]
    fig, (ax_mag, ax_ph) = plt.subplots(2, 1, figsize=(11, 6.5), sharex=True, constrained_layout=True)
    for k, Lsys in loops.items():
        resp = np.squeeze(control.frequency_response(Lsys, w).complex)
        ph, jumps = _wrapped_phase(resp)
        ax_mag.semilogx(w, 20 * np.log10(np.abs(resp)), label=f"broken {break_name(k)}")
        ax_ph.semilogx(np.insert(w, jumps + 1, np.nan), ph)
    ax_mag.axhline(0.0, color="k", lw=0.6)
    ax_ph.axhline(-180.0, color="k", lw=0.6)
    small = result["margins"]["smallest"]
    if small["phase_crossover_rad_s"] is not None:
        for ax in (ax_mag, ax_ph):
            ax.axvline(small["phase_crossover_rad_s"], color="k", ls=":", lw=0.9)
        ax_mag.plot([], [], "k:", lw=0.9, label=f"phase crossover {num(small['phase_crossover_rad_s'])} rad/s: "
                    f"GM {num(small['gain_margin'])}, broken {break_name(small['gain_margin_at'])}")
    if small["gain_crossover_rad_s"] is not None:
        for ax in (ax_mag, ax_ph):
            ax.axvline(small["gain_crossover_rad_s"], color="C3", ls="--", lw=0.9)
        ax_mag.plot([], [], "C3--", lw=0.9, label=f"gain crossover {num(small['gain_crossover_rad_s'])} rad/s: "
                    f"PM {num(small['phase_margin_deg'], '°')}, broken {break_name(small['phase_margin_at'])}")
    for ax in (ax_mag, ax_ph):
        ax.axvline(w_n, color="0.4", ls="-.", lw=0.9)
        ax.grid(True, which="both", alpha=0.3)
    ax_mag.plot([], [], color="0.4", ls="-.", lw=0.9, label=f"Nyquist frequency π/L = {w_n:.4g} rad/s")
    ax_ph.set_xlim(w[0], 1.3 * w_n)
    ax_ph.set_ylim(-360.0, 0.0)
    ax_ph.yaxis.set_major_locator(MultipleLocator(90.0))
    ax_mag.set(ylabel="|L| (dB)", title="loop transfer L(z) at the actuator input")
    ax_ph.set(xlabel="ω (rad/s)", ylabel="arg L (deg)")
    ax_mag.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    return fig


def _plot_noise(result):
    """|u*/n| and |e/n| (dB) of every placement, for the noise and the outputs of the first axis."""
    import matplotlib.pyplot as plt
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(13, 4.4), constrained_layout=True)
    axis = result["operating_point"].get("axes", ["0"])[0]
    w_n = None
    for p, d in result["_systems"]["noise"].items():
        for ax, key in ((ax1, "_to_u"), (ax2, "_to_e")):
            sys_ = d[key]
            w_n = np.pi / sys_.dt
            wn = np.logspace(0, np.log10(w_n), 300)[:-1]
            mag = np.abs(np.squeeze(control.frequency_response(sys_, wn).complex))
            ax.semilogx(wn, 20 * np.log10(mag), label=p)
    for ax in (ax1, ax2):
        ax.axvline(w_n, color="0.4", ls="-.", lw=0.9, label=f"Nyquist frequency π/L = {w_n:.4g} rad/s")
        ax.set_xlim(1.0, 1.3 * w_n)
        ax.grid(True, which="both", alpha=0.3)
    ax1.set(xlabel="ω (rad/s)", ylabel="|u*/n| (dB re 1 (T/m)/m)", title=f"sensor noise → command u*, axis {axis}")
    ax2.set(xlabel="ω (rad/s)", ylabel="|e/n| (dB re 1 m/m)", title=f"sensor noise → position error e, axis {axis}")
    ax2.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0), title="filter placement")
    return fig
