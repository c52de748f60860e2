"""The Pareto frontier of the filter placements under noise: tracking tail against chattering.

:func:`frontier` tunes, for every filter placement and every cap on the tracking tail, the controller's
gains (Ḡ, K_tsm, γ, λ, K_d, K_p) and the placement's filter knob (``filter.time_constant`` T_c for the
low-pass and differentiator placements, ``filter.process_noise`` q for the Kalman estimator and the
disturbance observer, whose ``filter.prior`` is held fixed per run) on the *tuning seeds*, to minimise the
median ``u_total_variation`` (Σ|Δu*|, T/m, the chattering) subject to the 95th percentile of
``peak_abs_error_mm`` staying under the cap and no divergence. The search is :mod:`.tune`'s
(``differential_evolution`` over batched runs, constraints as graded penalties); only the score differs.
The best set of each cap's search is then re-scored against every cap of its placement, so a looser cap
never keeps a worse set than a tighter one found.

Every tuned point, the thesis's sets (:data:`~mrcontrol.presets.THESIS_SETTINGS`, Figs. 3-15a, 3-15b,
3-17a, 3-18c) and the baseline (Fig. 3-12b, no filter) are then judged on a *disjoint held-out* set of at
least :data:`MIN_HELD_OUT` seeds the search never saw. Per point the result gives the held-out 95th
percentile of the peak |e| (mm), the wall-contact fraction (max |e| >= 0.7 mm), the median TV, the TV cut
against the baseline on the same seeds (baseline median TV / the point's) and whether the point is
Pareto-optimal among all points (:func:`pareto_flags`) and among its placement's own.

Cost: a search runs about ``budget`` candidate sets, each on every tuning seed, so a run simulates about
``placements × caps × budget × tuning seeds`` members of 5 s plus ``points × held-out seeds`` to judge.
The default (7 placements, 4 caps, a budget of 200, 20 tuning and 200 held-out seeds: ~100 000 members)
took 4.5 minutes on two shared cores; ``mrcontrol compare-filters --frontier`` writes
:func:`write_frontier`'s files.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence, Sized
from typing import Any

import numpy as np
from tqdm.auto import tqdm

from .. import _validate as _v
from ..blocks.filter_section import PRIORS
from ..errors import ParameterError
from ..limits import MAX_BUDGET, MAX_CAPS, MAX_SEARCH_SEED, MIN_HELD_OUT
from ..presets import BASELINE_SETTINGS, NOISE_SCENARIO, NOISE_SCENARIO_LABEL, THESIS_SETTINGS
from ..scenario import Scenario
from .filter_comparison import check_placements
from .frontier_report import WALL_MM, frontier_csv, frontier_markdown, pareto_lines, plot_frontier, write_frontier
from .tune import DEFAULT_BOUNDS, PENALTY, evaluate_gains, search_gains, seed_sets

__all__ = ["DEFAULT_CAPS", "MIN_HELD_OUT", "FILTER_BOUNDS", "FIXED_SETTINGS", "POPSIZE", "WALL_MM",
           "pareto_flags", "frontier_seeds", "frontier", "frontier_markdown", "frontier_csv", "plot_frontier",
           "pareto_lines", "write_frontier", "check_budget"]

#: Default caps (mm) on the tuning seeds' 95th-percentile peak |e|: one tuned point per cap and placement.
DEFAULT_CAPS = (0.45, 0.55, 0.65, 0.75)
# MIN_HELD_OUT, the fewest held-out seeds frontier accepts, has its home in mrcontrol.limits.
# WALL_MM, the wall (mm), has its home in .frontier_report, which draws it; the presentation
# (frontier_markdown, frontier_csv, plot_frontier, pareto_lines, write_frontier) lives there too.
#: The filter knob each placement searches beside the gains, and its bounds (T_c in s; q in m²/s⁵); the
#: observer also narrows two gains.
FILTER_BOUNDS = {
    "none": {}, "feedback": {"filter.time_constant": (5e-4, 0.05)},
    "command": {"filter.time_constant": (5e-4, 0.05)}, "velocity": {"filter.time_constant": (5e-4, 0.05)},
    "acceleration": {"filter.time_constant": (5e-4, 0.05)}, "kalman": {"filter.process_noise": (1e2, 1e7)},
    # the observer's q is the rate of its disturbance, far slower than the Kalman block's jerk; its Ḡ
    # (b̄ = 1/Ḡ) ranges over the bead's m/(V M) = 0.0041, and its law takes stiffer K_p
    "observer": {"filter.process_noise": (1e-2, 1e3), "controller.Gbar": (1e-3, 8e-3),
                 "controller.Kp": (10.0, 6400.0)},
}
#: Settings held fixed while a placement is searched: the estimators feed the law the current sample's
#: acceleration estimate (as the tuned Kalman sets of :data:`~mrcontrol.presets.TUNED_SETTINGS` do).
FIXED_SETTINGS = {"kalman": {"controller.acceleration_estimate": "central"},
                  "observer": {"controller.acceleration_estimate": "central", "controller.tdc_antiwindup": True}}
#: ``differential_evolution``'s population multiplier (population = POPSIZE × searched keys), at most.
POPSIZE = 5


def pareto_flags(p95: Sequence[float], tv: Sequence[float]) -> list[bool]:
    """Which points are Pareto-optimal: no other point has both a lower p95 peak and a lower median TV.

    Parameters
    ----------
    p95 : sequence of float
        95th-percentile peak |e| of each point, mm.
    tv : sequence of float
        Median ``u_total_variation`` of each point, T/m.

    Returns
    -------
    list of bool
        A point with a non-finite value is never optimal and dominates nothing.

    Examples
    --------
    >>> pareto_flags([0.5, 0.6, 0.7, 0.6], [30.0, 20.0, 25.0, 20.0])
    [True, True, False, True]
    """
    a, b = np.asarray(p95, dtype=float), np.asarray(tv, dtype=float)
    if a.shape != b.shape or a.ndim != 1:
        raise ParameterError(f"p95 and tv: must be two sequences of the same length ({a.shape} vs {b.shape})")
    ok = np.isfinite(a) & np.isfinite(b)
    return [bool(ok[i] and not np.any(ok & (a < a[i]) & (b < b[i]))) for i in range(a.size)]


def _check_caps(caps):
    if isinstance(caps, Sized) and not isinstance(caps, str) and len(caps) > MAX_CAPS:
        raise ParameterError(f"caps: {len(caps)} caps; at most {MAX_CAPS} (mrcontrol.limits.MAX_CAPS; one search "
                             "per cap and placement)")
    try:
        caps = [float(c) for c in caps]
    except (TypeError, ValueError):
        raise ParameterError(f"caps = {caps!r}: must be a sequence of peak caps in mm") from None
    if not caps or not all(0 < c < math.inf for c in caps) or len(set(caps)) != len(caps):
        raise ParameterError(f"caps = {caps!r}: must be distinct finite numbers > 0 (mm), at least one")
    if len(caps) > MAX_CAPS:                  # an iterator, counted once read
        raise ParameterError(f"caps: {len(caps)} caps; at most {MAX_CAPS} (mrcontrol.limits.MAX_CAPS)")
    return sorted(caps)


def check_budget(budget: int, name: str = "budget") -> int:
    """``budget``, candidate sets per search, checked: an integer from 1 to
    :data:`~mrcontrol.limits.MAX_BUDGET`.

    Parameters
    ----------
    budget : int
        The count to check.
    name : str
        What to call it in the error (``--budget`` from the command line).

    Returns
    -------
    int

    Raises
    ------
    ParameterError
        Naming ``name``, the value and the range.
    """
    if isinstance(budget, bool) or not isinstance(budget, int) or not 1 <= budget <= MAX_BUDGET:
        raise ParameterError(f"{name} = {budget!r}: must be an integer >= 1 and <= {MAX_BUDGET} "
                             "(mrcontrol.limits.MAX_BUDGET; candidate sets per search)")
    return budget


def _check_seed(seed, caps):
    """The searches' seed: cap j's search uses ``seed + j``, all within numpy's RandomState seeds."""
    _v.integer("seed", seed, ge=0, le=MAX_SEARCH_SEED - len(caps) + 1)
    return seed


def frontier_seeds(tuning_seeds: int | Sequence[int], held_out_seeds: int | Sequence[int],
                   names: tuple[str, str] = ("tuning_seeds", "held_out_seeds"), *,
                   _min_held_out: int = MIN_HELD_OUT) -> tuple[list[int], list[int]]:
    """The tuning and held-out seed lists of :func:`frontier`, checked: valid, disjoint, enough held out.

    Parameters
    ----------
    tuning_seeds : int or sequence of int
        A count N means 0 … N-1.
    held_out_seeds : int or sequence of int
        A count N means 1000 … 999 + N; at least :data:`MIN_HELD_OUT` seeds.
    names : tuple of str
        The option names the error messages use (the command line passes its flags).
    _min_held_out : int
        Private, for tests only: the fewest held-out seeds accepted.

    Returns
    -------
    tuple of list of int

    Raises
    ------
    ParameterError
        For a bad seed, overlapping sets, or fewer than the required held-out seeds.

    Examples
    --------
    >>> tuning, held = frontier_seeds(3, 200)
    >>> tuning, held[0], held[-1]
    ([0, 1, 2], 1000, 1199)
    """
    tuning, held = seed_sets(tuning_seeds, held_out_seeds, names=names)
    if len(held) < _min_held_out:
        raise ParameterError(f"{names[1]} = {len(held)} seeds: at least {_min_held_out} held-out seeds are needed "
                             "to judge the tail and the wall-contact rate")
    return tuning, held


def _plan(budget, n_keys):
    """``(popsize, maxiter)`` of a search of ``n_keys`` keys spending about ``budget`` candidates."""
    popsize = max(1, min(POPSIZE, budget // n_keys))
    return popsize, max(0, budget // max(5, popsize * n_keys) - 1)


def _cap_score(r, cap, base_tv):
    """Median TV relative to ``base_tv``, plus graded penalties for divergence and a p95 at or over ``cap``."""
    p95 = r["p95_peak_abs_error_mm"]
    if not math.isfinite(p95) or not math.isfinite(r["median_u_total_variation"]):
        return 10 * PENALTY
    s = r["median_u_total_variation"] / base_tv
    if r["diverged_fraction"] > 0:
        s += PENALTY * (1.0 + r["diverged_fraction"])
    if p95 >= cap:
        s += PENALTY * (0.1 + min(p95 / cap - 1.0, 10.0))
    return s


def _fixed(scenario, placement, prior):
    fixed = {"filter.placement": placement, **FIXED_SETTINGS.get(placement, {})}
    if placement == "observer":
        fixed["filter.prior"] = prior
    return fixed, scenario.updated(fixed)


def _pick(cands, metrics, cap):
    """Index of the feasible candidate with the least median TV, else the one with the least p95."""
    ok = [i for i, m in enumerate(metrics) if m["p95_peak_abs_error_mm"] < cap and m["diverged_fraction"] == 0]
    if ok:
        return min(ok, key=lambda i: metrics[i]["median_u_total_variation"]), True
    return min(range(len(cands)), key=lambda i: metrics[i]["p95_peak_abs_error_mm"]), False


def _tune_placement(scenario, placement, caps, tuning, budget, base_tv, plan, seed, bar, prior):
    """One search per cap on the tuning seeds; each cap keeps the best of the searches' results."""
    fixed, sc = _fixed(scenario, placement, prior)
    bounds = {**DEFAULT_BOUNDS, **FILTER_BOUNDS[placement]}
    popsize, maxiter = plan
    cands, evaluations = [], 0
    for j, cap in enumerate(caps):
        bar.set_postfix_str(f"{placement}, cap {cap:g} mm")
        start = bar.n
        gains, _, n = search_gains(sc, tuning, bounds, lambda r, c=cap: _cap_score(r, c, base_tv), maxiter, popsize,
                              seed + j, bar)
        bar.update(start + maxiter - bar.n)
        cands.append({**fixed, **gains})
        evaluations += n
    metrics = evaluate_gains(sc, cands, tuning)
    bar.update(1)
    points = []
    for cap in caps:
        i, feasible = _pick(cands, metrics, cap)
        m = metrics[i]
        points.append({"label": f"{placement} cap {cap:g} mm", "kind": "tuned", "placement": placement,
                       "cap_mm": cap, "source": f"tuned on the tuning seeds, p95 peak < {cap:g} mm",
                       "settings": cands[i], "tuning": {"p95_peak_mm": m["p95_peak_abs_error_mm"],
                                                        "median_tv": m["median_u_total_variation"],
                                                        "wall_contact_fraction": m["wall_contact_fraction"],
                                                        "feasible": feasible}})
    return points, evaluations


def _reference_points():
    """The baseline (Fig. 3-12b, no filter) and the thesis's set of every other placement."""
    def settings(s):
        return {k: v for k, v in s.items() if k != "source"}
    pts = [{"label": "baseline (Fig. 3-12b)", "kind": "baseline", "placement": "none", "cap_mm": None,
            "source": BASELINE_SETTINGS["source"], "settings": settings(BASELINE_SETTINGS), "tuning": None}]
    for p, s in THESIS_SETTINGS.items():
        if s is not BASELINE_SETTINGS:
            fig = s["source"].split("(")[0].replace("thesis ", "").strip()
            pts.append({"label": f"thesis {p} ({fig})", "kind": "thesis", "placement": p, "cap_mm": None,
                        "source": s["source"], "settings": settings(s), "tuning": None})
    return pts


def _judge(scenario, points, held):
    """Held-out metrics of every point: one batched run per structure, each distinct set run once."""
    def struct(s):
        return tuple(sorted((k, repr(v)) for k, v in s.items() if isinstance(v, (str, bool))))
    unique = {}
    for pt in points:
        unique.setdefault(repr(sorted(pt["settings"].items(), key=lambda kv: kv[0])), pt["settings"])
    groups = {}
    for key, s in unique.items():
        groups.setdefault(struct(s), []).append(key)
    found = {}
    for keys in groups.values():
        found.update(zip(keys, evaluate_gains(scenario, [unique[k] for k in keys], held)))
    return [found[repr(sorted(pt["settings"].items(), key=lambda kv: kv[0]))] for pt in points]


def _rows(points, metrics):
    """The judged points with their held-out numbers, the TV cut and both Pareto flags."""
    base = metrics[next(i for i, p in enumerate(points) if p["kind"] == "baseline")]
    base_tv = base["median_u_total_variation"]
    rows = []
    for pt, m in zip(points, metrics):
        tv = m["median_u_total_variation"]
        rows.append({**pt, "p95_peak_mm": m["p95_peak_abs_error_mm"], "median_peak_mm": m["median_peak_abs_error_mm"],
                     "wall_contact_fraction": m["wall_contact_fraction"], "diverged_fraction": m["diverged_fraction"],
                     "median_tv": tv, "tv_cut": base_tv / tv if tv > 0 and math.isfinite(tv) else float("nan")})
    flags = pareto_flags([r["p95_peak_mm"] for r in rows], [r["median_tv"] for r in rows])
    for r, f in zip(rows, flags):
        r["pareto"] = f
    fronts = {}
    for p in dict.fromkeys(r["placement"] for r in rows):
        idx = [i for i, r in enumerate(rows) if r["placement"] == p]
        own = pareto_flags([rows[i]["p95_peak_mm"] for i in idx], [rows[i]["median_tv"] for i in idx])
        for i, f in zip(idx, own):
            rows[i]["pareto_in_placement"] = f
        fronts[p] = sorted((rows[i]["label"] for i, f in zip(idx, own) if f),
                           key=lambda lbl: next(r["median_tv"] for r in rows if r["label"] == lbl))
    return rows, fronts, base


def frontier(scenario: Scenario | None = None, placements: Sequence[str] | None = None,
             tuning_seeds: int | Sequence[int] = 20, held_out_seeds: int | Sequence[int] = MIN_HELD_OUT,
             caps: Sequence[float] = DEFAULT_CAPS, budget: int = 200, progress: bool = True, *,
             observer_prior: str = "none", seed: int = 0, label: str | None = None,
             _min_held_out: int = MIN_HELD_OUT) -> dict[str, Any]:
    """Tune every placement per cap on the tuning seeds; judge them, the thesis's sets and the baseline on
    disjoint held-out seeds.

    Parameters
    ----------
    scenario : Scenario, optional
        The noisy scenario; default :data:`~mrcontrol.presets.NOISE_SCENARIO` (Fig. 3-12b: uniform
        ±0.1 mm, u_max = 70 mT/m). Its seed is replaced by each seed.
    placements : sequence of str, optional
        Placements to tune (default all of :data:`~mrcontrol.placements.PLACEMENTS`).
    tuning_seeds : int or sequence of int
        Seeds every candidate runs on (a count N means 0 … N-1).
    held_out_seeds : int or sequence of int
        Seeds every point is judged on, none of ``tuning_seeds``, at least :data:`MIN_HELD_OUT` (a count
        N means 1000 … 999 + N).
    caps : sequence of float
        Caps on the tuning seeds' 95th-percentile peak |e|, mm (> 0); at most :data:`~mrcontrol.limits.MAX_CAPS`.
    budget : int
        Candidate gain sets per search (one search per placement and cap, each set on every tuning seed),
        1 to :data:`~mrcontrol.limits.MAX_BUDGET`.
    progress : bool
        Show a progress bar on stderr.
    observer_prior : {"none", "model"}
        ``filter.prior`` of the ``observer`` placement, held fixed.
    seed : int
        Random seed of the searches (cap j of a placement uses ``seed + j``, at most
        :data:`~mrcontrol.limits.MAX_SEARCH_SEED`).
    label : str, optional
        How the report names the scenario, e.g. its file name (default :data:`NOISE_SCENARIO_LABEL` for
        the default scenario, ``"(unnamed)"`` otherwise).
    _min_held_out : int
        Private, for tests only: the fewest held-out seeds accepted (default :data:`MIN_HELD_OUT`).

    Returns
    -------
    dict
        ``points`` (per judged point: ``label``, ``kind`` (tuned, thesis or baseline), ``placement``,
        ``cap_mm``, ``source``, ``settings``, ``tuning`` (the tuning seeds' p95, median TV and whether the
        cap was met there; None for the references), ``p95_peak_mm``, ``median_peak_mm``,
        ``wall_contact_fraction``, ``diverged_fraction``, ``median_tv`` (T/m), ``tv_cut``, ``pareto``,
        ``pareto_in_placement``), ``fronts`` (placement → labels on its own front, by TV), ``baseline``
        (its held-out metrics), ``tuning_seeds``, ``held_out_seeds``, ``caps_mm``, ``budget``,
        ``observer_prior``, ``evaluations``, ``scenario``, ``scenario_label`` and ``runtime_s``.

    Raises
    ------
    ParameterError
        For overlapping or too few seeds, a bad cap, budget, placement or prior.
    """
    t0 = time.perf_counter()
    if scenario is not None and not isinstance(scenario, Scenario):
        raise ParameterError(f"scenario = {scenario!r}: must be a Scenario")
    base_sc = NOISE_SCENARIO if scenario is None else scenario
    run, caps, budget = check_placements(placements), _check_caps(caps), check_budget(budget)
    _v.choice("observer_prior", observer_prior, PRIORS)
    _check_seed(seed, caps)
    _v.boolean("progress", progress)
    if label is not None and (not isinstance(label, str) or not label.strip()):
        raise ParameterError(f"label = {label!r}: must be a non-empty string naming the scenario")
    tuning, held = frontier_seeds(tuning_seeds, held_out_seeds, _min_held_out=_min_held_out)
    refs = _reference_points()
    base_tv = evaluate_gains(base_sc, [refs[0]["settings"]], tuning)[0]["median_u_total_variation"]
    plans = {p: _plan(budget, len(DEFAULT_BOUNDS) + len(FILTER_BOUNDS[p])) for p in run}
    total = sum(len(caps) * plans[p][1] + 1 for p in run) + 1
    points, evaluations = [], 0
    with tqdm(total=total, desc="frontier", unit="gen", disable=not progress, leave=False) as bar:
        for p in run:
            pts, n = _tune_placement(base_sc, p, caps, tuning, budget, base_tv, plans[p], seed, bar, observer_prior)
            points += pts
            evaluations += n
        bar.set_postfix_str("held-out seeds")
        rows, fronts, base = _rows(points + refs, _judge(base_sc, points + refs, held))
        bar.update(1)
    if label is None:
        label = NOISE_SCENARIO_LABEL if scenario is None else "(unnamed)"
    return {"points": rows, "fronts": fronts, "baseline": base, "tuning_seeds": tuning, "held_out_seeds": held,
            "caps_mm": caps, "budget": budget, "observer_prior": observer_prior, "evaluations": evaluations,
            "scenario": base_sc.to_dict(), "scenario_label": label, "runtime_s": time.perf_counter() - t0}
