"""``mrcontrol analyze``: the linear analysis of a scenario, written as JSON, Markdown and plots.

See :mod:`mrcontrol.studies.linear_analysis` for the pieces. The report covers the desired dynamics and the sliding
manifold, the hover operating point (checked against the force balance by hand), the linearised sampled
closed loop, the Ḡ stability limit for both acceleration estimates and a range of flow speeds (linear
prediction beside the nonlinear simulation's limit), the loop margins at the actuator input (of each
axis and, with more than one axis, along and across the vessel; see
:data:`mrcontrol.studies.linear_analysis.MARGIN_DEFINITION`), and the noise paths of every filter placement with their
predicted variance beside a Monte-Carlo estimate. Every verdict in the prose is computed for the
scenario analysed.
"""

import os
from collections.abc import Sized
from dataclasses import replace

import control
import numpy as np
from tqdm.auto import tqdm

from ..blocks.controller import CONTROLLER_NAME, CONTROLLER_STATE_NAMES
from ..blocks.kernel import subsystem_labels
from .. import _io
from .. import _validate as _v
from .._format import num
from .linear_analysis import (
    AnalysisError, desired_dynamics, gbar_critical, gbar_critical_nonlinear, hover_scenario, linearize_loop,
    multiaxis_margins, noise_path, operating_point, run_from_operating_point, sliding_manifold,
    spectral_radius, trim_command,
)
from ..errors import ParameterError
from ..limits import MAX_FLOW_SPEEDS, MAX_SEEDS
from ..presets import NOISE_CASE, NOISE_SETTINGS, THESIS_GBARS
from ..scenario import Scenario
from ._seeds import batch_members, in_batches

__all__ = ["FLOW_SPEEDS", "NOISE_SETTINGS", "THESIS_GBARS", "analyze", "analysis_markdown"]

#: Flow speeds (m/s) of the Ḡ-limit sweep: still blood, the mean, the thesis's peak.
FLOW_SPEEDS = (0.0, 0.02, 0.045, 0.07, 0.1)

TSM_NOTE = ("Linearisation and the TSM term: K_tsm |x|^gamma sat(lambda x) ~ K_tsm lambda |x|^gamma x near "
            "x = 0, whose derivative at x = 0 is 0 for gamma > 0. The TSM term drops out of the linear model, "
            "which is the TDC loop alone; its nonlinear effect must be judged by simulation.")

#: Relative grid of the nonlinear Ḡ limit around the linear one (0.25 % steps).
_NONLINEAR_GRID = np.linspace(0.85, 1.15, 121)


def _cplx(z):
    return [[float(np.real(v)), float(np.imag(v))] for v in np.atleast_1d(z)]


def _with(sc, **changes):
    return replace(sc, controller=replace(sc.controller, **changes))


def _monte_carlo(hover, changes, seeds, duration=2.0):
    """Std of the command and the error (axis 0) over the second half of noisy runs started at hover.

    The runs go in one batch, or (many seeds, short periods) in batches within ``MAX_BATCH_BYTES`` whose
    moments are pooled.
    """
    base = hover.updated({**changes, "simulation.duration": duration})
    chunks = in_batches(range(seeds), batch_members(base))
    moments = []
    for chunk in chunks:
        out = run_from_operating_point([base.updated({"simulation.seed": s}) for s in chunk], ("u_sat", "e"))
        half = out["u_sat"].shape[-1] // 2
        tails = [out[k][0, :, half:] for k in ("u_sat", "e")]
        if len(chunks) == 1:
            return float(np.std(tails[0])), float(np.std(tails[1]))
        moments.append([(a.size, float(np.mean(a)), float(np.sum((a - np.mean(a)) ** 2))) for a in tails])
    return tuple(_pooled_std([m[i] for m in moments]) for i in range(2))


def _pooled_std(moments):
    """The population std of several arrays together, from each one's (size, mean, sum of squared deviations)."""
    n, means, m2 = (np.array(c, dtype=float) for c in zip(*moments))
    mean = np.sum(n * means) / np.sum(n)
    return float(np.sqrt((np.sum(m2) + np.sum(n * (means - mean) ** 2)) / np.sum(n)))


def analyze(scenario=None, out=None, progress=True, seeds=20, flow_speeds=FLOW_SPEEDS, placements=None):
    """Run the linear analysis of ``scenario`` (default: the thesis's) and optionally write the report.

    Parameters
    ----------
    scenario : Scenario, optional
        The scenario analysed (default the thesis's, :class:`~mrcontrol.scenario.Scenario`).
    out : path-like, optional
        Directory for ``analysis.json``, ``analysis.md`` and the plots.
    progress : bool
        Show a progress bar on stderr.
    seeds : int
        Monte-Carlo seeds per filter placement for the noise paths, 1 to :data:`~mrcontrol.limits.MAX_SEEDS`.
    flow_speeds : sequence of float
        Flow speeds (m/s) of the Ḡ-limit sweep (default :data:`FLOW_SPEEDS`; at most
        :data:`~mrcontrol.limits.MAX_FLOW_SPEEDS`).
    placements : sequence of str, optional
        Filter placements of the noise paths (default: all of :data:`mrcontrol.presets.NOISE_SETTINGS`).

    Returns
    -------
    dict
        The contents of ``analysis.json`` (plus python-control objects under ``"_systems"``).

    Raises
    ------
    mrcontrol.studies.linear_analysis.AnalysisError
        When the scenario has no operating point (a bead too heavy for u_max, an unbounded flow).
    mrcontrol.errors.ParameterError
        For an unknown placement, an empty ``flow_speeds``, ``seeds`` < 1 or a scenario that is not one.
    """
    sc, seeds, placements = _arguments(scenario, seeds, flow_speeds, placements, progress)
    steps = [("desired dynamics", lambda r, s: _desired(sc, r, s)),
             ("operating point", lambda r, s: _operating(sc, r)),
             ("Gbar limit", lambda r, s: _limits(sc, r, flow_speeds)),
             ("margins", lambda r, s: _margins(sc, r, s)),
             ("noise paths", lambda r, s: _noise(sc, r, s, placements, seeds))]
    result, systems = {"scenario": sc.to_dict()}, {}
    with tqdm(total=len(steps), desc="analyze", disable=not progress, leave=False) as bar:
        for name, step in steps:
            bar.set_postfix_str(name)
            step(result, systems)
            bar.update()
    result["tsm_note"] = TSM_NOTE
    result["_systems"] = systems
    if out is not None:
        _write(result, out)
    return result


def _arguments(scenario, seeds, flow_speeds, placements, progress):
    """``analyze``'s arguments checked: the scenario, the seed count and the placements as a list."""
    sc = Scenario() if scenario is None else scenario
    if not isinstance(sc, Scenario):
        raise ParameterError(f"analyze(scenario={sc!r}): must be a Scenario (read a TOML file with "
                             "mrcontrol.load_scenario first)")
    seeds = _v.integer("seeds", seeds, ge=1, le=MAX_SEEDS)
    _v.boolean("progress", progress)
    if isinstance(flow_speeds, Sized) and len(flow_speeds) > MAX_FLOW_SPEEDS:
        raise ParameterError(f"flow_speeds: {len(flow_speeds)} speeds; at most {MAX_FLOW_SPEEDS} "
                             "(mrcontrol.limits.MAX_FLOW_SPEEDS; each is a search)")
    placements = list(NOISE_SETTINGS) if placements is None else list(placements)
    unknown = [p for p in placements if p not in NOISE_SETTINGS]
    if unknown or not len(flow_speeds):
        raise ParameterError(f"placements = {placements}, flow_speeds = {list(flow_speeds)}: placements must be "
                             f"of {list(NOISE_SETTINGS)} and at least one flow speed is needed")
    if len(set(placements)) != len(placements):
        raise ParameterError(f"placements = {placements}: each placement at most once")
    return sc, seeds, placements


def _desired(sc, r, systems):
    c = sc.controller
    Kd, Kp = [float(np.mean(np.atleast_1d(v))) for v in (c.Kd, c.Kp)]
    dd = desired_dynamics(Kd, Kp)
    sm = sliding_manifold(Kd, Kp)
    r.update({"desired_poles": _cplx(dd["poles"]), "natural_frequency": dd["natural_frequency"],
              "damping_ratio": dd["damping_ratio"], "settling_time_2pct": dd["settling_time"],
              "sliding_manifold": {"zeros": _cplx(control.zeros(sm)), "poles": _cplx(control.poles(sm))}})
    systems.update(desired=dd["tf"], manifold=sm)


def _operating(sc, r):
    hover = hover_scenario(sc)
    loop, xeq = operating_point(hover)
    u_found = np.array([xeq[loop.state_labels.index(lab)]
                        for lab in subsystem_labels(CONTROLLER_NAME, CONTROLLER_STATE_NAMES.us1, sc.n_axes)])
    lin = linearize_loop(hover)
    r.update({"operating_point": {"position": list(hover.trajectory.start), "axes": list(sc.axes),
                                  "flow_speed": hover.flow.mean, "force": hover.disturbance.force,
                                  "trim_command_hand": trim_command(hover).tolist(),
                                  "trim_command_found": u_found.tolist()},
              "closed_loop_spectral_radius": lin.spectral_radius,
              "closed_loop_eigenvalues": _cplx(lin.eigenvalues), "continuous_poles": _cplx(lin.continuous_poles),
              "states_in_eigenvalues": lin.kept, "sample_time": hover.simulation.sample_time})


def _limits(sc, r, flow_speeds):
    """The Ḡ limit: linear for both estimates and every flow speed, nonlinear for the delayed one.

    It is the limit of the TDC law with its finite-difference estimates. A scenario with the disturbance
    observer gets the limit of the same loop without it (placement ``none``): the observer feeds its
    own estimates, and its b̄ = 1/Ḡ moves with Ḡ. The report says so.
    """
    if sc.filter.placement == "observer":
        sc = replace(sc, filter=replace(sc.filter, placement="none"))
        r["gbar_limit_note"] = ("The Ḡ limit below is that of the same loop without the disturbance observer "
                                "(placement none, the TDC's finite-difference estimates): the observer feeds "
                                "its own estimates, and its b̄ = 1/Ḡ moves with Ḡ. The margins and noise paths "
                                "are those of the observer's loop.")
    hover = hover_scenario(sc)
    critical = lambda h: _critical(h, r)                                     # noqa: E731
    lim = {est: critical(_with(hover, acceleration_estimate=est)) for est in ("delayed", "central")}
    speeds = sorted({float(v) for v in flow_speeds} | {float(hover.flow.mean)})
    by_flow = []
    for v in speeds:
        h = _with(hover_scenario(sc, flow_speed=v), acceleration_estimate="delayed")
        row = {"flow_speed": v, "delayed": lim["delayed"] if v == hover.flow.mean else critical(h),
               "central": lim["central"] if v == hover.flow.mean else
               critical(_with(h, acceleration_estimate="central"))}
        row["delayed_nonlinear"] = (gbar_critical_nonlinear(h, _NONLINEAR_GRID * row["delayed"])[0]
                                    if np.isfinite(row["delayed"]) else float("nan"))
        by_flow.append(row)
    mean = next(row for row in by_flow if row["flow_speed"] == hover.flow.mean)
    delayed = _with(hover, acceleration_estimate="delayed")
    checks = [{"gbar": g, "spectral_radius": spectral_radius(_with(delayed, Gbar=g))} for g in THESIS_GBARS]
    r.update({"gbar_critical": lim, "gbar_critical_nonlinear": {"delayed": mean["delayed_nonlinear"]},
              "gbar_critical_by_flow": by_flow, "thesis_gbar_checks": checks,
              "true_tdc_gain": sc.bead.tdc_gain, "classical_tdc_limit": 2 * sc.bead.tdc_gain})


def _critical(hover, r):
    """:func:`gbar_critical`, or NaN with the reason kept in ``r["gbar_limit_note"]`` when the loop has no
    limit in the bracket (unstable already at its low end)."""
    try:
        return gbar_critical(hover)
    except AnalysisError as exc:
        note = r.get("gbar_limit_note", "")
        if str(exc) not in note:
            r["gbar_limit_note"] = f"{note} No Ḡ limit where the table says none: {exc}.".strip()
        return float("nan")


def _margins(sc, r, systems):
    """Per-axis and vessel-frame margins at the scenario's own Ḡ and estimate; the smallest on top."""
    hover = hover_scenario(sc)
    m = multiaxis_margins(hover)
    small = m["smallest"]
    where = small["gain_margin_at"] or small["phase_margin_at"] or f"axis {sc.axes[0]}"
    key = f"axes:{where[5:]}" if where.startswith("axis ") else f"vessel_frame:{where}"
    Lsys = m["_systems"][key]
    gbar = float(np.mean(np.atleast_1d(hover.controller.Gbar)))
    est = hover.controller.acceleration_estimate
    crit = r["gbar_critical"].get(est) if est in r["gbar_critical"] else _critical(hover, r)
    gm = small["gain_margin"]
    r.update({"margins": {k: v for k, v in m.items() if not k.startswith("_")},
              "gain_margin": gm, "phase_margin": small["phase_margin_deg"],
              "gain_crossover": small["gain_crossover_rad_s"], "phase_crossover": small["phase_crossover_rad_s"],
              "margin_check": {"gbar": gbar, "acceleration_estimate": est, "gbar_critical": crit,
                               "gbar_times_gain_margin": None if gm is None else gbar * gm}})
    systems.update(L=Lsys, L_at=where, S=control.feedback(control.ss([], [], [], [[1.0]], dt=Lsys.dt), Lsys),
                   T=control.feedback(Lsys, 1.0), loops=m["_systems"])


def _noise(sc, r, systems, placements, seeds):
    hover = hover_scenario(sc)
    noise = {}
    quiet = sc.sensor.noise == "none"           # a noise-free scenario is analysed under the thesis's noise
    amp = NOISE_CASE["sensor.amplitude"] if quiet else sc.sensor.amplitude
    kind = NOISE_CASE["sensor.noise"] if quiet else sc.sensor.noise
    for placement in placements:
        changes = NOISE_SETTINGS[placement]
        h = hover.updated({**changes, "filter.placement": placement, "sensor.noise": kind, "sensor.amplitude": amp})
        npth = noise_path(h)
        mc_u, mc_e = _monte_carlo(h, {}, seeds)
        lin_u, lin_e = _monte_carlo(h, {"controller.Ktsm": 0.0}, seeds)
        noise[placement] = {"settings": changes, "predicted_std_u": float(np.sqrt(npth["var_u"])),
                            "predicted_std_e": float(np.sqrt(npth["var_e"])), "monte_carlo_std_u": mc_u,
                            "monte_carlo_std_e": mc_e, "monte_carlo_tdc_std_u": lin_u,
                            "monte_carlo_tdc_std_e": lin_e, "_to_u": npth["to_u"], "_to_e": npth["to_e"]}
    rank = lambda key: sorted(noise, key=lambda p: noise[p][key])        # noqa: E731
    r.update({"noise_paths": {p: {k: v for k, v in d.items() if not k.startswith("_")} for p, d in noise.items()},
              "noise_ranking_predicted": rank("predicted_std_u"),
              "noise_ranking_monte_carlo": rank("monte_carlo_std_u"),
              "noise_ranking_monte_carlo_tdc": rank("monte_carlo_tdc_std_u")})
    systems["noise"] = noise


def _write(result, out):
    from ..plotting import save_figure
    os.makedirs(out, exist_ok=True)
    figs = _plots(result)
    for name, fig in figs.items():
        save_figure(fig, os.path.join(out, f"{name}.png"))
    _io.write_json(os.path.join(out, "analysis.json"), {k: v for k, v in result.items() if not k.startswith("_")})
    _io.write_text(os.path.join(out, "analysis.md"), analysis_markdown(result))


def _plots(result):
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
            title=f"loop broken {_break_name(sysd['L_at'])}: GM {num(result['gain_margin'])}, "
                  f"PM {num(result['phase_margin'], '°')}")
    ax2.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    ax2.grid(True, which="both", alpha=0.3)
    return fig


def _break_name(key):
    """Words for a break point: ``axes:x`` or ``axis x`` → "at axis x", ``vessel_frame:along`` → "along the
    vessel", ``across`` → "across the vessel"."""
    name = key.split(":", 1)[-1].removeprefix("axis ")
    if key.startswith("axes:") or key.startswith("axis "):
        return f"at axis {name}"
    if name.startswith("across"):
        return "across the vessel" + (f" ({name[7:]})" if name[7:] else "")
    return f"{name} the vessel"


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
        ax_mag.semilogx(w, 20 * np.log10(np.abs(resp)), label=f"broken {_break_name(k)}")
        ax_ph.semilogx(np.insert(w, jumps + 1, np.nan), ph)
    ax_mag.axhline(0.0, color="k", lw=0.6)
    ax_ph.axhline(-180.0, color="k", lw=0.6)
    small = result["margins"]["smallest"]
    if small["phase_crossover_rad_s"] is not None:
        for ax in (ax_mag, ax_ph):
            ax.axvline(small["phase_crossover_rad_s"], color="k", ls=":", lw=0.9)
        ax_mag.plot([], [], "k:", lw=0.9, label=f"phase crossover {num(small['phase_crossover_rad_s'])} rad/s: "
                    f"GM {num(small['gain_margin'])}, broken {_break_name(small['gain_margin_at'])}")
    if small["gain_crossover_rad_s"] is not None:
        for ax in (ax_mag, ax_ph):
            ax.axvline(small["gain_crossover_rad_s"], color="C3", ls="--", lw=0.9)
        ax_mag.plot([], [], "C3--", lw=0.9, label=f"gain crossover {num(small['gain_crossover_rad_s'])} rad/s: "
                    f"PM {num(small['phase_margin_deg'], '°')}, broken {_break_name(small['phase_margin_at'])}")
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


def _z(a, b):
    return f"{a:.4g}" if b == 0 else f"{a:.4g} {'+' if b > 0 else '−'} {abs(b):.4g}j"


def _pct(a, b):
    return f"{(a / b - 1) * 100:+.2g} %"


def analysis_markdown(r):
    """The ``analysis.md`` text: every verdict in it is computed from ``r``'s numbers.

    Parameters
    ----------
    r : dict
        A result of :func:`analyze`.

    Returns
    -------
    str
    """
    lines = ["# mrcontrol analyze", ""]
    for section in (_md_desired, _md_loop, _md_limit, _md_margins, _md_noise):
        lines += section(r) + [""]
    return "\n".join(lines)


def _md_desired(r):
    op = r["operating_point"]
    return [
        "## Desired dynamics", "",
        f"s² + K_d s + K_p (eq. 2-9): poles {', '.join(_z(a, b) for a, b in r['desired_poles'])}, natural "
        f"frequency {r['natural_frequency']:.4g} rad/s, damping ratio {r['damping_ratio']:.4g}, 2 % settling time "
        f"{r['settling_time_2pct']:.4g} s. The sliding manifold (eq. 2-20) as e → x is (s² + K_d s + K_p)/s: zeros "
        "at the desired poles, a pole at 0 from its integral.", "",
        "## Operating point", "",
        f"Hover at p = {[float(f'{p:.4g}') for p in op['position']]} m (axes {', '.join(op.get('axes', []))}) "
        f"against a constant {op['flow_speed']:.4g} m/s flow, force {op['force']:.4g} N: "
        "`control.find_operating_point` on the sampled closed loop gives the trim command "
        f"{', '.join(f'{u * 1e3:.4g}' for u in op['trim_command_found'])} mT/m; the force balance by hand "
        f"V M u = W_a + F_d - d gives {', '.join(f'{u * 1e3:.4g}' for u in op['trim_command_hand'])} mT/m.",
    ]


def _md_loop(r):
    rho = r["closed_loop_spectral_radius"]
    rows = sorted(zip(r["closed_loop_eigenvalues"], r["continuous_poles"]),
                  key=lambda p: -abs(complex(*p[0])))
    table = ["| # | z | \\|z\\| | continuous equivalent log(z)/L (1/s) |", "|---|---|---|---|"]
    table += [f"| {i} | {_z(*z)} | {abs(complex(*z)):.4g} | {_z(*s) if np.all(np.isfinite(s)) else 'none (z = 0)'} |"
              for i, (z, s) in enumerate(rows, 1)]
    return ["## The sampled closed loop", "",
            f"`control.linearize` of the loop at that point: spectral radius {rho:.4g} "
            f"({'stable' if rho < 1 else 'unstable'}). Its {len(rows)} poles, largest |z| first:", ""] + table + [
            "", r["tsm_note"]]


def _md_limit(r):
    g, nl, gt = r["gbar_critical"], r["gbar_critical_nonlinear"]["delayed"], r["true_tdc_gain"]
    op = r["operating_point"]
    lines = [
        "## The Ḡ stability limit", "", *([r["gbar_limit_note"], ""] if "gbar_limit_note" in r else []),
        f"Critical Ḡ where the spectral radius reaches 1, at {op['flow_speed']:.4g} m/s: **{num(g['delayed'])}** "
        f"with the delayed acceleration estimate" + (f" (nonlinear simulation, the bead displaced along and across "
        f"the vessel: {num(nl)}, {_pct(nl, g['delayed'])})" if np.isfinite(g["delayed"]) else "") +
        f", **{num(g['central'])}** with the central one. "
        f"The true gain m/(V M) is {gt:.4g} and the classical TDC condition is 0 < Ḡ < 2 m/(V M) = "
        f"{r['classical_tdc_limit']:.4g}.", "",
        "| flow speed (m/s) | delayed, linear | delayed, nonlinear | central, linear |", "|---|---|---|---|",
    ]
    lines += [f"| {row['flow_speed']:.4g} | {num(row['delayed'])} | {num(row['delayed_nonlinear'])} | "
              f"{num(row['central'])} |" for row in r["gbar_critical_by_flow"]]
    return lines + ["", " ".join(_limit_prose(r))]


def _limit_prose(r):
    g, gt = r["gbar_critical"], r["true_tdc_gain"]
    checks = r["thesis_gbar_checks"]
    verdict = ", ".join(f"Ḡ = {c['gbar']:g} is {'stable' if c['spectral_radius'] < 1 else 'unstable'} "
                        f"(ρ = {c['spectral_radius']:.4g})" for c in checks)
    as_thesis = [c["spectral_radius"] < 1 for c in checks] == [True, False]
    out = ["Why the limit sits there: with Ḡ equal to the true gain m/(V M) the TDC cancels the plant exactly "
           "and the loop has the desired dynamics; the classical condition 0 < Ḡ < 2 m/(V M) holds for an "
           f"estimate without delay. The delayed estimate ({_delayed_estimate(r)}) adds one more period of "
           "delay to the TDC's inner loop, u_k = u_{k-1} + Ḡ(... - p̈_{k-1}), and here its limit "
           f"is {num(g['delayed'] / gt)} m/(V M).",
           f"In this scenario, with the delayed estimate, {verdict}: "
           + ("as the thesis found (Fig. 3-4)." if as_thesis else
              "not the thesis's 1-D verdict (0.003 stable, 0.004 not, Fig. 3-4).") +
           f" With the central estimate (one period less delay) the limit is {num(g['central'] / gt)} m/(V M), "
           "against the classical 2."]
    rows = r["gbar_critical_by_flow"]
    if len(rows) > 1:
        steps = np.diff([row["delayed"] for row in rows])
        first, last = rows[0], rows[-1]
        span = (f"from {num(first['delayed'])} at {first['flow_speed']:.4g} m/s to {num(last['delayed'])} at "
                f"{last['flow_speed']:.4g} m/s")
        out.append(f"Drag adds damping: the limit grows with the flow speed, {span}." if np.all(steps > 0) else
                   f"The limit does not grow with the flow speed everywhere here ({span}).")
    return out


def _delayed_estimate(r):
    placement = r["scenario"].get("filter", {}).get("placement", "none")
    if placement in ("acceleration", "kalman"):
        return f"the {placement} estimator's acceleration of the previous period, â_{{k-1}}"
    return "p̈_{t-L} = (y_{k-1} - 2y_{k-2} + y_{k-3})/L²"


def _md_margins(r):
    m, chk = r["margins"], r["margin_check"]
    head = ["## Loop margins", "", m["definition"], "",
            "| broken at | direction | gain margin | phase crossover (rad/s) | phase margin | gain crossover (rad/s) |",
            "|---|---|---|---|---|---|"]
    rows = [(f"axis {k}", k, v) for k, v in m["axes"].items()]
    rows += [(k, "(" + ", ".join(f"{c:.4g}" for c in v["direction"]) + ")", v) for k, v in m["vessel_frame"].items()]
    head += [f"| {name} | {d} | {num(v['gain_margin'])} | {num(v['phase_crossover_rad_s'])} | "
             f"{num(v['phase_margin_deg'], '°') if v['phase_margin_deg'] is not None else 'no gain crossover'} | "
             f"{num(v['gain_crossover_rad_s'])} |" for name, d, v in rows]
    s = m["smallest"]
    pm = ("|L| never crosses 1 at any break: there is no gain crossover and no phase margin"
          if s["phase_margin_deg"] is None else
          f"the smallest phase margin is {num(s['phase_margin_deg'], '°')} (broken {_break_name(s['phase_margin_at'])}, at "
          f"{num(s['gain_crossover_rad_s'])} rad/s)")
    if s["gain_margin"] is None:
        gm = "no phase crossover: no gain increase makes kL reach -1, so there is no gain margin"
    else:
        prod, crit = chk["gbar_times_gain_margin"], chk["gbar_critical"]
        agree = abs(prod / crit - 1) <= 0.01 if np.isfinite(crit) else False
        versus = ("there is no critical Ḡ of the spectral radius to compare it with" if not np.isfinite(crit) else
                  f"against the critical Ḡ {num(crit)} of the spectral radius ({chk['acceleration_estimate']} "
                  "estimate): " + (f"equal within {abs(prod / crit - 1) * 100:.2g} %" if agree else
                                   f"they differ by {_pct(prod, crit)}, so the instability does not cross at the "
                                   "command alone"))
        gm = (f"the smallest gain margin is {num(s['gain_margin'])} (broken {_break_name(s['gain_margin_at'])}, at "
              f"{num(s['phase_crossover_rad_s'])} rad/s); Ḡ = {chk['gbar']:.4g} times it is {num(prod)}, "
              + versus)
    return head + ["", f"At Ḡ = {chk['gbar']:.4g}, {gm}; {pm}. See `bode.png` and `stability.png` (|S|, |T| of "
                   f"the break with the smallest gain margin)."]


def _md_noise(r):
    lines = [
        "## Noise paths", "",
        f"Linear transfer from sensor noise n to the command u* and to the error e (axis {_first_axis(r)}), per "
        "filter placement (the TSM term drops out), and the standard deviation each predicts for white noise of "
        "the sensor's variance" + (" on every axis" if len(r["operating_point"].get("axes", [])) > 1 else "") +
        ", beside Monte-Carlo estimates of the nonlinear loop at hover (the second half of 2 s "
        "runs): with the TSM term off (what the linear model describes) and with it on (the placement's gains).",
        "", "| placement | predicted std u* (mT/m) | MC, TSM off | MC, TSM on | predicted std e (mm) | MC, TSM off "
        "| MC, TSM on |", "|---|---|---|---|---|---|---|",
    ]
    for p, d in r["noise_paths"].items():
        lines.append(f"| {p} | {d['predicted_std_u'] * 1e3:.4g} | {d['monte_carlo_tdc_std_u'] * 1e3:.4g} | "
                     f"{d['monte_carlo_std_u'] * 1e3:.4g} | {d['predicted_std_e'] * 1e3:.4g} | "
                     f"{d['monte_carlo_tdc_std_e'] * 1e3:.4g} | {d['monte_carlo_std_e'] * 1e3:.4g} |")
    lines += ["", f"Ranking by std u*, linear: {', '.join(r['noise_ranking_predicted'])}; Monte-Carlo with the "
              f"TSM off: {', '.join(r['noise_ranking_monte_carlo_tdc'])}; with the TSM on: "
              f"{', '.join(r['noise_ranking_monte_carlo'])}. " + _ranking_verdict(r)
              + "the TSM term, whose gain |x|^(γ-1) grows without bound near the manifold, is what the linear "
              "model cannot see."]
    return lines


def _first_axis(r):
    return (r["operating_point"].get("axes") or ["0"])[0]


def _ranking_verdict(r):
    """Whether the linear prediction ranks the placements as the TSM-off Monte-Carlo runs do, said only of
    the placements it predicts a finite std for."""
    paths = r["noise_paths"]
    infinite = [p for p, d in paths.items() if not np.isfinite(d["predicted_std_u"])]
    if infinite:
        finite = [p for p in r["noise_ranking_monte_carlo_tdc"] if p not in infinite]
        same = [p for p in r["noise_ranking_predicted"] if p not in infinite] == finite
        return (f"The linear model predicts no finite std for {', '.join(infinite)} (a mode of its noise path "
                "does not decay), so it cannot rank " + ("that placement" if len(infinite) == 1 else "those") +
                "; the others it ranks " + ("as" if same else "differently from") + " the TSM-off runs; ")
    if r["noise_ranking_predicted"] == r["noise_ranking_monte_carlo_tdc"]:
        return "With the TSM off the linear prediction ranks the placements as the Monte-Carlo runs do; "
    return "Even with the TSM off the linear prediction ranks the placements differently from the Monte-Carlo runs; "
