"""``mrcontrol analyze``: the linear analysis of a scenario, written as JSON, Markdown and plots.

See :mod:`mrcontrol.analysis` for the pieces. The report covers the desired dynamics and the sliding
manifold, the hover operating point (checked against the force balance by hand), the linearised sampled
closed loop, the Ḡ stability limit for both acceleration estimates and a range of flow speeds (linear
prediction beside the nonlinear simulation's limit), the loop margins at the actuator input, and the
noise paths of every filter placement with their predicted variance beside a Monte-Carlo estimate.
"""

import os
from dataclasses import replace

import control
import numpy as np
from tqdm.auto import tqdm

from . import _io
from .analysis import (
    desired_dynamics, gbar_critical, gbar_critical_nonlinear, hover_scenario, linearize_loop, loop_margins,
    noise_path, operating_point, run_from_operating_point, sliding_manifold, trim_command,
)
from .compare import PLACEMENT_SETTINGS
from .scenario import Scenario

__all__ = ["FLOW_SPEEDS", "NOISE_SETTINGS", "analyze", "analysis_markdown"]

#: Flow speeds (m/s) of the Ḡ-limit sweep: still blood, the mean, the thesis's peak.
FLOW_SPEEDS = (0.0, 0.02, 0.045, 0.07, 0.1)

#: Settings per filter placement for the noise paths: those of ``mrcontrol compare-filters``
#: (:data:`mrcontrol.compare.PLACEMENT_SETTINGS`), so both rank the same loops.
NOISE_SETTINGS = {p: {k: v for k, v in s.items() if k not in ("source", "filter.placement")}
                  for p, s in PLACEMENT_SETTINGS.items()}

TSM_NOTE = ("Linearisation and the TSM term: K_tsm |x|^gamma sat(lambda x) ~ K_tsm lambda |x|^gamma x near "
            "x = 0, whose derivative at x = 0 is 0 for gamma > 0. The TSM term drops out of the linear model, "
            "which is the TDC loop alone; its nonlinear effect must be judged by simulation.")


def _cplx(z):
    return [[float(np.real(v)), float(np.imag(v))] for v in np.atleast_1d(z)]


def _with(sc, **changes):
    return replace(sc, controller=replace(sc.controller, **changes))


def _monte_carlo(hover, changes, seeds, duration=2.0):
    """Std of the command and the error over the second half of noisy runs started at hover."""
    scs = [hover.updated({**changes, "simulation.duration": duration, "simulation.seed": s}) for s in range(seeds)]
    out = run_from_operating_point(scs, ("u_sat", "e"))
    half = out["u_sat"].shape[-1] // 2
    return float(np.std(out["u_sat"][0, :, half:])), float(np.std(out["e"][0, :, half:]))


def analyze(scenario=None, out=None, progress=True, seeds=20):
    """Run the linear analysis of ``scenario`` (default: the thesis's) and optionally write the report.

    Parameters
    ----------
    scenario : Scenario, optional
    out : path-like, optional
        Directory for ``analysis.json``, ``analysis.md`` and the plots.
    progress : bool
        Show a progress bar on stderr.
    seeds : int
        Monte-Carlo seeds per filter placement for the noise paths.

    Returns
    -------
    dict
        The contents of ``analysis.json`` (plus python-control objects under ``"_systems"``).

    Raises
    ------
    mrcontrol.analysis.AnalysisError
        When the scenario has no operating point (a bead too heavy for u_max, an unbounded flow).
    """
    sc = Scenario() if scenario is None else scenario
    c = sc.controller
    steps = ["desired", "operating point", "linearise", "Gbar limit", "nonlinear limit", "margins", "noise"]
    bar = tqdm(steps, desc="analyze", disable=not progress, leave=False)
    it = iter(bar)

    next(it)
    Kd, Kp = [float(np.mean(np.atleast_1d(v))) for v in (c.Kd, c.Kp)]
    dd = desired_dynamics(Kd, Kp)
    sm = sliding_manifold(Kd, Kp)

    next(it)
    hover = hover_scenario(sc)
    loop, xeq = operating_point(hover)
    u_hand = trim_command(hover)
    labels = loop.state_labels
    u_found = np.array([xeq[labels.index(f"ctrl_us1[{i}]")] for i in range(sc.n_axes)])

    next(it)
    lin = linearize_loop(hover)

    next(it)
    lim = {}
    for est in ("delayed", "central"):
        lim[est] = gbar_critical(_with(hover, acceleration_estimate=est))
    by_flow = []
    for v in FLOW_SPEEDS:
        h = hover_scenario(sc, flow_speed=v)
        by_flow.append({"flow_speed": v, "delayed": gbar_critical(_with(h, acceleration_estimate="delayed")),
                        "central": gbar_critical(_with(h, acceleration_estimate="central"))})

    next(it)
    for row in by_flow:
        h = _with(hover_scenario(sc, flow_speed=row["flow_speed"]), acceleration_estimate="delayed")
        grid = np.linspace(0.85, 1.15, 121) * row["delayed"]
        row["delayed_nonlinear"] = gbar_critical_nonlinear(h, grid)[0]
    same = [r for r in by_flow if r["flow_speed"] == hover.flow.mean]
    nl_mean = same[0]["delayed_nonlinear"] if same else gbar_critical_nonlinear(
        _with(hover, acceleration_estimate="delayed"), np.linspace(0.85, 1.15, 121) * lim["delayed"])[0]
    g_true = sc.bead.tdc_gain

    next(it)
    margins = loop_margins(hover)

    next(it)
    noise = {}
    amp = sc.sensor.amplitude if sc.sensor.noise != "none" else 1e-4
    kind = sc.sensor.noise if sc.sensor.noise != "none" else "uniform"
    for placement, changes in NOISE_SETTINGS.items():
        h = hover.updated({**changes, "filter.placement": placement, "sensor.noise": kind,
                                "sensor.amplitude": amp})
        npth = noise_path(h)
        mc_u, mc_e = _monte_carlo(h, {}, seeds)
        lin_u, lin_e = _monte_carlo(h, {"controller.Ktsm": 0.0}, seeds)
        noise[placement] = {"settings": changes, "predicted_std_u": float(np.sqrt(npth["var_u"])),
                            "predicted_std_e": float(np.sqrt(npth["var_e"])), "monte_carlo_std_u": mc_u,
                            "monte_carlo_std_e": mc_e, "monte_carlo_tdc_std_u": lin_u,
                            "monte_carlo_tdc_std_e": lin_e, "_to_u": npth["to_u"], "_to_e": npth["to_e"]}
    bar.close()
    rank = lambda key: sorted(noise, key=lambda p: noise[p][key])        # noqa: E731

    result = {
        "scenario": sc.to_dict(),
        "desired_poles": _cplx(dd["poles"]),
        "natural_frequency": dd["natural_frequency"],
        "damping_ratio": dd["damping_ratio"],
        "settling_time_2pct": dd["settling_time"],
        "sliding_manifold": {"zeros": _cplx(control.zeros(sm)), "poles": _cplx(control.poles(sm))},
        "operating_point": {"position": list(hover.trajectory.start), "flow_speed": hover.flow.mean,
                            "force": hover.disturbance.force, "trim_command_hand": u_hand.tolist(),
                            "trim_command_found": u_found.tolist()},
        "closed_loop_spectral_radius": lin.spectral_radius,
        "closed_loop_eigenvalues": _cplx(lin.eigenvalues),
        "continuous_poles": _cplx(lin.continuous_poles),
        "states_in_eigenvalues": lin.kept,
        "gbar_critical": lim,
        "gbar_critical_nonlinear": {"delayed": nl_mean},
        "gbar_critical_by_flow": by_flow,
        "true_tdc_gain": g_true,
        "classical_tdc_limit": 2 * g_true,
        "gain_margin": margins["gain_margin"],
        "phase_margin": margins["phase_margin"],
        "gain_crossover": margins["wp"], "phase_crossover": margins["wg"],
        "noise_paths": {p: {k: v for k, v in d.items() if not k.startswith("_")} for p, d in noise.items()},
        "noise_ranking_predicted": rank("predicted_std_u"),
        "noise_ranking_monte_carlo": rank("monte_carlo_std_u"),
        "noise_ranking_monte_carlo_tdc": rank("monte_carlo_tdc_std_u"),
        "tsm_note": TSM_NOTE,
    }
    result["_systems"] = {"desired": dd["tf"], "manifold": sm, "L": margins["L"], "S": margins["S"],
                          "T": margins["T"], "noise": noise, "linear": lin}
    if out is not None:
        _write(result, out)
    return result


def _write(result, out):
    from .plotting import save_figure
    os.makedirs(out, exist_ok=True)
    figs = _plots(result)
    for name, fig in figs.items():
        save_figure(fig, os.path.join(out, f"{name}.png"))
    _io.write_json(os.path.join(out, "analysis.json"), {k: v for k, v in result.items() if not k.startswith("_")})
    _io.write_text(os.path.join(out, "analysis.md"), analysis_markdown(result))


def _plots(result):
    import matplotlib.pyplot as plt
    sysd = result["_systems"]
    figs = {}

    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10, 3.6), constrained_layout=True)
    tf = sysd["desired"]
    Kp = float(np.real(np.prod(-np.array(control.poles(tf)))))
    t = np.linspace(0, 1.2, 600)
    resp = control.step_response(Kp * tf, t)
    ax1.plot(resp.time, np.squeeze(resp.outputs))
    ax1.axhline(0.98, color="k", ls=":", lw=0.8)
    ax1.axvline(result["settling_time_2pct"], color="C3", ls="--", lw=0.8,
                label=f"2 % settling {result['settling_time_2pct']:.3f} s")
    ax1.set(xlabel="time (s)", ylabel="normalised step response", title="desired dynamics K_p/(s² + K_d s + K_p)")
    ax1.legend(fontsize=8)
    ax1.grid(True, alpha=0.3)
    poles = np.array([complex(*p) for p in result["desired_poles"]])
    cpoles = np.array([complex(*p) for p in result["continuous_poles"]])
    ax2.plot(cpoles.real, cpoles.imag, "C1x", label="sampled loop (equivalent continuous)")
    ax2.plot(poles.real, poles.imag, "C0o", mfc="none", ms=9, label="desired (double pole)")
    ax2.axvline(0, color="k", lw=0.8)
    ax2.set(xlabel="Re (1/s)", ylabel="Im (rad/s)", title="pole map")
    ax2.legend(fontsize=8)
    ax2.grid(True, alpha=0.3)
    figs["desired_dynamics"] = fig

    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 3.8), constrained_layout=True)
    rows = result["gbar_critical_by_flow"]
    v = [r["flow_speed"] * 1e3 for r in rows]
    ax1.plot(v, [r["delayed"] * 1e3 for r in rows], "C0-o", label="linear, delayed estimate")
    ax1.plot(v, [r["delayed_nonlinear"] * 1e3 for r in rows], "C0s", mfc="none", ms=10,
             label="nonlinear simulation, delayed")
    ax1.plot(v, [r["central"] * 1e3 for r in rows], "C1-^", label="linear, central estimate")
    for y, lab in ((result["true_tdc_gain"], "m/(V M)"), (result["classical_tdc_limit"], "2 m/(V M)")):
        ax1.axhline(y * 1e3, color="k", ls=":", lw=0.9)
        ax1.text(v[-1], y * 1e3, f" {lab}", va="bottom", ha="right", fontsize=8)
    for g in (3.0, 4.0):
        ax1.axhline(g, color="C3", ls="--", lw=0.6)
    ax1.set(xlabel="flow speed (mm/s)", ylabel="critical Ḡ (×1e-3)", title="Ḡ stability limit (thesis: 3e-3 stable, 4e-3 not)")
    ax1.legend(fontsize=7)
    ax1.grid(True, alpha=0.3)
    Lsys = sysd["L"]
    w = np.logspace(0, np.log10(np.pi / Lsys.dt) - 1e-3, 400)
    for sys_, lab in ((sysd["S"], "|S|"), (sysd["T"], "|T|"), (Lsys, "|L|")):
        mag = np.abs(np.squeeze(sys_(np.exp(1j * w * Lsys.dt))))
        ax2.semilogx(w, 20 * np.log10(mag), label=lab)
    ax2.set(xlabel="ω (rad/s)", ylabel="dB",
            title=f"loop at the actuator input: GM {result['gain_margin']:.2f}, PM {result['phase_margin']:.1f}°")
    ax2.legend(fontsize=8)
    ax2.grid(True, which="both", alpha=0.3)
    figs["stability"] = fig

    fig = plt.figure(figsize=(10, 6))
    control.bode_plot(Lsys, w, display_margins=True, title="loop transfer L(z) at the actuator input")
    figs["bode"] = plt.gcf()

    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 3.8), constrained_layout=True)
    for p, d in sysd["noise"].items():
        for ax, key, scale in ((ax1, "_to_u", 1.0), (ax2, "_to_e", 1.0)):
            sys_ = d[key]
            wn = np.logspace(0, np.log10(np.pi / sys_.dt) - 1e-3, 300)
            mag = np.abs(np.squeeze(sys_(np.exp(1j * wn * sys_.dt))))
            ax.loglog(wn, mag * scale, label=p)
    ax1.set(xlabel="ω (rad/s)", ylabel="|u*/n| ((T/m)/m)", title="sensor noise → command")
    ax2.set(xlabel="ω (rad/s)", ylabel="|e/n|", title="sensor noise → position error")
    for ax in (ax1, ax2):
        ax.legend(fontsize=7)
        ax.grid(True, which="both", alpha=0.3)
    figs["noise_paths"] = fig
    return figs


def analysis_markdown(r):
    """The ``analysis.md`` text."""
    op = r["operating_point"]
    lines = [
        "# mrcontrol analyze", "",
        "## Desired dynamics", "",
        f"s² + K_d s + K_p (eq. 2-9): poles {', '.join(f'{a:g}{b:+g}j' for a, b in r['desired_poles'])}, "
        f"natural frequency {r['natural_frequency']:g} rad/s, damping ratio {r['damping_ratio']:g}, "
        f"2 % settling time {r['settling_time_2pct']:.3f} s. The sliding manifold (eq. 2-20) as e → x is "
        f"(s² + K_d s + K_p)/s: zeros at the desired poles, a pole at 0 from its integral.", "",
        "## Operating point", "",
        f"Hover at p = {op['position']} m against a constant {op['flow_speed']:g} m/s flow, force "
        f"{op['force']:g} N: `control.find_operating_point` on the sampled closed loop gives the trim command "
        f"{', '.join(f'{u * 1e3:.4f}' for u in op['trim_command_found'])} mT/m; the force balance by hand "
        f"V M u = W_a + F_d - d gives {', '.join(f'{u * 1e3:.4f}' for u in op['trim_command_hand'])} mT/m.", "",
        "## The sampled closed loop", "",
        f"`control.linearize` of the loop at that point: spectral radius {r['closed_loop_spectral_radius']:.5f} "
        f"({'stable' if r['closed_loop_spectral_radius'] < 1 else 'unstable'}). Equivalent continuous poles: "
        + ", ".join(f"{a:.1f}{b:+.1f}j" for a, b in r["continuous_poles"]) + ".", "",
        r["tsm_note"], "",
        "## The Ḡ stability limit", "",
        f"Critical Ḡ where the spectral radius reaches 1, at {op['flow_speed']:g} m/s: "
        f"**{r['gbar_critical']['delayed']:.5g}** with the delayed acceleration estimate (nonlinear simulation: "
        f"{r['gbar_critical_nonlinear']['delayed']:.5g}), **{r['gbar_critical']['central']:.5g}** with the "
        f"central one. The true gain m/(V M) is {r['true_tdc_gain']:.4g} and the classical TDC condition is "
        f"0 < Ḡ < 2 m/(V M) = {r['classical_tdc_limit']:.4g}.", "",
        "| flow speed (m/s) | delayed, linear | delayed, nonlinear | central, linear |", "|---|---|---|---|",
    ]
    lines += [f"| {row['flow_speed']:g} | {row['delayed']:.5g} | {row['delayed_nonlinear']:.5g} | "
              f"{row['central']:.5g} |" for row in r["gbar_critical_by_flow"]]
    lines += [
        "",
        "Why the limit sits there: with Ḡ equal to the true gain m/(V M) the TDC cancels the plant exactly "
        "and the loop has the desired dynamics; the classical condition 0 < Ḡ < 2 m/(V M) holds for an "
        "estimate without delay. The delayed estimate p̈_{t-L} = (y_{k-1} - 2y_{k-2} + y_{k-3})/L² adds one "
        "more period of delay to the TDC's inner loop, u_k = u_{k-1} + Ḡ(... - p̈_{k-1}), so its loop gain "
        f"must stay below {r['gbar_critical']['delayed'] / r['true_tdc_gain']:.2f} m/(V M): the thesis's "
        "Ḡ = 0.003 is stable and 0.004 is not (Fig. 3-4c). "
        "With the central estimate (one period less delay) the limit is close to the classical 2 m/(V M). "
        "Drag adds damping, so the limit grows with the flow speed.", "",
        "## Loop margins", "",
        f"Broken at the actuator input (input `plant.u`, output `sat.u_sat`): gain margin "
        f"{r['gain_margin']:.3f} (at {r['phase_crossover']:.0f} rad/s), phase margin {r['phase_margin']:.1f}° "
        f"(at {r['gain_crossover']:.0f} rad/s). Ḡ times the gain margin is the critical Ḡ of the linear "
        "loop. See `bode.png` and `stability.png` (|S|, |T|).", "",
        "## Noise paths", "",
        "Linear transfer from sensor noise n to the command u* and to the error e, per filter placement "
        "(the TSM term drops out), and the standard deviation each predicts for white noise of the sensor's "
        "variance, beside Monte-Carlo estimates of the nonlinear loop at hover (the second half of 2 s runs): "
        "with the TSM term off (what the linear model describes) and with it on (the placement's gains).", "",
        "| placement | predicted std u* (mT/m) | MC, TSM off | MC, TSM on | predicted std e (mm) | MC, TSM off "
        "| MC, TSM on |", "|---|---|---|---|---|---|---|",
    ]
    for p, d in r["noise_paths"].items():
        lines.append(f"| {p} | {d['predicted_std_u'] * 1e3:.2f} | {d['monte_carlo_tdc_std_u'] * 1e3:.2f} | "
                     f"{d['monte_carlo_std_u'] * 1e3:.2f} | {d['predicted_std_e'] * 1e3:.4f} | "
                     f"{d['monte_carlo_tdc_std_e'] * 1e3:.4f} | {d['monte_carlo_std_e'] * 1e3:.4f} |")
    lines += ["", f"Ranking by std u*, linear: {', '.join(r['noise_ranking_predicted'])}; Monte-Carlo with the "
              f"TSM off: {', '.join(r['noise_ranking_monte_carlo_tdc'])}; with the TSM on: "
              f"{', '.join(r['noise_ranking_monte_carlo'])}. Where the TSM is off the linear prediction holds; "
              "the TSM term, whose gain |x|^(γ-1) grows without bound near the manifold, is what the linear "
              "model cannot see.", ""]
    return "\n".join(lines)
