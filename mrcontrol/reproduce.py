"""Rebuild the thesis's figures and compare every metric with the value the thesis reports.

The figures, their scenarios and the reported values are package data
(``mrcontrol/data/thesis_results.json``), each row citing its figure. A check is one of:

* ``thesis`` with ``abs_tol`` or ``rel_tol``: ``|ours - thesis| <= tol`` (``rel_tol`` times |thesis|);
* ``range: [lo, hi]`` or ``at_most``: a bound on our value;
* ``ref`` (another figure) with ``abs_tol``/``rel_tol`` (agreement with that figure's value),
  ``ratio_at_least`` (ours >= k · ref) or ``greater`` (ours > ref);
* ``equals``: a boolean metric's value.

A figure's verdict passes when all its checks pass.
"""

import json
import os
from importlib import resources

import numpy as np
from tqdm.auto import tqdm

from . import _io
from .errors import ParameterError
from .loop import signal, simulate
from .metrics import tracking_error
from .scenario import Scenario

__all__ = ["thesis_figures", "figure_ids", "figure_scenario", "extra_metrics", "evaluate_check",
           "run_figures", "reproduce", "results_markdown"]


def thesis_figures():
    """The reproduction table: a dict with ``source``, ``common`` and ``figures`` (a list of rows)."""
    text = resources.files("mrcontrol").joinpath("data/thesis_results.json").read_text("utf-8")
    return json.loads(text)


def figure_ids():
    """All figure ids, in thesis order (``"3-4a"``, …)."""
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
        match = [i for i in ids if i == r] or [i for i in ids if i.rstrip("abcdefghi") == r]
        if not match:
            raise ParameterError(f"figure {r!r}: unknown; known figures are {', '.join(ids)}")
        out += [m for m in match if m not in out]
    return out


def figure_scenario(fig_id, base=None):
    """The :class:`~mrcontrol.scenario.Scenario` of a thesis figure (``base`` defaults to the thesis's)."""
    rows = _rows()
    if fig_id not in rows:
        raise ParameterError(f"figure {fig_id!r}: unknown; known figures are {', '.join(rows)}")
    return (base or Scenario()).updated(rows[fig_id]["scenario"])


def extra_metrics(result):
    """Figure-specific metrics beyond ``metrics.json``.

    * ``windup_excursion_mm``: −``error_min_mm``, how far the bead overshoots above the target;
    * ``disturbance_peak_mm``: max |e| over the 0.5 s after the disturbance step starts;
    * ``max_abs_u_after_disturbance``: max |u*| (T/m) from the step on.
    """
    t = result.response.time
    e = np.abs(tracking_error(signal(result.response, "p_d"), signal(result.response, "p"))) * 1e3
    u = np.abs(signal(result.response, "u_sat"))
    start = result.scenario.disturbance.start
    after = t >= start - 1e-9
    window = after & (t <= start + 0.5 + 1e-9)
    return {
        "windup_excursion_mm": -result.metrics["error_min_mm"],
        "disturbance_peak_mm": float(np.max(e[window])) if window.any() else float("nan"),
        "max_abs_u_after_disturbance": float(np.max(u[:, after])) if after.any() else float("nan"),
    }


def evaluate_check(check, values, ref_values=None):
    """Evaluate one check; returns a dict with ``metric``, ``ours``, ``target``, ``criterion``, ``pass``."""
    metric = check["metric"]
    ours = values[metric]
    out = {"metric": metric, "ours": ours}
    if "equals" in check:
        out.update(target=check["equals"], criterion=f"== {check['equals']}", passed=ours == check["equals"])
        return out
    if "range" in check:
        lo, hi = check["range"]
        out.update(target=[lo, hi], criterion=f"in [{lo:g}, {hi:g}]", passed=bool(lo <= ours <= hi))
        return out
    if "at_most" in check:
        out.update(target=check["at_most"], criterion=f"< {check['at_most']:g}", passed=bool(ours < check["at_most"]))
        return out
    if "ref" in check:
        target = ref_values[metric]
        label = f"fig. {check['ref']}"
    else:
        target = check["thesis"]
        label = "thesis"
    out["target"] = target
    if "ratio_at_least" in check:
        k = check["ratio_at_least"]
        out.update(criterion=f">= {k:g} x {label} ({ours / target:.1f} x)", passed=bool(ours >= k * target))
    elif "greater" in check:
        out.update(criterion=f"> {label}", passed=bool(ours > target))
    elif "rel_tol" in check:
        tol = check["rel_tol"]
        out.update(criterion=f"within {tol:.0%} of {label}", passed=bool(abs(ours - target) <= tol * abs(target)))
    else:
        tol = check["abs_tol"]
        out.update(criterion=f"within {tol:g} of {label}", passed=bool(abs(ours - target) <= tol + 1e-12))
    return out


def run_figures(ids, progress=True):
    """Simulate the figures ``ids`` (and those their checks refer to).

    Returns
    -------
    dict
        Figure id → :class:`~mrcontrol.loop.SimulationResult`.
    """
    rows = _rows()
    needed = list(ids)
    for i in ids:
        for c in rows[i]["checks"]:
            if "ref" in c and c["ref"] not in needed:
                needed.append(c["ref"])
    results = {}
    bar = tqdm(needed, desc="reproduce", unit="fig", disable=not progress, leave=False)
    for i in bar:
        bar.set_postfix_str(f"Fig. {i}")
        results[i] = simulate(figure_scenario(i))
    bar.close()
    return results


def _evaluate(ids, results):
    rows = _rows()
    values = {i: {**r.metrics, **extra_metrics(r)} for i, r in results.items()}
    table = {}
    for i in ids:
        row = rows[i]
        checks = [evaluate_check(c, values[i], values.get(c.get("ref"))) for c in row["checks"]]
        table[i] = {
            "title": row["title"],
            "scenario": row["scenario"],
            "reported": row["reported"],
            "metrics": values[i],
            "checks": checks,
            "verdict": "pass" if all(c["passed"] for c in checks) else "FAIL",
        }
    return table


def results_markdown(table, source):
    """The ``results.md`` text of an evaluated table."""
    n_pass = sum(r["verdict"] == "pass" for r in table.values())
    lines = [
        "# mrcontrol reproduce: the thesis's figures",
        "",
        f"Source: {source}.",
        "",
        f"**{n_pass} of {len(table)} figures pass.** Errors in mm (e = p_d - p from the true position), "
        "commands in T/m.",
        "",
        "| Figure | Run | Thesis reports | Metric | Ours | Target | Criterion | Check |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for i, r in table.items():
        for k, c in enumerate(r["checks"]):
            head = (f"{i}", r["title"], r["reported"]) if k == 0 else ("", "", "")
            ours = c["ours"] if isinstance(c["ours"], bool) else f"{c['ours']:.4g}"
            target = c["target"] if isinstance(c["target"], (bool, list)) else f"{c['target']:.4g}"
            lines.append(f"| {' | '.join(head)} | {c['metric']} | {ours} | {target} | {c['criterion']} | "
                         f"{'pass' if c['passed'] else '**FAIL**'} |")
    lines += ["", "## All metrics", "",
              "| Figure | transient peak | hold min | hold max | error min | error max | max abs u (mT/m) "
              "| rms u (mT/m) | TV(u) (T/m) | saturated | verdict |",
              "|---|---|---|---|---|---|---|---|---|---|---|"]
    for i, r in table.items():
        m = r["metrics"]
        lines.append(
            f"| {i} | {m['transient_peak_mm']:.3f} | {m['hold_min_mm']:.3f} | {m['hold_max_mm']:.3f} | "
            f"{m['error_min_mm']:.3f} | {m['error_max_mm']:.3f} | {m['max_abs_u'] * 1e3:.1f} | "
            f"{m['rms_u'] * 1e3:.1f} | {m['u_total_variation']:.3f} | {m['saturated_fraction']:.3f} | "
            f"{r['verdict']} |")
    lines += ["", "Notes:",
              "- Fig. 3-9 is the run of Fig. 3-10c with the thesis's K_aw = 30, which diverges under the "
              "written anti-windup law (errata 11); Fig. 3-10c uses K_aw = 2.",
              "- 3-4c: the thesis says 'almost 100 times'; the criterion used is at least 10 times.",
              "- 3-10c: with both anti-windups the bead no longer overshoots after the saturation; the "
              "remaining -error_min is the ordinary dip of the descent (about -0.08 mm, as in 3-5b). "
              "K_aw = 2 also reacts to the start-up saturation: the first transient is 0.59 mm instead of "
              "0.31 mm (3-8).", ""]
    return "\n".join(lines)


def reproduce(figures=None, out=None, progress=True):
    """Rebuild thesis figures, compare with the reported values and optionally write the outputs.

    Parameters
    ----------
    figures : list of str, optional
        Figure ids or groups (``["3-5b", "3-10"]``); default all.
    out : path-like, optional
        Directory for ``results.json``, ``results.md`` and one ``fig_<id>.png`` per figure.
    progress : bool
        Show a progress bar on stderr.

    Returns
    -------
    dict
        Figure id → evaluated row (``metrics``, ``checks``, ``verdict``, …).
    """
    from .plotting import plot_run, save_figure

    ids = _expand(figures)
    results = run_figures(ids, progress=progress)
    table = _evaluate(ids, results)
    if out is not None:
        os.makedirs(out, exist_ok=True)
        data = thesis_figures()
        for i in ids:
            row = _rows()[i]
            fig = plot_run(results[i], title=f"Fig. {i}: {row['title']}", kind=row["plot"])
            save_figure(fig, os.path.join(out, f"fig_{i}.png"))
        _io.write_json(os.path.join(out, "results.json"), {"source": data["source"], "figures": table})
        _io.write_text(os.path.join(out, "results.md"), results_markdown(table, data["source"]))
    return table
