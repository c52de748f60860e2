"""``mrcontrol analyze``: the linear analysis of a scenario, written as JSON, Markdown and plots.

See :mod:`mrcontrol.studies.linear_analysis` for the pieces. The report covers the desired dynamics and the sliding
manifold, the hover operating point (checked against the force balance by hand), the linearised sampled
closed loop, the Ḡ stability limit for both acceleration estimates and a range of flow speeds (linear
prediction beside the nonlinear simulation's limit), the loop margins at the actuator input (of each
axis and, with more than one axis, along and across the vessel; see
:data:`mrcontrol.studies.linear_analysis.MARGIN_DEFINITION`), and the noise paths of every filter placement with their
predicted variance beside a Monte-Carlo estimate. Every verdict in the prose is computed for the
scenario analysed.

This module computes the report; its text is :mod:`~mrcontrol.studies.analysis_text` and its figures
:mod:`~mrcontrol.studies.analysis_figures`.
"""

from __future__ import annotations

import os
from collections.abc import Sequence, Sized
from dataclasses import replace
from typing import Any

import control
import numpy as np
from tqdm.auto import tqdm

from .. import _io
from .. import _validate as _v
from ..blocks.controller import CONTROLLER_NAME, CONTROLLER_STATE_NAMES
from ..blocks.kernel import subsystem_labels
from ..errors import ParameterError
from ..limits import MAX_FLOW_SPEEDS, MAX_SEEDS
from ..presets import NOISE_CASE, NOISE_SETTINGS, THESIS_GBARS
from ..scenario import Scenario
from ._seeds import batch_members, in_batches
from .analysis_figures import analysis_figures
from .analysis_text import analysis_markdown
from .linear_analysis import (
    AnalysisError,
    desired_dynamics,
    gbar_critical,
    gbar_critical_nonlinear,
    hover_scenario,
    linearize_loop,
    multiaxis_margins,
    noise_path,
    operating_point,
    run_from_operating_point,
    sliding_manifold,
    spectral_radius,
    trim_command,
)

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


def analyze(scenario: Scenario | None = None, out: str | os.PathLike[str] | None = None, progress: bool = True,
            seeds: int = 20, flow_speeds: Sequence[float] = FLOW_SPEEDS,
            placements: Sequence[str] | None = None) -> dict[str, Any]:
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
    systems: dict[str, Any]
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
    figs = analysis_figures(result)
    for name, fig in figs.items():
        save_figure(fig, os.path.join(out, f"{name}.png"))
    _io.write_json(os.path.join(out, "analysis.json"), {k: v for k, v in result.items() if not k.startswith("_")})
    _io.write_text(os.path.join(out, "analysis.md"), analysis_markdown(result))
