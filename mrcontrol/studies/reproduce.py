"""Rebuild the thesis's figures and compare every metric with the value the thesis reports.

The figures, their scenarios and the reported values are package data
(``mrcontrol/data/thesis_results.json``), each row citing its figure. A noise-free figure is one run
through :func:`mrcontrol.simulate` (its default engine, the batched kernels with one member; the same
bits as python-control's ``input_output_response``). A noise figure
(``"seeds": N`` in its row) is N runs, seeds 0 … N-1, through the batched runner
(:func:`mrcontrol.simulate_batch`); its metrics are the median and the 5–95 % range over the seeds.

A check is one of:

* ``thesis`` with ``abs_tol`` or ``rel_tol``: ``|ours - thesis| <= tol`` (``rel_tol`` times |thesis|);
* ``thesis`` with ``in_seed_range``: the thesis's single value lies in our 5–95 % range over seeds;
* ``range: [lo, hi]``, ``at_most`` or ``above``: a bound on our value (the median over seeds);
* ``ref`` (another figure) with ``abs_tol``/``rel_tol`` (agreement with that figure's value),
  ``ratio_at_least`` (ours >= k · ref) or ``greater`` (ours > ref);
* ``equals``: a metric's exact value.

The error is ``e = p_d - p`` from the true position. For the noise figures the checks are also
evaluated on the error as measured, ``p_d - y`` (what the controller and a scope on the sensor see);
the thesis does not say which it plotted. A figure's verdict is ``pass`` when all its checks pass on
the true error, ``pass (measured error)`` when they pass only on the measured one, else ``FAIL``.
"""

from __future__ import annotations

import os
import re
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
from tqdm.auto import tqdm

from .. import _io
from .. import _validate as _v
from .._format import markdown_table, num
from ..errors import ParameterError
from ..limits import MAX_BATCH_BYTES, MAX_SEEDS
from ..metrics import tracking_error
from ..scenario import Scenario
from ..single_run import scenario_metrics, signal, simulate
from ..thesis_data import thesis_figures
from ._seeds import batch_members
from ._stats import summary

if TYPE_CHECKING:
    from matplotlib.figure import Figure
    from numpy.typing import ArrayLike

__all__ = ["thesis_figures", "figure_ids", "figure_scenario", "figure_members", "extra_metrics", "evaluate_check",
           "run_figures", "plot_figure", "reproduce", "results_markdown"]

VERDICTS = ("pass", "pass (measured error)", "FAIL")


def figure_ids() -> list[str]:
    """All figure ids, in thesis order (``"3-4a"``, …).

    Examples
    --------
    >>> figure_ids()[:3]
    ['3-4a', '3-4b', '3-4c']
    """
    return [f["id"] for f in thesis_figures()["figures"]]


def _rows():
    return {f["id"]: f for f in thesis_figures()["figures"]}


def _expand(requested):
    """Figure ids from user arguments: ``3-5b`` or a group such as ``3-5`` (its a/b/c)."""
    ids = figure_ids()
    if not requested:
        return ids
    out = []
    for r in requested:
        r = r.removeprefix("fig").removeprefix("Fig.").strip().lstrip("_-. ")
        match = [i for i in ids if i == r] or [i for i in ids if re.fullmatch(re.escape(r) + r"[a-i](-[a-i])?", i)]
        if not match:
            raise ParameterError(f"figure {r!r}: unknown; known figures are {', '.join(ids)}")
        out += [m for m in match if m not in out]
    return out


def figure_scenario(fig_id: str, base: Scenario | None = None, seed: int | None = None) -> Scenario:
    """The :class:`~mrcontrol.scenario.Scenario` of a thesis figure (``base`` defaults to the thesis's).

    Parameters
    ----------
    fig_id : str
        A figure id of :func:`figure_ids` (``"3-5b"``).
    base : Scenario, optional
        The scenario the figure's keys are applied to (default the thesis's).
    seed : int, optional
        ``simulation.seed`` of the result (default the base's).

    Returns
    -------
    Scenario

    Raises
    ------
    ParameterError
        For an unknown figure.

    Examples
    --------
    >>> sc = figure_scenario("3-12b", seed=7)
    >>> sc.controller.Ktsm, sc.sensor.noise, sc.simulation.seed
    (370.0, 'uniform', 7)
    """
    rows = _rows()
    if fig_id not in rows:
        raise ParameterError(f"figure {fig_id!r}: unknown; known figures are {', '.join(rows)}")
    changes = dict(rows[fig_id]["scenario"])
    if seed is not None:
        changes["simulation.seed"] = seed
    return (base or Scenario()).updated(changes)


def figure_members(fig_id: str, seeds: int | None = None) -> list[Scenario]:
    """The scenarios :func:`run_figures` runs for a figure: one for a noise-free figure, else one per seed.

    Parameters
    ----------
    fig_id : str
        A figure id of :func:`figure_ids` (``"3-12b"``).
    seeds : int, optional
        The number of seeds of a noise figure (default its row's, 50); ignored for a noise-free figure.

    Returns
    -------
    list of Scenario
        ``[figure_scenario(fig_id)]``, or ``figure_scenario(fig_id, seed=s)`` for s = 0 … seeds - 1; the
        first is the run a figure's plot draws.

    Examples
    --------
    >>> [sc.simulation.seed for sc in figure_members("3-12b", seeds=3)], len(figure_members("3-5b"))
    ([0, 1, 2], 1)
    """
    first = figure_scenario(fig_id)                  # refuses an unknown figure
    n_seeds = _rows()[fig_id].get("seeds")
    if not n_seeds:
        return [first]
    return [figure_scenario(fig_id, seed=s) for s in range(seeds or n_seeds)]


def extra_metrics(t: np.ndarray, p_d: ArrayLike, p: ArrayLike, u_sat: ArrayLike,
                  scenario: Scenario) -> dict[str, np.ndarray]:
    """Figure-specific metrics beyond ``metrics.json``, for one run or a batch (arrays ``(n_axes, *B, n_t)``).

    * ``windup_excursion_mm``: −``error_min_mm``, how far the bead overshoots above the target;
    * ``disturbance_peak_mm``: max |e| over the 0.5 s after the disturbance step starts;
    * ``max_abs_u_after_disturbance``: max |u*| (T/m) from the step on.

    Parameters
    ----------
    t : ndarray
        Sample times, s.
    p_d, p : ndarray
        Desired and true positions, m, shape ``(n_axes, *B, n_t)``.
    u_sat : ndarray
        Saturated command, T/m, same shape.
    scenario : Scenario
        The run's scenario (its disturbance start).

    Returns
    -------
    dict
    """
    e = tracking_error(p_d, p) * 1e3
    u = np.abs(np.asarray(u_sat))
    start = scenario.disturbance.start
    after = t >= start - 1e-9
    window = after & (t <= start + 0.5 + 1e-9)
    nan = np.full(e.shape[:-1], np.nan)
    return {
        "windup_excursion_mm": -np.min(e, axis=-1),
        "disturbance_peak_mm": np.max(np.abs(e[..., window]), axis=-1) if window.any() else nan,
        "max_abs_u_after_disturbance": np.max(u[..., after], axis=(0, -1)) if after.any() else nan,
    }


def evaluate_check(check: Mapping[str, Any], values: Mapping[str, Any], ref_values: Any = None,
                   ranges: Any = None) -> dict[str, Any]:
    """Evaluate one check; returns a dict with ``metric``, ``ours``, ``target``, ``criterion``, ``passed``.

    Parameters
    ----------
    check : dict
        One check of a row of ``thesis_results.json``.
    values : dict
        Metric → our value (the median over seeds for a noise figure).
    ref_values : dict, optional
        Metric → the referenced figure's value (for a ``ref`` check).
    ranges : dict, optional
        Metric → our 5–95 % range over seeds (for an ``in_seed_range`` check).

    Examples
    --------
    >>> c = evaluate_check({"metric": "transient_peak_mm", "thesis": 0.28, "abs_tol": 0.04}, {"transient_peak_mm": 0.3})
    >>> c["criterion"], c["passed"]
    ('within 0.04 of thesis', True)
    """
    metric = check["metric"]
    ours = values[metric]
    out = {"metric": metric, "ours": ours}
    bound = _bound(check, ours)
    if bound is not None:
        return {**out, **bound}
    if "in_seed_range" in check:
        lo, hi = ranges[metric]
        target = check["thesis"]
        return {**out, "range": [lo, hi], "target": target, "criterion": "thesis value in our 5-95 % range",
                "passed": bool(lo <= target <= hi)}
    if "ref" in check:
        return {**out, **_against(check, ours, ref_values[metric], f"fig. {check['ref']}")}
    return {**out, **_against(check, ours, check["thesis"], "thesis")}


def _bound(check, ours):
    """A check against a fixed value or range (``equals``, ``range``, ``at_most``, ``above``), else None."""
    if "equals" in check:
        return {"target": check["equals"], "criterion": f"== {check['equals']}",
                "passed": bool(ours == check["equals"])}
    if "range" in check:
        lo, hi = check["range"]
        return {"target": [lo, hi], "criterion": f"in [{lo:g}, {hi:g}]", "passed": bool(lo <= ours <= hi)}
    if "at_most" in check:
        return {"target": check["at_most"], "criterion": f"< {check['at_most']:g}",
                "passed": bool(ours < check["at_most"])}
    if "above" in check:
        return {"target": check["above"], "criterion": f"> {check['above']:g}", "passed": bool(ours > check["above"])}
    return None


def _against(check, ours, target, label):
    """A check against a target value (the thesis's or another figure's, named ``label``)."""
    if "ratio_at_least" in check:
        k = check["ratio_at_least"]
        return {"target": target, "criterion": f">= {k:g} x {label} ({ours / target:.1f} x)",
                "passed": bool(ours >= k * target)}
    if "greater" in check:
        return {"target": target, "criterion": f"> {label}", "passed": bool(ours > target)}
    if "rel_tol" in check:
        tol = check["rel_tol"]
        return {"target": target, "criterion": f"within {tol:.0%} of {label}",
                "passed": bool(abs(ours - target) <= tol * abs(target))}
    tol = check["abs_tol"]
    return {"target": target, "criterion": f"within {tol:g} of {label}",
            "passed": bool(abs(ours - target) <= tol + 1e-12)}


def _needed(ids, rows):
    needed = list(ids)
    for i in needed:
        for c in rows[i]["checks"]:
            if "ref" in c and c["ref"] not in needed:
                needed.append(c["ref"])
    return needed


def _summary(metrics):
    """Median and 5–95 % range of each metric over seeds (booleans as fractions; NaN when none is finite)."""
    stats = {k: summary(v) for k, v in metrics.items()}
    return {k: s["median"] for k, s in stats.items()}, {k: (s["p5"], s["p95"]) for k, s in stats.items()}


def _seeded_values(result, scenario):
    """(values, ranges, measured values, measured ranges) of a batch of seeds."""
    s = result.signals
    t = result.time
    full = {**result.metrics, **extra_metrics(t, s["p_d"], s["p"], s["u_sat"], scenario)}
    full["wall_free_fraction"] = ~np.asarray(result.metrics["wall_contact"])
    full["diverged_fraction"] = np.asarray(result.metrics["diverged"])
    values, ranges = _summary(full)
    for key in ("wall_free_fraction", "diverged_fraction", "wall_contact", "diverged"):
        values[key] = float(np.mean(full[key]))
    # The error as measured, p_d - y, scored with the scenario's own vessel and limit like the true one.
    meas = scenario_metrics(result.scenarios, t, s["p_d"], s["y"], s["u_sat"])
    meas = {k: meas[k] for k in _ERROR_METRICS}
    meas["wall_free_fraction"] = ~np.asarray(meas["wall_contact"])
    mvalues, mranges = _summary(meas)
    mvalues["wall_contact"] = float(np.mean(meas["wall_contact"]))
    mvalues["wall_free_fraction"] = 1.0 - mvalues["wall_contact"]
    # Metrics that do not depend on how the error is read (commands, divergence) are shared.
    return values, ranges, {**values, **mvalues}, {**ranges, **mranges}


_ERROR_METRICS = ("error_min_mm", "error_max_mm", "transient_peak_mm", "hold_min_mm", "hold_max_mm",
                  "peak_abs_error_mm", "wall_contact")


def _check_seeds(seeds):
    if seeds is not None:
        _v.integer("seeds", seeds, ge=2, le=MAX_SEEDS)


def _check_memory(ids, rows, seeds):
    """Refuse, before any run, a noise figure whose batch of seeds (4 signals recorded, kept for its plot)
    would pass MAX_BATCH_BYTES."""
    for i in ids:
        n = rows[i].get("seeds") and (seeds or rows[i]["seeds"])
        fits = batch_members(figure_scenario(i), signals=1) if n else 0
        if n and n > fits:
            raise ParameterError(f"seeds = {n}: Fig. {i}'s batch of {n} seeds needs more than "
                                 f"{MAX_BATCH_BYTES / 2**30:g} GiB (mrcontrol.limits.MAX_BATCH_BYTES); at most "
                                 f"{fits} seeds")


def run_figures(ids: Sequence[str], progress: bool = True, seeds: int | None = None) -> dict[str, dict[str, Any]]:
    """Simulate the figures ``ids`` (and those their checks refer to).

    Parameters
    ----------
    ids : list of str
    progress : bool
        Show a progress bar on stderr.
    seeds : int, optional
        Override the number of seeds of the noise figures (default: each row's, 50), 2 to
        :data:`~mrcontrol.limits.MAX_SEEDS`; their batch must fit :data:`~mrcontrol.limits.MAX_BATCH_BYTES`.

    Returns
    -------
    dict
        Figure id → ``{"result": SimulationResult or BatchResult, "values": …, "ranges": …,
        "measured": …, "measured_ranges": …}``.
    """
    from ..batch import simulate_batch

    _check_seeds(seeds)
    rows = _rows()
    out = {}
    res: Any                 # a BatchResult for a noise figure, else a SimulationResult
    needed = _needed(ids, rows)
    _check_memory(needed, rows, seeds)
    bar = tqdm(needed, desc="reproduce", unit="fig", disable=not progress, leave=False)
    for i in bar:
        bar.set_postfix_str(f"Fig. {i}")
        scs = figure_members(i, seeds)
        if rows[i].get("seeds"):
            n_seeds = len(scs)
            res = simulate_batch(scs, record=("p", "p_d", "u_sat", "y"))
            values, ranges, mv, mr = _seeded_values(res, scs[0])
            out[i] = {"result": res, "values": values, "ranges": ranges, "measured": mv,
                      "measured_ranges": mr, "seeds": n_seeds}
        else:
            res = simulate(scs[0])
            r = res.response
            extra = extra_metrics(r.time, signal(r, "p_d"), signal(r, "p"), signal(r, "u_sat"), res.scenario)
            values = {**res.metrics, **{k: float(v) for k, v in extra.items()}}
            out[i] = {"result": res, "values": values, "ranges": None, "measured": None,
                      "measured_ranges": None, "seeds": None}
    bar.close()
    return out


def _evaluate(ids, runs):
    rows = _rows()
    table = {}
    for i in ids:
        row, run = rows[i], runs[i]

        def checks_on(vkey, rkey, run=run, row=row):
            return [evaluate_check(c, run[vkey] if run[vkey] is not None else run["values"],
                                   runs[c["ref"]][vkey] or runs[c["ref"]]["values"] if "ref" in c else None,
                                   run[rkey] if run[rkey] is not None else run["ranges"])
                    for c in row["checks"]]

        checks = checks_on("values", "ranges")
        measured = checks_on("measured", "measured_ranges") if run["seeds"] else checks
        if all(c["passed"] for c in checks):
            verdict = "pass"
        elif all(c["passed"] for c in measured):
            verdict = "pass (measured error)"
        else:
            verdict = "FAIL"
        for c, m in zip(checks, measured):
            c["passed_measured"] = m["passed"]
            c["ours_measured"] = m["ours"]
            if "range" in m:
                c["range_measured"] = m["range"]
        table[i] = {
            "title": row["title"], "scenario": row["scenario"], "reported": row["reported"],
            "seeds": run["seeds"], "metrics": run["values"], "ranges": run["ranges"],
            "measured": run["measured"], "measured_ranges": run["measured_ranges"],
            "checks": checks, "verdict": verdict,
        }
    return table


def _fmt(v):
    return str(v) if v is None else num(v)


def results_markdown(table: Mapping[str, Mapping[str, Any]], source: str) -> str:
    """The ``results.md`` text of an evaluated table.

    Parameters
    ----------
    table : dict
        Figure id → evaluated row, as :func:`reproduce` returns it.
    source : str
        The source the reported values come from (the ``source`` of :func:`thesis_figures`).

    Returns
    -------
    str
    """
    counts = {v: sum(r["verdict"] == v for r in table.values()) for v in VERDICTS}
    lines = [
        "# mrcontrol reproduce: the thesis's figures",
        "",
        f"Source: {source}.",
        "",
        f"**{counts['pass']} of {len(table)} figures pass**, {counts['pass (measured error)']} more pass "
        f"only on the measured error, {counts['FAIL']} fail. Errors in mm (e = p_d - p from the true "
        "position), commands in T/m. Noise figures: median [5 %, 95 %] over the seeds; 'measured' is the "
        "same on p_d - y.",
        "",
    ]
    return "\n".join(lines + _checks_table(table) + _metrics_table(table) + list(_NOTES))


def _checks_table(table):
    """One row per check: ours (and as measured) against the target, with the figure's verdict."""
    rows = []
    for i, r in table.items():
        for k, c in enumerate(r["checks"]):
            ours = _fmt(c["ours"]) + (f" {_fmt(c['range'])}" if "range" in c else "")
            meas = (_fmt(c["ours_measured"]) + (f" {_fmt(c['range_measured'])}" if "range_measured" in c else "")
                    if r["seeds"] else "")
            check = "pass" if c["passed"] else ("pass (measured)" if c["passed_measured"] else "**FAIL**")
            head = (f"{i}" + (f" ({r['seeds']} seeds)" if r["seeds"] else ""), r["title"], r["reported"])
            if k:
                head = ("", "", "")
            verdict = (r["verdict"] if r["verdict"] != "FAIL" else "**FAIL**") if k == 0 else ""
            rows.append([*head, c["metric"], ours, meas, _fmt(c["target"]), c["criterion"], check, verdict])
    return markdown_table(["Figure", "Run", "Thesis reports", "Metric", "Ours", "Measured", "Target", "Criterion",
                           "Check", "Verdict"], rows)


def _metrics_table(table):
    """Every metric of every figure (noise figures: medians over the seeds)."""
    header = ["Figure", "transient peak", "hold min", "hold max", "error min", "error max", "max abs u (mT/m)",
              "rms u (mT/m)", "TV(u) (T/m)", "saturated", "wall contact", "verdict"]
    rows = [[i, f"{m['transient_peak_mm']:.3f}", f"{m['hold_min_mm']:.3f}", f"{m['hold_max_mm']:.3f}",
             f"{m['error_min_mm']:.3f}", f"{m['error_max_mm']:.3f}", f"{m['max_abs_u'] * 1e3:.1f}",
             f"{m['rms_u'] * 1e3:.1f}", f"{m['u_total_variation']:.3f}", f"{m['saturated_fraction']:.3f}",
             f"{float(m['wall_contact']):.2f}", r["verdict"]] for i, r in table.items() for m in [r["metrics"]]]
    return ["", "## All metrics (noise figures: medians over the seeds)", "", *markdown_table(header, rows)]


#: The notes under the tables of ``results.md``.
_NOTES = (
    "", "Notes:",
    "- Fig. 3-9 is the run of Fig. 3-10c with the thesis's K_aw = 30, which diverges under the "
    "written anti-windup law (reading 11); Fig. 3-10c uses K_aw = 2.",
    "- 3-4c: the thesis says 'almost 100 times'; the criterion used is at least 10 times.",
    "- 3-10c: with both anti-windups the bead no longer overshoots after the saturation; the "
    "remaining -error_min is the ordinary dip of the descent (about -0.08 mm, as in 3-5b). "
    "K_aw = 2 also reacts to the start-up saturation: the first transient is 0.59 mm instead of "
    "0.31 mm (3-8).",
    "- Noise figures: the thesis reports one unknown random draw. Its hold bands are wider than "
    "ours on the true error and match the error as measured (p_d - y) better, which suggests "
    "its plots showed the measured error.",
    "- 3-14 and 3-15 are 'worse than without the filter (Fig. 3-12)': compared with Fig. 3-12b.",
    "",
)


#: Figures whose command chatters (a solid block at full scale): the window, s, that their gradient
#: panel's inset shows sample by sample (3-4c: a period of about 9 samples, 18 ms).
ZOOM_WINDOWS = {"3-4c": (2.5, 2.56)}


def plot_figure(fig_id: str, run: Mapping[str, Any]) -> Figure:
    """The figure ``reproduce`` writes as ``fig_<id>.png``: the row's plot kind, titled with the figure and
    its run (for a noise figure, seed 0 drawn over the band of the seeds), a zoom inset where the command
    chatters (:data:`ZOOM_WINDOWS`).

    Parameters
    ----------
    fig_id : str
        A figure id of :func:`figure_ids`.
    run : dict
        Its entry of :func:`run_figures` (``result`` and ``seeds`` are read).

    Returns
    -------
    matplotlib.figure.Figure
    """
    from ..plotting import plot_run

    row = _rows()[fig_id]
    suffix = f" ({run['seeds']} seeds, seed 0 drawn)" if run["seeds"] else ""
    return plot_run(run["result"], title=f"Fig. {fig_id}: {row['title']}{suffix}", kind=row["plot"],
                    zoom=ZOOM_WINDOWS.get(fig_id))


def reproduce(figures: Sequence[str] | None = None, out: str | os.PathLike[str] | None = None, progress: bool = True,
              seeds: int | None = None) -> dict[str, dict[str, Any]]:
    """Rebuild thesis figures, compare with the reported values and optionally write the outputs.

    Parameters
    ----------
    figures : list of str, optional
        Figure ids or groups (``["3-5b", "3-10"]``); default all.
    out : path-like, optional
        Directory for ``results.json``, ``results.md`` and one ``fig_<id>.png`` per figure.
    progress : bool
        Show a progress bar on stderr.
    seeds : int, optional
        Seeds per noise figure (default each row's, 50), 2 to :data:`~mrcontrol.limits.MAX_SEEDS`.

    Returns
    -------
    dict
        Figure id → evaluated row (``metrics``, ``ranges``, ``checks``, ``verdict``, …).
    """
    from ..plotting import save_figure

    _check_seeds(seeds)
    _v.boolean("progress", progress)
    ids = _expand(figures)
    runs = run_figures(ids, progress=progress, seeds=seeds)
    table = _evaluate(ids, runs)
    if out is not None:
        os.makedirs(out, exist_ok=True)
        data = thesis_figures()
        for i in ids:
            save_figure(plot_figure(i, runs[i]), os.path.join(out, f"fig_{i}.png"))
        _io.write_json(os.path.join(out, "results.json"), {"source": data["source"], "figures": table})
        _io.write_text(os.path.join(out, "results.md"), results_markdown(table, data["source"]))
    return table
