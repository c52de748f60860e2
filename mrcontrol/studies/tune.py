"""Automatic gain tuning: ``scipy.optimize.differential_evolution`` over batched evaluations.

The thesis tuned its gains by hand (§2.4.2). :func:`tune` searches Ḡ, K_tsm, γ, λ, K_d and K_p on one set
of noise seeds (the *tuning set*) to minimise the tail of ``peak_abs_error_mm``, estimated as a normal
99th percentile (mean + 2.326 standard deviations over the seeds), subject to no divergence, no wall
contact, a normal 1st percentile of the wall clearance (mean - 2.326 sd) of at least ``wall_margin_mm``,
and a bound on the median ``u_total_variation`` (the chattering); the actuator limit is the scenario's
saturation. A fitted percentile uses every seed, so unlike the maximum or the 95th percentile of 20 seeds
it cannot be won by a gain set that is merely lucky on the two or three worst of them. Each generation of
the search is one batched run: every candidate × every tuning seed. Constraints enter as penalties, graded
by how far they are violated, so an infeasible candidate always scores worse than a feasible one.

The result is then judged, with the thesis's reference sets beside it, on a disjoint *held-out* set of
seeds (default 1000 … 1999) that the search never saw; those are the numbers the summary quotes. A scenario
given (``mrcontrol tune FILE``) is its own *starting point*: the search starts from its settings, the
default TV bound is its median on the tuning seeds, and it is judged on the held-out seeds beside the
result, which the report compares with it. Without one, the start and the bound are Fig. 3-12b's.

The report (``tuning.md`` and the files ``mrcontrol tune`` writes) lives in
:mod:`mrcontrol.studies.tune_report`; :func:`tuning_markdown` and :func:`write_tuning` import from here too.
"""

from __future__ import annotations

import os
import unicodedata
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np
from scipy.optimize import differential_evolution
from tqdm.auto import tqdm

from .. import _io
from .. import _validate as _v
from ..batch import simulate_batch
from ..errors import ParameterError
from ..limits import MAX_MAXITER, MAX_POPSIZE, MAX_SEARCH_SEED
from ..presets import NOISE_CASE, REFERENCE_SETS
from ..scenario import Scenario
from ..toml_text import scenario_toml
from ._seeds import batch_members, seed_list, seed_span
from ._stats import percentiles
from .linear_analysis import desired_dynamics
from .tune_report import TAIL_Z, WALL_GOAL, tuning_markdown, write_tuning

__all__ = ["TUNED_KEYS", "DEFAULT_BOUNDS", "LOG_KEYS", "REFERENCE_SETS", "VALIDATION_START", "WALL_GOAL",
           "WALL_MARGIN_MM", "TAIL_Z", "BATCH_MEMBERS", "check_search", "evaluate_gains", "search_gains", "seed_sets",
           "tune", "tuning_markdown", "scenario_toml", "write_tuning"]

#: The gains the search varies, as dotted scenario keys.
TUNED_KEYS = ("controller.Gbar", "controller.Ktsm", "controller.gamma", "controller.lam", "controller.Kd",
              "controller.Kp", "filter.time_constant", "filter.process_noise")
#: Search bounds of each tuned key.
DEFAULT_BOUNDS = {"controller.Gbar": (5e-5, 3e-3), "controller.Ktsm": (0.0, 800.0),
                  "controller.gamma": (0.2, 0.95), "controller.lam": (1.0, 200.0),
                  "controller.Kd": (5.0, 80.0), "controller.Kp": (10.0, 1600.0)}
#: Keys searched on a logarithmic scale (positive gains spanning decades).
LOG_KEYS = ("controller.Gbar", "controller.lam", "controller.Kd", "controller.Kp", "filter.time_constant",
            "filter.process_noise")
PENALTY = 100.0
#: Most members in one batched run (bounds the memory of the recorded signals, ~60 kB per 5 s member);
#: fewer for long runs, whose batches keep within :data:`~mrcontrol.limits.MAX_BATCH_BYTES`.
BATCH_MEMBERS = 1500
#: First held-out seed when the validation set is given as a count.
VALIDATION_START = 1000
#: Default margin (mm) the tuning seeds' normal 1st percentile of the wall clearance must keep.
WALL_MARGIN_MM = 0.02


def seed_sets(seeds: int | Sequence[int], validation_seeds: int | Sequence[int],
              names: tuple[str, str] = ("seeds", "validation_seeds")) -> tuple[list[int], list[int]]:
    """The tuning and held-out seed lists, checked to be valid and disjoint.

    Parameters
    ----------
    seeds : int or sequence of int
        Tuning seeds; a count N means 0 … N-1.
    validation_seeds : int or sequence of int
        Held-out seeds; a count N means :data:`VALIDATION_START` … VALIDATION_START + N - 1.
    names : tuple of str
        The option names the error messages use (the command line passes its flags).

    Returns
    -------
    tuple of list of int

    Raises
    ------
    ParameterError
        For a count below 1, a negative or repeated seed, or a held-out set that shares a seed with the
        tuning set.

    Examples
    --------
    >>> seed_sets(3, 2)
    ([0, 1, 2], [1000, 1001])
    """
    tuning = list(seed_list(seeds, names[0]))
    held = list(seed_list(validation_seeds, names[1], start=VALIDATION_START))
    common = sorted(set(tuning) & set(held))
    if common:
        raise ParameterError(
            f"{names[1]} = {seed_span(held)}: overlaps the tuning seeds {names[0]} = {seed_span(tuning)} in "
            f"{len(common)} seed(s) (first {common[0]}); the held-out seeds must all lie outside "
            f"{seed_span(tuning)}")
    return tuning, held


def evaluate_gains(scenario: Scenario, gain_sets: Sequence[Mapping[str, Any]],
                   seeds: int | Sequence[int]) -> list[dict[str, Any]]:
    """Metrics of each gain set over the seeds, from one batched run.

    Parameters
    ----------
    scenario : Scenario
        The scenario the gains are applied to.
    gain_sets : sequence of dict
        Gain sets, each dotted scenario key → value.
    seeds : int or sequence of int
        Noise seeds every gain set runs on (a count N means 0 … N-1; at most
        :data:`~mrcontrol.limits.MAX_SEEDS`).

    Returns
    -------
    list of dict
        Per gain set: ``p95_peak_abs_error_mm``, ``p99_peak_abs_error_mm``, ``max_peak_abs_error_mm``,
        ``median_peak_abs_error_mm``, ``min_wall_clearance_mm`` (the least over the seeds),
        ``tail_peak_abs_error_mm`` and ``tail_wall_clearance_mm`` (mean ± :data:`TAIL_Z` sample standard
        deviations over the finite values: the normal 99th and 1st percentiles),
        ``median_u_total_variation``, ``median_rms_u``, ``median_saturated_fraction``,
        ``wall_contact_fraction``, ``diverged_fraction``, ``diverged_any``, ``wall_contact_any``.
    """
    seeds = seed_list(seeds)
    bases = [scenario.updated(g) for g in gain_sets]          # every gain set checked before any run
    S, size = len(seeds), min(BATCH_MEMBERS, batch_members(scenario))
    total, out, held = len(bases) * S, [], None
    for i in range(0, total, size):       # members are made per batch, and summarised per gain set
        batch = [bases[j // S].updated({"simulation.seed": int(seeds[j % S])}) for j in range(i, min(i + size, total))]
        m = {k: np.atleast_1d(np.asarray(v)) for k, v in simulate_batch(batch).metrics.items()}
        held = m if held is None else {k: np.concatenate([held[k], m[k]]) for k in m}
        while len(held["diverged"]) >= S:
            out.append(_summary({k: v[:S] for k, v in held.items()}))
            held = {k: v[S:] for k, v in held.items()}
    return out


def _summary(m):
    peak = np.asarray(m["peak_abs_error_mm"], dtype=float)
    clear = np.asarray(m["min_wall_clearance_mm"], dtype=float)
    p50, p95, p99, p100 = percentiles(peak, (50, 95, 99, 100), empty=float("inf"))
    wall, div = np.asarray(m["wall_contact"], bool), np.asarray(m["diverged"], bool)
    return {
        "tail_peak_abs_error_mm": _tail(peak, +1), "tail_wall_clearance_mm": _tail(clear, -1),
        "p95_peak_abs_error_mm": p95, "p99_peak_abs_error_mm": p99, "max_peak_abs_error_mm": p100,
        "median_peak_abs_error_mm": p50,
        "min_wall_clearance_mm": float(np.nanmin(clear)) if np.isfinite(clear).any() else float("-inf"),
        "median_u_total_variation": float(np.median(m["u_total_variation"])),
        "median_rms_u": float(np.median(m["rms_u"])),
        "median_saturated_fraction": float(np.median(m["saturated_fraction"])),
        "wall_contact_fraction": float(np.mean(wall)), "diverged_fraction": float(np.mean(div)),
        "diverged_any": bool(np.any(div)), "wall_contact_any": bool(np.any(wall)),
    }


def _tail(x, sign):
    x = x[np.isfinite(x)]
    if not x.size:
        return sign * float("inf")
    sd = float(np.std(x, ddof=1)) if x.size > 1 else 0.0
    return float(np.mean(x)) + sign * TAIL_Z * sd


def _score(r, tv_bound, wall_margin_mm=WALL_MARGIN_MM):
    """The search's objective: the normal p99 of the peak (mm) plus graded penalties for each violated
    constraint.

    Divergence on any seed costs ``PENALTY * (1 + fraction)``; wall contact on any seed, or a normal 1st
    percentile of the wall clearance below ``wall_margin_mm``, costs ``PENALTY * (0.1 + shortfall in mm +
    wall-contact fraction)``; a median chattering above ``tv_bound`` costs ``PENALTY * (0.1 + relative
    excess)``.
    """
    s = r["tail_peak_abs_error_mm"]
    if not np.isfinite(s):
        return 10 * PENALTY
    if r["diverged_fraction"] > 0:
        s += PENALTY * (1.0 + r["diverged_fraction"])
    shortfall = wall_margin_mm - r["tail_wall_clearance_mm"]
    if shortfall > 0 or r["wall_contact_fraction"] > 0:
        s += PENALTY * (0.1 + min(max(shortfall, 0.0), 10.0) + r["wall_contact_fraction"])
    excess = r["median_u_total_variation"] / tv_bound - 1.0
    if excess > 0:                       # any violation costs more than any feasible candidate
        s += PENALTY * (0.1 + excess)
    return s


def _check_bounds(bounds):
    bounds = dict(DEFAULT_BOUNDS if bounds is None else bounds)
    for k, (lo, hi) in bounds.items():
        if k not in TUNED_KEYS:
            raise ParameterError(f"bounds: {k!r} is not tunable; tunable keys are {', '.join(TUNED_KEYS)}")
        if not lo < hi:
            raise ParameterError(f"bounds[{k!r}] = ({lo}, {hi}): low must be below high")
    return bounds


def _check_margin(margin):
    if isinstance(margin, bool) or not isinstance(margin, (int, float)) or not 0 <= margin < float("inf"):
        raise ParameterError(f"wall_margin_mm = {margin!r}: must be a finite number >= 0 (mm)")
    return float(margin)


def search_gains(scenario: Scenario, seeds: Sequence[int], bounds: Mapping[str, tuple[float, float]],
                 score: Callable[[dict[str, Any]], float], maxiter: int, popsize: int, seed: int, bar: tqdm,
                 start: Mapping[str, Any] | None = None) -> tuple[dict[str, Any], float, int]:
    """Run scipy's ``differential_evolution`` over ``bounds`` from ``start``, each generation one batched
    run of every candidate on every seed (:func:`evaluate_gains`).

    Parameters
    ----------
    scenario : Scenario
        The scenario the candidates change.
    seeds : sequence of int
        Tuning seeds.
    bounds : dict
        Dotted key → (low, high); a key of :data:`LOG_KEYS` with low > 0 is searched on a log scale.
    score : callable
        ``score(result) -> float`` of a candidate's :func:`evaluate_gains` record; lower is better.
    maxiter, popsize : int
        Generations and population size per parameter (scipy's meanings).
    seed : int
        Seed of the search.
    bar : tqdm progress bar
        Advanced once per generation.
    start : dict, optional
        Dotted key → value the first population holds, clipped to the bounds (default Fig. 3-12b's).

    Returns
    -------
    tuple
        (the best gains as a dict, its score, the number of candidates run).
    """
    keys = list(bounds)
    logs = [k in LOG_KEYS and bounds[k][0] > 0 for k in keys]
    count = {"evaluations": 0}

    def to_gains(col):
        return {k: float(10.0 ** v if lg else v) for k, v, lg in zip(keys, col, logs)}

    def objective(X):
        X = np.atleast_2d(X)
        if X.shape[0] != len(keys):
            X = X.T
        sets = [to_gains(col) for col in X.T]
        count["evaluations"] += len(sets)
        return np.array([score(r) for r in evaluate_gains(scenario, sets, seeds)])

    given = REFERENCE_SETS["Fig. 3-12b"] if start is None else start
    start = {k: float(np.clip(given.get(k, 0.5 * (lo + hi)), lo, hi)) for k, (lo, hi) in bounds.items()}
    x0 = [np.log10(start[k]) if lg else start[k] for k, lg in zip(keys, logs)]
    search = [tuple(np.log10(bounds[k])) if lg else bounds[k] for k, lg in zip(keys, logs)]
    def callback(*args, **kwargs):       # returns None: a true value would stop the search
        bar.update(1)

    result = differential_evolution(objective, search, vectorized=True, updating="deferred",
                                    maxiter=maxiter, popsize=popsize, seed=seed, polish=False, x0=x0,
                                    tol=1e-6, callback=callback)
    # The search sees the start only through its own scaling (a few ulps off), which a run near the wall
    # can feel: the start itself, exactly, is the floor of the result.
    start_score = score(evaluate_gains(scenario, [start], seeds)[0])
    if start_score <= result.fun:
        return start, float(start_score), count["evaluations"] + 1
    return to_gains(result.x), float(result.fun), count["evaluations"] + 1


def _dynamics(scenario):
    """ζ and ω_n of the desired dynamics s² + K_d s + K_p (per axis when the gains are per axis)."""
    c = scenario.controller
    kd, kp = np.broadcast_arrays(np.atleast_1d(c.Kd), np.atleast_1d(c.Kp))
    dyn = [desired_dynamics(d, p) for d, p in zip(kd, kp)]
    one = len(dyn) == 1
    pick = (lambda k: dyn[0][k]) if one else (lambda k: [d[k] for d in dyn])
    return {"Kd": c.Kd, "Kp": c.Kp, "natural_frequency_rad_s": pick("natural_frequency"),
            "damping_ratio": pick("damping_ratio")}


def _judged(metrics, seeds):
    return {"seeds": list(seeds), **metrics, "meets_wall_goal": bool(metrics["wall_contact_fraction"] <= WALL_GOAL
                                                                    and not metrics["diverged_any"])}


def tune(scenario: Scenario | None = None, seeds: int | Sequence[int] = 20,
         validation_seeds: int | Sequence[int] = 1000, bounds: Mapping[str, tuple[float, float]] | None = None,
         tv_bound: float | None = None, wall_margin_mm: float = WALL_MARGIN_MM, maxiter: int = 25,
         popsize: int = 10, seed: int = 0, progress: bool = True,
         source: str | bytes | os.PathLike[Any] | None = None) -> dict[str, Any]:
    """Search the gains of ``scenario`` on the tuning seeds; judge them, the starting point and the thesis's
    on held-out seeds.

    Parameters
    ----------
    scenario : Scenario, optional
        The scenario whose gains are searched. Given, its own settings are the *starting point*: the search
        starts from them (see ``bounds``; inside the bounds the result never scores worse than them on the
        tuning seeds), the default TV bound is theirs, and they are judged on the held-out seeds beside the
        result. Default the thesis's noise case (:data:`mrcontrol.presets.NOISE_CASE` on the default
        gains), started from Fig. 3-12b's gains.
    seeds : int or sequence of int
        Tuning seeds every candidate is evaluated on (a count N means 0 … N-1).
    validation_seeds : int or sequence of int
        Held-out seeds the result is judged on, none of ``seeds`` (a count N means 1000 … 999 + N; the
        default 1000 … 1999 resolves a 1 % wall-contact rate to about ±0.3 %).
    bounds : dict, optional
        Dotted key → (low, high); default :data:`DEFAULT_BOUNDS`, widened to hold a given scenario's own
        values (given bounds are kept, and the start is clipped to them).
    tv_bound : float, optional
        Upper bound on the median ``u_total_variation`` (T/m, > 0); default the starting point's on the
        tuning seeds (``scenario`` as given; without it Fig. 3-12b's, as calm as the thesis's best noise
        setting; a higher bound buys wall distance with chattering).
    wall_margin_mm : float
        Margin (mm, >= 0) that the normal 1st percentile of the tuning seeds' wall clearance (mean - 2.326
        standard deviations) must keep from the wall.
    maxiter : int
        ``differential_evolution``'s most generations, 0 (the first population only) to
        :data:`~mrcontrol.limits.MAX_MAXITER`.
    popsize : int
        ``differential_evolution``'s population size multiplier, 1 to :data:`~mrcontrol.limits.MAX_POPSIZE`.
    seed : int
        ``differential_evolution``'s random seed, 0 to :data:`~mrcontrol.limits.MAX_SEARCH_SEED`.
    progress : bool
        Show a progress bar on stderr.
    source : str, bytes or path-like, optional
        The file ``scenario`` was read from, named in the report (any bytes: an undecodable name prints
        with U+FFFD).

    Returns
    -------
    dict
        ``gains`` (dotted keys), ``dynamics`` (ζ and ω_n of the tuned K_d, K_p), ``validation`` (the
        result on the held-out seeds: ``seeds``, the :func:`evaluate_gains` metrics, ``meets_wall_goal``,
        ``references`` and, with a scenario, ``start``), ``tuning_set`` (the same on the tuning seeds, with
        ``score``, ``tv_bound`` and ``tv_bound_from``: ``"tv_bound"``, ``"starting point"`` or
        ``"Fig. 3-12b"``), ``start`` (None without a scenario, else ``file``, the printable ``source`` or
        None, ``gains``, the starting point's values of the searched keys, ``search_start``, where the
        search started, and ``widened``, key → the widened bounds), ``wall_goal``,
        ``wall_margin_mm``, ``evaluations`` and ``scenario`` (the tuned scenario as a dict).

    Raises
    ------
    ParameterError
        For a bad seed set, bound, margin, TV bound, or a count out of its range (every one before any run).
    """
    own = scenario is not None
    scenario = Scenario().updated(NOISE_CASE) if scenario is None else scenario
    if not isinstance(scenario, Scenario):
        raise ParameterError(f"scenario = {scenario!r}: must be a Scenario")
    check_search(maxiter, popsize, seed)
    _v.boolean("progress", progress)
    seeds, held = seed_sets(seeds, validation_seeds)
    widen, bounds, wall_margin_mm = bounds is None, _check_bounds(bounds), _check_margin(wall_margin_mm)
    start, bounds = _starting_point(scenario, bounds, source, widen) if own else (None, bounds)
    refs, tv_bound, tv_from = _references(scenario, seeds, tv_bound, own)
    begin = None if start is None else start["search_start"]
    with tqdm(total=maxiter + 2, desc="tune", unit="gen", disable=not progress, leave=False) as bar:
        best, score, n = search_gains(scenario, seeds, bounds, lambda r: _score(r, tv_bound, wall_margin_mm),
                                 maxiter, popsize, seed, bar, start=begin)
        bar.set_postfix_str("held-out seeds")
        r = _judge(scenario, best, seeds, held, refs, bar)
    r["tuning_set"].update(score=score, tv_bound=tv_bound, tv_bound_from=tv_from)
    final = r.pop("scenario")
    return {**r, "start": start, "wall_goal": WALL_GOAL, "wall_margin_mm": float(wall_margin_mm),
            "evaluations": n, "scenario": final}


def _printable(name):
    """A file name as text any report can print: undecodable bytes and control characters become U+FFFD.

    Examples
    --------
    >>> _printable(b"caf\\xe9.toml"), _printable("a\\nb.toml")
    ('caf\ufffd.toml', 'a\ufffdb.toml')
    """
    text = _io.printable_name(name)
    return "".join("\ufffd" if unicodedata.category(c) == "Cc" else c for c in text)


def _starting_point(scenario, bounds, source, widen):
    """The starting point and the search bounds.

    Returns ``({"file", "gains", "search_start", "widened"}, bounds)``: the printable ``source``, the
    scenario's own values of the searched keys, the search's start from them (a per-axis gain by its mean)
    and the keys whose bounds were widened to hold it (with ``widen``, for the default bounds; otherwise the
    start is clipped to the bounds).
    """
    gains = {k: scenario.value(k) for k in bounds}
    mean = {k: float(np.mean(v)) for k, v in gains.items() if v is not None}
    if widen:
        wide = {k: (min(lo, mean.get(k, lo)), max(hi, mean.get(k, hi))) for k, (lo, hi) in bounds.items()}
        widened, bounds = [k for k in bounds if wide[k] != tuple(bounds[k])], wide
    else:
        widened = []
    begin = {k: float(np.clip(x, *bounds[k])) for k, x in mean.items()}
    start = {"file": None if source is None else _printable(source), "gains": gains, "search_start": begin,
             "widened": {k: list(bounds[k]) for k in widened}}
    return start, bounds


def _references(scenario, seeds, tv_bound, own):
    """The thesis's reference sets (and, with ``own``, the scenario as given under ``"start"``) on the
    tuning seeds; the TV bound (checked; default the starting point's, else Fig. 3-12b's) and its origin."""
    _check_tv_bound(tv_bound)
    sets = {**REFERENCE_SETS, **({"start": {}} if own else {})}
    refs = dict(zip(sets, evaluate_gains(scenario, list(sets.values()), seeds)))
    if tv_bound is not None:
        return refs, tv_bound, "tv_bound"
    name = "start" if own else "Fig. 3-12b"
    return refs, refs[name]["median_u_total_variation"], "starting point" if own else name


def _judge(scenario, best, seeds, held, refs, bar):
    """The tuned gains judged on the held-out seeds (with the references and the starting point, if any)
    and on the tuning seeds; ``refs`` (the tuning seeds' references) keeps its ``"start"`` apart."""
    refs = dict(refs)
    start = refs.pop("start", None)
    sets = [best, *REFERENCE_SETS.values()] + ([{}] if start is not None else [])
    tuned, *others = evaluate_gains(scenario, sets, held)
    bar.update(1)
    final = scenario.updated(best)
    v = {**_judged(tuned, held), "references": dict(zip(REFERENCE_SETS, others))}
    t = {**_judged(evaluate_gains(scenario, [best], seeds)[0], seeds), "references": refs}
    if start is not None:
        v["start"], t["start"] = _judged(others[-1], held), _judged(start, seeds)
    return {"gains": best, "dynamics": _dynamics(final), "validation": v, "tuning_set": t,
            "scenario": final.to_dict()}


def check_search(maxiter: int, popsize: int, seed: int,
                 names: tuple[str, str, str] = ("maxiter", "popsize", "seed")) -> None:
    """Check the search's counts against their limits; raise :class:`ParameterError` naming the first bad one.

    Parameters
    ----------
    maxiter, popsize, seed : int
        As :func:`tune` takes them.
    names : tuple of str
        The names the messages use (the command line passes its flags).

    Examples
    --------
    >>> check_search(25, 10, 0)
    >>> check_search(-1, 10, 0)
    Traceback (most recent call last):
    ...
    mrcontrol.errors.ParameterError: maxiter = -1: must be >= 0 and <= 1000
    """
    _v.integer(names[0], maxiter, ge=0, le=MAX_MAXITER)
    _v.integer(names[1], popsize, ge=1, le=MAX_POPSIZE)
    _v.integer(names[2], seed, ge=0, le=MAX_SEARCH_SEED)


def _check_tv_bound(tv_bound):
    if tv_bound is not None and (isinstance(tv_bound, bool) or not isinstance(tv_bound, (int, float))
                                 or not 0 < tv_bound < float("inf")):
        raise ParameterError(f"tv_bound = {tv_bound!r}: must be a finite number > 0 (T/m)")
