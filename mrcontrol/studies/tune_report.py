"""The presentation of a gain tuning (:func:`mrcontrol.studies.tune.tune`): ``tuning.md``, and the files
``mrcontrol tune`` writes (``tuning.json``, ``tuning.md``, ``tuned.toml``).

The report reads only the result dict; the search lives in :mod:`mrcontrol.studies.tune`, which imports
the two constants the report quotes (:data:`WALL_GOAL`, :data:`TAIL_Z`) from here.
"""

from __future__ import annotations

import os
import re
from collections.abc import Mapping
from typing import Any

import numpy as np
from scipy.special import ndtri

from .. import _io
from .._format import markdown_table, num, percent
from ..presets import REFERENCE_SETS
from ..toml_text import scenario_toml
from ._seeds import seed_span

__all__ = ["WALL_GOAL", "TAIL_Z", "tuning_markdown", "write_tuning"]

#: The goal on the held-out seeds: at most this fraction of them touches the wall.
WALL_GOAL = 0.01
#: Standard deviations of the normal 99th percentile (``scipy.special.ndtri(0.99)``).
TAIL_Z = float(ndtri(0.99))


def _wall_sentence(v):
    n, hit = len(v["seeds"]), round(v["wall_contact_fraction"] * len(v["seeds"]))
    if v["meets_wall_goal"]:
        return (f"**Wall goal met:** {percent(v['wall_contact_fraction'])} of the held-out seeds ({hit} of {n}) "
                f"touch the wall (goal: at most {percent(WALL_GOAL)}).")
    div = f", {percent(v['diverged_fraction'])} diverge" if v["diverged_any"] else ""
    return (f"**WALL GOAL NOT MET:** {percent(v['wall_contact_fraction'])} of the held-out seeds ({hit} of {n}) "
            f"touch the wall{div}; the goal is at most {percent(WALL_GOAL)}.")


def _table(r):
    v = r["validation"]
    keys = list(r["gains"])
    rows = [("tuned", r["gains"], v)]
    if r.get("start") is not None:
        rows.append(("starting point", r["start"]["gains"], v["start"]))
    rows += [(name, REFERENCE_SETS.get(name, {}), m) for name, m in v["references"].items()]
    header = ["gains", *(k.split(".")[-1] for k in keys), "p95 peak (mm)", "p99 peak (mm)", "median peak (mm)",
              "median TV (T/m)", "median rms u (mT/m)", "saturated", "wall contact", "diverged"]
    return markdown_table(header, [
        [name, *(num(g.get(k, float("nan"))) for k in keys), num(m["p95_peak_abs_error_mm"]),
         num(m["p99_peak_abs_error_mm"]), num(m["median_peak_abs_error_mm"]), num(m["median_u_total_variation"]),
         num(m["median_rms_u"] * 1e3), num(m["median_saturated_fraction"]), percent(m["wall_contact_fraction"]),
         percent(m["diverged_fraction"])] for name, g, m in rows])


def _code(text):
    """``text`` as a markdown code span, fenced with more backticks than its longest run of them."""
    fence = "`" * (1 + max([0] + [len(m) for m in re.findall("`+", text)]))
    pad = " " if text[:1] in ("`", " ") or text[-1:] in ("`", " ") else ""
    return f"{fence}{pad}{text}{pad}{fence}"


def _start_notes(s):
    """How the search's start differs from the starting point as given, as a parenthesis (or "")."""
    notes, per_axis, moved = [], [], []
    for k, x in s["search_start"].items():
        given = s["gains"][k]
        if isinstance(given, (list, tuple)):
            per_axis.append(f"{k.split('.')[-1]} = {num(given)} -> {num(x)}")
        elif x != given:
            moved.append(f"{k.split('.')[-1]} = {num(given)} -> {num(x)}")
    if per_axis:
        notes.append(f"a per-axis gain by its mean: {', '.join(per_axis)}")
    if moved:
        notes.append(f"moved into the search bounds: {', '.join(moved)}")
    wide = [f"{k.split('.')[-1]} to [{num(lo)}, {num(hi)}]" for k, (lo, hi) in s.get("widened", {}).items()]
    if wide:
        notes.append(f"the default search bounds widened to hold them: {', '.join(wide)}")
    return f" ({'; '.join(notes)})" if notes else ""


def _origin(r):
    """Where the scenario and the start came from, and the TV bound with its origin (two paragraphs)."""
    s, t = r.get("start"), r["tuning_set"]
    if s is None:
        where = ("Scenario: the thesis's noise case (70 mT/m); the search started from Fig. 3-12b's gains, and "
                 "the rows Fig. 3-12a/b/c are the thesis's settings.")
    else:
        name = "the scenario given (no file named)" if s["file"] is None else _code(s["file"])
        where = (f"Scenario: {name}. Its own settings are the **starting point**: the search started from "
                 f"them{_start_notes(s)}, and the row *starting point* is the scenario as given, on the same "
                 "held-out seeds; the rows Fig. 3-12a/b/c are the thesis's gains on this scenario.")
    frm = t.get("tv_bound_from", "Fig. 3-12b")
    bound = f"**TV bound:** median u_total_variation <= {num(t['tv_bound'])} T/m on the tuning seeds: "
    if frm == "tv_bound":
        bound += "given (`--tv-bound`, `tv_bound`)."
    elif frm == "starting point":
        bound += "the starting point's own median there (the scenario as given)."
    else:
        bound += "Fig. 3-12b's median there (the thesis's setting; no scenario file was given)."
    return [where, "", bound]


def _verdict(r):
    """The result against its yardstick on the held-out seeds: the starting point if any, else Fig. 3-12b.

    Differences within 1e-9 (relative) count as none: the search sees its start through its own (log)
    scaling, a few ulps off, and the same gains can differ in the last bits between members of one batch.
    """
    v, s = r["validation"], r.get("start")
    b, name = (v["start"], "the starting point") if s else (v["references"]["Fig. 3-12b"], "Fig. 3-12b")
    better = b["p95_peak_abs_error_mm"] - v["p95_peak_abs_error_mm"]
    better = 0.0 if abs(better) <= 1e-9 * abs(b["p95_peak_abs_error_mm"]) else better
    ratio = b["median_u_total_variation"] / v["median_u_total_variation"]
    ratio = 1.0 if abs(ratio - 1.0) <= 1e-9 else ratio
    gain = "equal" if better == 0 else f"{num(abs(better))} mm {'better' if better > 0 else 'worse'}"
    calm = ("equal" if ratio == 1 else f"{num(ratio)}x lower" if ratio > 1 else f"{num(1 / ratio)}x higher")
    kept = ("The search kept the starting point (to 9 digits): no other candidate scored better on the tuning "
            "seeds. " if _kept(r) else "")
    return (f"{kept}Against {name} on the same held-out seeds: p95 peak {num(v['p95_peak_abs_error_mm'])} vs "
            f"{num(b['p95_peak_abs_error_mm'])} mm ({gain}), chattering {calm}, "
            f"wall contact {percent(v['wall_contact_fraction'])} vs {percent(b['wall_contact_fraction'])}. "
            f"**{'At least as good on both.' if better >= 0 and ratio >= 1 else 'Not better on both.'}**")


def _kept(r):
    """Whether the tuned gains are the starting point's as given (to 9 digits)."""
    s = r.get("start")
    if s is None or s["search_start"] != s["gains"] or set(r["gains"]) != set(s["gains"]):
        return False
    return all(np.isclose(x, s["gains"][k], rtol=1e-9, atol=0) for k, x in r["gains"].items())


def tuning_markdown(r: Mapping[str, Any]) -> str:
    """The ``tuning.md`` text of a :func:`~mrcontrol.studies.tune.tune` result: held-out numbers only.

    It names the scenario file (if any), says which TV bound the search kept and where it came from, and
    judges the result against the starting point (the scenario as given) or, without one, Fig. 3-12b.

    Parameters
    ----------
    r : dict
        A result of :func:`~mrcontrol.studies.tune.tune`.

    Returns
    -------
    str
    """
    v, t, d = r["validation"], r["tuning_set"], r["dynamics"]
    gains = ", ".join(f"{k.split('.')[-1]} = {num(x)}" for k, x in r["gains"].items())
    lines = [
        "# mrcontrol tune", "", *_origin(r), "",
        f"Tuned on {len(t['seeds'])} seeds ({seed_span(t['seeds'])}); **every number below is on "
        f"{len(v['seeds'])} held-out seeds ({seed_span(v['seeds'])}) the search never saw**, the thesis's "
        "sets included.", "",
        f"The search minimised the tuning seeds' normal 99th percentile of the peak |e| (mean + {num(TAIL_Z)} sd) "
        f"subject to no divergence, no wall contact, a normal 1st percentile of the wall clearance of at least "
        f"{num(r['wall_margin_mm'])} mm and median u_total_variation <= {num(t['tv_bound'])} T/m "
        f"({r['evaluations']} candidate gain sets, each on every tuning seed).", "",
        _wall_sentence(v), "",
        f"Tuned gains: {gains}; desired dynamics s^2 + K_d s + K_p with zeta = {num(d['damping_ratio'])}, "
        f"omega_n = {num(d['natural_frequency_rad_s'])} rad/s.", "",
    ]
    return "\n".join(lines + _table(r) + ["", _verdict(r), ""])


def write_tuning(r: Mapping[str, Any], out: str | os.PathLike[str]) -> dict[str, str]:
    """Write ``tuning.json``, ``tuning.md`` and ``tuned.toml`` (the tuned scenario) into ``out``.

    Parameters
    ----------
    r : dict
        A result of :func:`~mrcontrol.studies.tune.tune`.
    out : path-like
        The directory to write into (made if missing).

    Returns
    -------
    dict
        ``json``, ``md`` and ``toml``: the paths written.
    """
    os.makedirs(out, exist_ok=True)
    paths = {"json": os.path.join(out, "tuning.json"), "md": os.path.join(out, "tuning.md"),
             "toml": os.path.join(out, "tuned.toml")}
    _io.write_json(paths["json"], r)
    _io.write_text(paths["md"], tuning_markdown(r))
    _io.write_text(paths["toml"], scenario_toml(r["scenario"],
                                                header="mrcontrol scenario (SI units), written by mrcontrol tune"))
    return paths
