"""Automatic gain tuning: ``scipy.optimize.differential_evolution`` over batched evaluations.

The thesis tuned its gains by hand (§2.4.2). :func:`tune` searches Ḡ, K_tsm, γ, λ, K_d and K_p to minimise the
95th-percentile ``peak_abs_error_mm`` over noise seeds, subject to no divergence, no wall contact in any
seed, and a bound on the median ``u_total_variation`` (the chattering); the actuator limit is the
scenario's saturation. Each generation of the search is one batched run: every candidate × every seed.
Constraints enter as penalties, so an infeasible candidate always scores worse than a feasible one.
"""

import os

import numpy as np
from scipy.optimize import differential_evolution
from tqdm.auto import tqdm

from . import _io
from .batch import simulate_batch
from .errors import ParameterError
from .scenario import Scenario

__all__ = ["TUNED_KEYS", "DEFAULT_BOUNDS", "LOG_KEYS", "REFERENCE_SETS", "evaluate_gains", "tune", "tuning_markdown", "write_tuning"]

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
#: The thesis's hand-tuned sets for noise (Fig. 3-12), reported beside the result.
_THESIS = {"controller.gamma": 0.6, "controller.lam": 50.0, "controller.Kd": 20.0, "controller.Kp": 100.0}
REFERENCE_SETS = {
    "Fig. 3-12a": {"controller.Gbar": 0.0002, "controller.Ktsm": 250.0, **_THESIS},
    "Fig. 3-12b": {"controller.Gbar": 0.0002, "controller.Ktsm": 370.0, **_THESIS},
    "Fig. 3-12c": {"controller.Gbar": 0.0003, "controller.Ktsm": 150.0, **_THESIS},
}
PENALTY = 100.0


def evaluate_gains(scenario, gain_sets, seeds):
    """Metrics of each gain set over the seeds, from one batched run.

    Returns
    -------
    list of dict
        Per gain set: ``p95_peak_abs_error_mm``, ``median_peak_abs_error_mm``, ``median_u_total_variation``,
        ``median_rms_u``, ``median_saturated_fraction``, ``diverged_any``, ``wall_contact_any``.
    """
    members = [scenario.updated({**g, "simulation.seed": int(s)}) for g in gain_sets for s in seeds]
    m = simulate_batch(members).metrics
    S = len(seeds)
    out = []
    for i in range(len(gain_sets)):
        sl = slice(i * S, (i + 1) * S)
        peak = np.asarray(m["peak_abs_error_mm"][sl], dtype=float)
        out.append({
            "p95_peak_abs_error_mm": float(np.nanpercentile(peak, 95)) if np.isfinite(peak).any() else float("inf"),
            "median_peak_abs_error_mm": float(np.nanmedian(peak)) if np.isfinite(peak).any() else float("inf"),
            "median_u_total_variation": float(np.median(m["u_total_variation"][sl])),
            "median_rms_u": float(np.median(m["rms_u"][sl])),
            "median_saturated_fraction": float(np.median(m["saturated_fraction"][sl])),
            "diverged_any": bool(np.any(m["diverged"][sl])),
            "wall_contact_any": bool(np.any(m["wall_contact"][sl])),
        })
    return out


def _score(r, tv_bound):
    s = r["p95_peak_abs_error_mm"]
    if not np.isfinite(s):
        return 10 * PENALTY
    s += PENALTY * (r["diverged_any"] + r["wall_contact_any"])
    excess = r["median_u_total_variation"] / tv_bound - 1.0
    if excess > 0:                       # any violation costs more than any feasible candidate
        s += PENALTY * (0.1 + excess)
    return s


def tune(scenario=None, seeds=20, bounds=None, tv_bound=None, maxiter=25, popsize=10, seed=0, progress=True):
    """Search the gains of ``scenario`` (default: the thesis's noise case under 70 mT/m).

    Parameters
    ----------
    scenario : Scenario, optional
    seeds : int or sequence of int
        Noise seeds every candidate is evaluated on (a count means 0 … N-1).
    bounds : dict, optional
        Dotted key → (low, high); default :data:`DEFAULT_BOUNDS`.
    tv_bound : float, optional
        Upper bound on the median ``u_total_variation`` (T/m). Default: that of Fig. 3-12b's gains on the
        same seeds, so the result is at least as calm as the thesis's best noise setting.
    maxiter, popsize, seed
        ``differential_evolution``'s iterations, population size multiplier and seed.

    Returns
    -------
    dict
        ``gains`` (dotted keys), ``metrics`` of the result, ``references`` (the thesis's sets on the same
        seeds), ``tv_bound``, ``seeds``, ``evaluations``.
    """
    if scenario is None:
        scenario = Scenario().updated({"sensor.noise": "uniform", "actuator.u_max": 0.07})
    seeds = list(range(seeds)) if isinstance(seeds, int) and not isinstance(seeds, bool) else list(seeds)
    if len(seeds) < 1:
        raise ParameterError("seeds: must be at least one seed")
    bounds = dict(DEFAULT_BOUNDS if bounds is None else bounds)
    for k, (lo, hi) in bounds.items():
        if k not in TUNED_KEYS:
            raise ParameterError(f"bounds: {k!r} is not tunable; tunable keys are {', '.join(TUNED_KEYS)}")
        if not lo < hi:
            raise ParameterError(f"bounds[{k!r}] = ({lo}, {hi}): low must be below high")
    keys = list(bounds)
    refs = evaluate_gains(scenario, list(REFERENCE_SETS.values()), seeds)
    references = dict(zip(REFERENCE_SETS, refs))
    if tv_bound is None:
        tv_bound = references["Fig. 3-12b"]["median_u_total_variation"]
    bar = tqdm(total=maxiter + 1, desc="tune", unit="gen", disable=not progress, leave=False)
    count = {"evaluations": 0}

    logs = [k in LOG_KEYS and bounds[k][0] > 0 for k in keys]

    def to_gains(col):
        return {k: float(10.0 ** v if lg else v) for k, v, lg in zip(keys, col, logs)}

    def objective(X):
        X = np.atleast_2d(X)
        if X.shape[0] != len(keys):
            X = X.T
        sets = [to_gains(col) for col in X.T]
        res = evaluate_gains(scenario, sets, seeds)
        count["evaluations"] += len(sets)
        return np.array([_score(r, tv_bound) for r in res])

    def callback(*args, **kwargs):
        bar.update(1)

    x0 = [np.clip(REFERENCE_SETS["Fig. 3-12b"].get(k, 0.5 * (lo + hi)), lo, hi) for k, (lo, hi) in bounds.items()]
    x0 = [np.log10(v) if lg else v for v, lg in zip(x0, logs)]
    search = [tuple(np.log10(bounds[k])) if lg else bounds[k] for k, lg in zip(keys, logs)]
    result = differential_evolution(objective, search, vectorized=True, updating="deferred",
                                    maxiter=maxiter, popsize=popsize, seed=seed, polish=False, x0=x0,
                                    tol=1e-6, callback=callback)
    bar.close()
    best = to_gains(result.x)
    metrics = evaluate_gains(scenario, [best], seeds)[0]
    return {"gains": best, "metrics": metrics, "score": float(result.fun), "references": references,
            "tv_bound": tv_bound, "seeds": seeds, "evaluations": count["evaluations"],
            "scenario": scenario.to_dict()}


def tuning_markdown(r):
    """The ``tuning.md`` text of a :func:`tune` result."""
    b = r["references"]["Fig. 3-12b"]
    m = r["metrics"]
    lines = [
        "# mrcontrol tune", "",
        f"Minimise the 95th-percentile peak |e| over {len(r['seeds'])} seeds, subject to no divergence, no wall "
        f"contact in any seed and median u_total_variation <= {r['tv_bound']:.3f} T/m "
        f"({r['evaluations']} candidate gain sets, each on every seed).", "",
    ]
    keys = list(r["gains"])
    lines += ["| gains | " + " | ".join(k.split(".")[-1] for k in keys) + " | p95 peak (mm) | median peak (mm) | "
              "median TV (T/m) | median rms u (mT/m) | saturated | diverged | wall contact |",
              "|---" * (len(keys) + 8) + "|"]
    rows = [("tuned", r["gains"], m)] + [(name, REFERENCE_SETS[name], v) for name, v in r["references"].items()]
    for name, g, v in rows:
        lines.append(
            f"| {name} | " + " | ".join(f"{g.get(k, float('nan')):.5g}" for k in keys) + " | "
            f"{v['p95_peak_abs_error_mm']:.3f} | {v['median_peak_abs_error_mm']:.3f} | "
            f"{v['median_u_total_variation']:.3f} | {v['median_rms_u'] * 1e3:.2f} | "
            f"{v['median_saturated_fraction']:.3f} | {v['diverged_any']} | {v['wall_contact_any']} |")
    better_peak = b["p95_peak_abs_error_mm"] - m["p95_peak_abs_error_mm"]
    ratio_tv = b["median_u_total_variation"] / m["median_u_total_variation"]
    verdict = better_peak >= 0 and ratio_tv >= 1
    lines += ["", f"Against Fig. 3-12b on the same seeds: p95 peak {m['p95_peak_abs_error_mm']:.3f} vs "
              f"{b['p95_peak_abs_error_mm']:.3f} mm ({better_peak:+.3f} mm better), chattering "
              f"{ratio_tv:.2f}x lower. **{'At least as good on both.' if verdict else 'Not better on both.'}**", ""]
    return "\n".join(lines)


def write_tuning(r, out):
    """Write ``tuning.json`` and ``tuning.md`` into ``out``."""
    os.makedirs(out, exist_ok=True)
    _io.write_json(os.path.join(out, "tuning.json"), r)
    _io.write_text(os.path.join(out, "tuning.md"), tuning_markdown(r))
