"""Compare the filter placements of §3.4 (and a Kalman estimator) on one noisy scenario over many seeds.

:func:`compare_filters` runs a scenario once per placement (``none``, ``feedback``, ``command``,
``velocity``, ``acceleration``, ``kalman``), each with its own gains from :data:`PLACEMENT_SETTINGS`,
over the noise seeds ``0 … N-1`` (the same seeds for every placement), with one
:func:`~mrcontrol.batch.simulate_batch` call per placement. It reports per placement, over the seeds:

* ``peak_abs_error_mm``: median and 95th percentile;
* ``u_total_variation`` (Σ|Δu*|, the chattering measure), ``rms_u`` and ``saturated_fraction``:
  median and the 5–95 % range;
* the wall-contact rate (fraction of seeds with max |e| >= 0.7 mm) and the diverged rate;
* the goal verdict: the ratio of the **baseline**'s median total variation to the placement's, and
  whether it is at least :data:`GOAL_TV_RATIO` (3) while the 95th-percentile peak error stays under
  :data:`GOAL_PEAK_MM` (0.7 mm, the wall). The baseline is the thesis's best noise setting, Fig. 3-12b
  (no filter, Ḡ = 0.0002, K_tsm = 370, γ = 0.6), run on the same scenario and seeds.

Percentiles are numpy's default (linear interpolation between order statistics); rates are plain
fractions of the seeds.

The default scenario, :data:`NOISE_SCENARIO`, is the thesis's noise case: uniform measurement noise of
±0.1 mm (``sensor.noise = "uniform"``, ``sensor.amplitude = 1e-4``) and the 70 mT/m gradient limit
(``actuator.u_max = 0.07``). A scenario of your own supplies the plant, trajectory, noise and limit; the
placement settings then replace its controller gains and filter settings (and its seed).

**How the settings were found.** Where the thesis gives gains for a placement, :data:`THESIS_SETTINGS`
holds them (Figs. 3-12b, 3-15a, 3-15b, 3-17a, 3-18c) and :data:`PLACEMENT_SETTINGS` uses them. The thesis
has no Kalman filter, so its gains were tuned (:data:`TUNED_SETTINGS`): a cross-entropy search
(populations of 64 gain sets, every population in one batched run) over Ḡ, K_tsm, γ, λ, K_d, K_p, the
process noise q and the initial covariance P_0, with the central acceleration estimate. Each candidate
was scored on 8 full runs (median total variation, and the late peak error) and 64 start-up runs of
0.2 s, because the peak error of this scenario is almost always the start-up sag in the first 20 ms (the
bead falls under its weight until the command has built up) and its 95th percentile needs many seeds.
The objective was the median total variation subject to the 95th-percentile peak staying under the wall;
the winner was then checked on 50 and on 200 further full runs. **All tuning used seeds 1000–1249,
never the report seeds 0–49**, so the reported numbers are not fitted to their own noise draws.

The search found no setting that meets the goal. The peak-error constraint binds at the start-up: a
controller that catches the falling bead within a few samples despite ±0.1 mm of noise also reacts to
the noise later on. ``TUNED_SETTINGS["kalman"]`` (the default) keeps the 95th-percentile peak under the
wall and cuts the chattering 1.44×; ``TUNED_SETTINGS["kalman-low-chatter"]`` cuts it 3.15× with a
95th-percentile peak of about 0.77 mm, no worse than Fig. 3-12b's own (about 0.79 mm, which is over the
wall too). The same search on the acceleration filter found at best no cut under the wall (median TV
24 T/m) and a 95th-percentile peak of about 1.3 mm at a 3.4× cut; none of the thesis's filter sets
meets the goal either.

For the Kalman filter with the package's default gains (Fig. 3-5b), the default process noise q = 1e3
m²/s⁵ lags: under this noise its 95th-percentile peak is 1.8 mm with 100 % wall contact; q = 3e5 gives
0.59 mm (measured on seeds 1000–1049).
"""

import math
import time

import numpy as np
from tqdm.auto import tqdm

from . import _io
from . import _validate as _v
from .errors import ParameterError, UnknownKeyError
from .filters import PLACEMENTS
from .metrics import WALL_LIMIT
from .scenario import Scenario

__all__ = [
    "NOISE_SCENARIO", "BASELINE_SETTINGS", "THESIS_SETTINGS", "PLACEMENT_SETTINGS", "GOAL_TV_RATIO",
    "GOAL_PEAK_MM", "SUMMARY_METRICS", "compare_filters", "write_comparison", "comparison_markdown",
    "plot_comparison",
]

#: The thesis's noise case (§3.4): uniform noise of ±0.1 mm and the 70 mT/m limit.
NOISE_SCENARIO = Scenario().updated({
    "sensor.noise": "uniform", "sensor.amplitude": 1e-4, "actuator.u_max": 0.07,
})

#: The goal: cut the median total variation at least this many times below the baseline's …
GOAL_TV_RATIO = 3.0
#: … while the 95th percentile of the peak |e| stays below this (mm), the wall.
GOAL_PEAK_MM = WALL_LIMIT * 1e3

_THESIS_COMMON = {"controller.law": "tdc-tsm", "controller.Kd": 20.0, "controller.Kp": 100.0,
                  "controller.lam": 50.0}

#: The reference of the goal: the thesis's best noise setting (Fig. 3-12b, no filter).
BASELINE_SETTINGS = {
    "source": "thesis Fig. 3-12b",
    "filter.placement": "none",
    "controller.Gbar": 0.0002, "controller.Ktsm": 370.0, "controller.gamma": 0.6, **_THESIS_COMMON,
}

#: The thesis's gain sets per placement (its Kalman entry is a tuned one: the thesis has no Kalman filter).
THESIS_SETTINGS = {
    "none": {**BASELINE_SETTINGS},
    "feedback": {"source": "thesis Fig. 3-15a", "filter.placement": "feedback",
                 "controller.Gbar": 0.001, "controller.Ktsm": 400.0, "controller.gamma": 0.6,
                 "filter.time_constant": 0.01},
    "command": {"source": "thesis Fig. 3-15b", "filter.placement": "command",
                "controller.Gbar": 0.0005, "controller.Ktsm": 100.0, "controller.gamma": 0.6,
                "filter.time_constant": 0.01},
    "velocity": {"source": "thesis Fig. 3-17a", "filter.placement": "velocity",
                 "controller.Gbar": 0.0005, "controller.Ktsm": 150.0, "controller.gamma": 0.6,
                 "filter.time_constant": 0.01},
    "acceleration": {"source": "thesis Fig. 3-18c (Fig. 3-17b gains, best T_c = 0.005 s)",
                     "filter.placement": "acceleration",
                     "controller.Gbar": 0.0005, "controller.Ktsm": 150.0, "controller.gamma": 0.6,
                     "filter.time_constant": 0.005},
}
for _s in THESIS_SETTINGS.values():
    for _k, _val in _THESIS_COMMON.items():
        _s.setdefault(_k, _val)

#: Settings found by the tuning described in the module docstring (tuning seeds 1000–1249, never 0–49).
TUNED_SETTINGS = {
    # The most chattering cut found with the 95th-percentile peak under the wall (p95 0.69 mm on seeds
    # 1000-1049, 0.65 mm on 1050-1249; median TV 1.44x below Fig. 3-12b's on both).
    "kalman": {
        "source": "tuned: cross-entropy search, most TV cut with p95 peak < 0.7 mm, seeds 1000+",
        "filter.placement": "kalman", "controller.acceleration_estimate": "central",
        "controller.Gbar": 4.7e-4, "controller.Ktsm": 427.0, "controller.gamma": 0.65,
        "controller.lam": 5.5, "controller.Kd": 41.3, "controller.Kp": 170.0,
        "filter.process_noise": 5.3e4, "filter.initial_covariance": [4.15e-9, 2.6e-3, 1.29e4],
    },
    # The best tracking found with the median TV cut 3x: p95 0.78 mm on seeds 1000-1049 and 0.75 mm on
    # 1050-1249 (Fig. 3-12b: 0.77 and 0.80 mm), median TV 3.15x below Fig. 3-12b's.
    "kalman-low-chatter": {
        "source": "tuned: cross-entropy search, best p95 peak with TV cut 3x, seeds 1000+",
        "filter.placement": "kalman", "controller.acceleration_estimate": "central",
        "controller.tdc_antiwindup": True,
        "controller.Gbar": 3.71e-4, "controller.Ktsm": 773.0, "controller.gamma": 0.625,
        "controller.lam": 2.94, "controller.Kd": 33.4, "controller.Kp": 125.0,
        "filter.process_noise": 8.2e3, "filter.initial_covariance": [1.39e-9, 1.78e-3, 4.29e3],
    },
}

#: The settings :func:`compare_filters` uses: placement → dotted scenario keys, plus ``source``. The
#: thesis's set where it gives one; the Kalman estimator's is tuned (``TUNED_SETTINGS["kalman"]``).
PLACEMENT_SETTINGS = {**THESIS_SETTINGS, "kalman": TUNED_SETTINGS["kalman"]}

#: Metrics summarised by median and 5–95 % range.
SUMMARY_METRICS = ("peak_abs_error_mm", "u_total_variation", "rms_u", "saturated_fraction")
_RAW_METRICS = ("peak_abs_error_mm", "transient_peak_mm", "u_total_variation", "rms_u", "max_abs_u",
                "saturated_fraction", "wall_contact", "diverged")
_RESERVED = ("simulation.seed",)


def _check_settings(name, s):
    if not isinstance(s, dict):
        raise ParameterError(f"settings[{name!r}] = {s!r}: must be a table of dotted scenario keys")
    placement = s.get("filter.placement", name)
    if placement != name:
        raise ParameterError(f"settings[{name!r}]: filter.placement = {placement!r} does not match the placement")
    for key in s:
        if not isinstance(key, str):
            raise ParameterError(f"settings[{name!r}]: key {key!r} must be a dotted scenario key")
        if key in _RESERVED:
            raise ParameterError(f"settings[{name!r}]: {key} is set by compare_filters (seeds 0..N-1)")
    if "source" in s and not isinstance(s["source"], str):
        raise ParameterError(f"settings[{name!r}]['source'] = {s['source']!r}: must be a string")


def _changes(s, placement):
    out = {k: v for k, v in s.items() if k != "source"}
    out["filter.placement"] = placement
    return out


def _stats(values):
    v = np.asarray(values, dtype=float)
    if np.isnan(v).all():
        nan = float("nan")
        return {"median": nan, "p5": nan, "p95": nan}
    p5, med, p95 = np.nanpercentile(v, [5, 50, 95])
    return {"median": float(med), "p5": float(p5), "p95": float(p95)}


def _summarise(metrics, baseline_tv):
    out = {k: _stats(metrics[k]) for k in SUMMARY_METRICS}
    out["wall_contact_rate"] = float(np.mean(np.asarray(metrics["wall_contact"], dtype=bool)))
    out["diverged_rate"] = float(np.mean(np.asarray(metrics["diverged"], dtype=bool)))
    tv = out["u_total_variation"]["median"]
    p95 = out["peak_abs_error_mm"]["p95"]
    ratio = baseline_tv / tv if tv > 0 and math.isfinite(tv) else float("nan")
    meets_tv = bool(math.isfinite(ratio) and ratio >= GOAL_TV_RATIO)
    meets_peak = bool(math.isfinite(p95) and p95 < GOAL_PEAK_MM)
    out["goal"] = {"tv_ratio": ratio, "p95_peak_mm": p95, "meets_tv_ratio": meets_tv,
                   "meets_peak": meets_peak, "meets_goal": meets_tv and meets_peak and out["diverged_rate"] == 0}
    return out


def _run(base, changes, seeds):
    from .batch import simulate_batch

    scenarios = [base.updated({**changes, "simulation.seed": s}) for s in seeds]
    m = simulate_batch(scenarios).metrics
    return {k: np.asarray(m[k]) for k in _RAW_METRICS}


def compare_filters(scenario=None, seeds=50, placements=None, settings=None, progress=True):
    """Run ``scenario`` under every filter placement over the seeds ``0 … seeds-1``.

    Parameters
    ----------
    scenario : Scenario, optional
        Default :data:`NOISE_SCENARIO`. Each placement's settings replace its keys; its seed is replaced.
    seeds : int
        Number of noise seeds N (>= 1); the seeds are ``0 … N-1``, the same for every placement.
    placements : sequence of str, optional
        Placements to run, a subset of :data:`~mrcontrol.filters.PLACEMENTS` (default all, in that order).
    settings : dict, optional
        Placement → dotted scenario keys (and an optional ``source``), replacing the entries of
        :data:`PLACEMENT_SETTINGS` for those placements.
    progress : bool
        Show a progress bar on stderr.

    Returns
    -------
    dict
        ``scenario`` (the base scenario as a dict), ``seeds``, ``goal`` (the criterion and the baseline's
        median total variation), ``placements`` (placement → ``settings``, ``source``, the summaries of
        :data:`SUMMARY_METRICS` as ``{"median", "p5", "p95"}``, ``wall_contact_rate``,
        ``diverged_rate``, ``goal`` and ``raw``, the per-seed metrics) and ``runtime_s``.

    Raises
    ------
    ParameterError
        For a bad ``seeds``, an unknown placement or bad settings; :class:`UnknownKeyError` for an
        unknown scenario key in the settings.
    """
    t0 = time.perf_counter()
    base = NOISE_SCENARIO if scenario is None else scenario
    if not isinstance(base, Scenario):
        raise ParameterError(f"scenario = {scenario!r}: must be a Scenario")
    n = _v.integer("seeds", seeds, ge=1)
    if placements is None:
        placements = list(PLACEMENTS)
    else:
        if isinstance(placements, str):
            placements = [placements]
        placements = list(placements)
        if not placements:
            raise ParameterError("placements = []: name at least one placement")
        for p in placements:
            _v.choice("placement", p, PLACEMENTS)
        if len(set(placements)) != len(placements):
            raise ParameterError(f"placements = {placements!r}: each placement at most once")
    table = {p: dict(PLACEMENT_SETTINGS[p]) for p in placements}
    if settings is not None:
        if not isinstance(settings, dict):
            raise ParameterError(f"settings = {settings!r}: must be a dict placement -> settings")
        for p, s in settings.items():
            if p not in PLACEMENTS:
                raise UnknownKeyError(f"settings: unknown placement {p!r}; placements are {', '.join(PLACEMENTS)}")
            _check_settings(p, s)
            if p in table:
                table[p] = {"source": "user settings", **s}
    for p, s in table.items():
        _check_settings(p, s)
        base.updated(_changes(s, p))         # validate every key before the first simulation

    seed_list = list(range(n))
    baseline_changes = _changes(BASELINE_SETTINGS, "none")
    jobs = [(p, _changes(table[p], p)) for p in placements]
    # The baseline run is shared with the "none" placement when their scenarios are the same.
    reuse = "none" in table and base.updated(_changes(table["none"], "none")) == base.updated(baseline_changes)
    if not reuse:
        jobs.insert(0, ("__baseline__", baseline_changes))

    raw = {}
    bar = tqdm(jobs, desc="compare-filters", unit="placement", disable=not progress, leave=False)
    for name, changes in bar:
        bar.set_postfix_str("baseline" if name == "__baseline__" else name)
        raw[name] = _run(base, changes, seed_list)
    bar.close()
    base_raw = raw["none"] if reuse else raw.pop("__baseline__")
    baseline_tv = float(np.nanmedian(base_raw["u_total_variation"]))
    base_p95 = float(np.nanpercentile(base_raw["peak_abs_error_mm"], 95))

    out = {}
    for p in placements:
        s = table[p]
        entry = {"source": s.get("source", "user settings"),
                 "settings": {k: v for k, v in _changes(s, p).items()}}
        entry.update(_summarise(raw[p], baseline_tv))
        entry["raw"] = {k: v.tolist() for k, v in raw[p].items()}
        out[p] = entry
    return {
        "scenario": base.to_dict(),
        "seeds": seed_list,
        "goal": {
            "tv_ratio_at_least": GOAL_TV_RATIO, "p95_peak_below_mm": GOAL_PEAK_MM,
            "baseline": BASELINE_SETTINGS["source"],
            "baseline_settings": _changes(BASELINE_SETTINGS, "none"),
            "baseline_tv_median": baseline_tv, "baseline_p95_peak_mm": base_p95,
            "baseline_raw_tv": base_raw["u_total_variation"].tolist(),
            "met_by": [p for p in placements if out[p]["goal"]["meets_goal"]],
        },
        "placements": out,
        "runtime_s": time.perf_counter() - t0,
    }


def _fmt_range(s, scale=1.0, fmt="{:.3g}"):
    return f"{fmt.format(s['median'] * scale)} [{fmt.format(s['p5'] * scale)}–{fmt.format(s['p95'] * scale)}]"


def comparison_markdown(result):
    """The ``comparison.md`` text of a :func:`compare_filters` result."""
    g = result["goal"]
    n = len(result["seeds"])
    sc = result["scenario"]
    lines = [
        "# Filter placements under measurement noise",
        "",
        f"Scenario: sensor noise `{sc['sensor']['noise']}` (amplitude {sc['sensor']['amplitude'] * 1e3:g} mm), "
        f"u_max = {'none' if sc['actuator'].get('u_max') is None else format(sc['actuator']['u_max'] * 1e3, 'g') + ' mT/m'}, "
        f"{sc['simulation']['duration']:g} s. Seeds 0–{n - 1} ({n}), the same for every placement. "
        "Medians, 95th percentiles and 5–95 % ranges are over the seeds (numpy's linear percentiles).",
        "",
        f"**Goal**: median `u_total_variation` at least {g['tv_ratio_at_least']:g}× below the baseline "
        f"({g['baseline']}, no filter, on the same seeds: median {g['baseline_tv_median']:.3g} T/m, "
        f"p95 peak {g['baseline_p95_peak_mm']:.3f} mm), with the 95th percentile of `peak_abs_error_mm` "
        f"under {g['p95_peak_below_mm']:g} mm and no diverged seed.",
        "",
        "| placement | settings from | peak median (mm) | peak p95 (mm) | TV (T/m) median [5–95 %] "
        "| rms u (mT/m) median [5–95 %] | saturated fraction median [5–95 %] | wall contact | diverged "
        "| TV ratio vs 3-12b | goal |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for p, r in result["placements"].items():
        gl = r["goal"]
        if gl["meets_goal"]:
            verdict = "**met**"
        else:
            why = []
            if not gl["meets_tv_ratio"]:
                why.append(f"TV ratio < {g['tv_ratio_at_least']:g}")
            if not gl["meets_peak"]:
                why.append(f"p95 peak >= {g['p95_peak_below_mm']:g} mm")
            if r["diverged_rate"] > 0:
                why.append("diverged")
            verdict = "not met (" + ", ".join(why) + ")"
        lines.append(
            f"| {p} | {r['source']} | {r['peak_abs_error_mm']['median']:.3f} | {r['peak_abs_error_mm']['p95']:.3f} "
            f"| {_fmt_range(r['u_total_variation'])} | {_fmt_range(r['rms_u'], 1e3)} "
            f"| {_fmt_range(r['saturated_fraction'], fmt='{:.3f}')} | {r['wall_contact_rate']:.0%} "
            f"| {r['diverged_rate']:.0%} | {gl['tv_ratio']:.2f}× | {verdict} |")
    met = g["met_by"]
    lines += ["", ("**Verdict**: the goal is met by " + ", ".join(f"`{p}`" for p in met) + ".") if met
              else "**Verdict**: no placement meets the goal on these seeds.", ""]
    lines += ["## Settings", ""]
    for p, r in result["placements"].items():
        keys = ", ".join(f"`{k}` = {v!r}" for k, v in r["settings"].items() if k != "filter.placement")
        lines.append(f"- **{p}** ({r['source']}): {keys}")
    lines += [
        "",
        "Tuned settings were found on the tuning seeds 1000–1249, "
        + (f"not on the report seeds 0–{n - 1}" if n <= 1000 else
           f"which the report seeds 0–{n - 1} include: these numbers are partly fitted")
        + "; see `mrcontrol.compare` for the search. "
        f"Runtime: {result['runtime_s']:.1f} s.",
        "",
    ]
    return "\n".join(lines)


def plot_comparison(result):
    """Tracking error against chattering: one point per placement (median, 5–95 % bars); a Figure."""
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8.0, 6.8), constrained_layout=True)
    g = result["goal"]
    for i, (p, r) in enumerate(result["placements"].items()):
        tv, pk = r["u_total_variation"], r["peak_abs_error_mm"]
        x, y = tv["median"], pk["median"]
        if not (math.isfinite(x) and math.isfinite(y)):
            continue
        ax.errorbar([x], [y], xerr=[[x - tv["p5"]], [tv["p95"] - x]], yerr=[[y - pk["p5"]], [pk["p95"] - y]],
                    fmt="o", color=f"C{i}", capsize=3, label=f"{p} ({r['source']})")
        ax.annotate(p, (x, y), textcoords="offset points", xytext=(6, 6), fontsize=8, color=f"C{i}")
    ax.axhline(g["p95_peak_below_mm"], color="C3", ls=":", lw=1.2, label=f"wall target {g['p95_peak_below_mm']:g} mm")
    goal_tv = g["baseline_tv_median"] / g["tv_ratio_at_least"]
    if math.isfinite(goal_tv) and goal_tv > 0:
        ax.axvline(goal_tv, color="k", ls="--", lw=0.9,
                   label=f"goal: TV ≤ baseline/{g['tv_ratio_at_least']:g} = {goal_tv:.3g} T/m")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("u total variation Σ|Δu*| (T/m), median and 5–95 % over seeds")
    ax.set_ylabel("peak |e| (mm), median and 5–95 % over seeds")
    ax.set_title(f"Tracking error against chattering, {len(result['seeds'])} seeds", fontsize=10)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.12), ncol=2, frameon=False)
    return fig


def write_comparison(result, out_dir):
    """Write ``comparison.json``, ``comparison.md`` and ``comparison.png`` into ``out_dir``.

    All three are rendered in memory first, then each is written whole or not at all (a temporary file
    beside it, then a rename), so a failure while rendering leaves no file behind. Returns a dict
    ``{"json", "md", "png"}`` of the paths.
    """
    import io
    import os

    import matplotlib.pyplot as plt

    text_json = _io.to_json(result)
    text_md = comparison_markdown(result)
    fig = plot_comparison(result)
    try:
        buf = io.BytesIO()
        fig.savefig(buf, dpi=120, format="png")
    finally:
        plt.close(fig)
    os.makedirs(out_dir, exist_ok=True)
    paths = {name: os.path.join(out_dir, f"comparison.{name}") for name in ("json", "md", "png")}
    with _io.atomic_path(paths["png"], suffix=".png") as tmp:
        with open(tmp, "wb") as fh:
            fh.write(buf.getvalue())
    _io.write_text(paths["md"], text_md)
    _io.write_text(paths["json"], text_json)
    return paths
