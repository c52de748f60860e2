"""The disturbance observer's goals, judged on held-out seeds: the table the README quotes.

Each case runs the Fig. 3-12b baseline (its gains, no filter) and the two observer settings of
``mrcontrol.presets.OBSERVER_SETTINGS`` (model-free start, and d̂ started at the acceleration at rest) on
the same held-out seeds, 5000 … 5999 by default: disjoint from the seeds the settings were chosen on
(1000-1039 for the grid, 2000-2199 for the choice). Per row: the 95th-percentile peak error, the fraction
of seeds whose bead touches the wall, the median total variation of the command and its cut against the
baseline of the same case.

The goals (nominal case, 1000 seeds): model-free, a TV cut of at least 3x with the p95 peak at most
0.65 mm and wall contact in at most 0.5 % of the seeds; with the prior, a cut of at least 5x, p95 at
most 0.55 mm and no wall contact. The script exits 1 if a nominal goal is missed. The other cases
report robustness, with the same observer settings: the drag 20 % higher (as in Fig. 3-19g), the
observer's input gain b̄ 30 % below and above the bead's V M / m (``filter.input_gain``; Ḡ unchanged),
and the 2-D inclined vessel of Fig. 3-19d-f (and with the drag +20 %, Fig. 3-19g-i).

Run (about 2 minutes on 2 cores; ``--seeds 200`` for a quicker look)::

    python benchmarks/observer_goals.py [--seeds 1000] [--start 5000] [--nominal-only]
"""

import argparse
import sys
import time

import numpy as np
from tqdm.auto import tqdm

import mrcontrol as mr
from mrcontrol._format import num
from mrcontrol.presets import NOISE_SCENARIO, OBSERVER_SETTINGS
from mrcontrol.studies.reproduce import figure_scenario

#: name → (p95 cap in mm, largest wall fraction, least TV cut) on the nominal case.
GOALS = {"observer": (0.65, 0.005, 3.0), "observer-prior": (0.55, 0.0, 5.0)}
CHUNK = 250


def _cases(nominal_only):
    """Case name → (its baseline scenario, changes the observer rows add to their settings)."""
    cases = {"nominal (Fig. 3-12b noise case)": (NOISE_SCENARIO, {})}
    if nominal_only:
        return cases
    b = NOISE_SCENARIO.bead.magnetization / NOISE_SCENARIO.bead.density          # V M / m
    cases.update({
        "drag +20 %": (NOISE_SCENARIO.updated({"blood.drag_scale": 1.2}), {}),
        "b̄ 30 % low": (NOISE_SCENARIO, {"filter.input_gain": 0.7 * b}),
        "b̄ 30 % high": (NOISE_SCENARIO, {"filter.input_gain": 1.3 * b}),
        "2-D inclined (Fig. 3-19d-f)": (figure_scenario("3-19d-f"), {}),
        "2-D, drag +20 % (Fig. 3-19g-i)": (figure_scenario("3-19g-i"), {}),
    })
    return cases


def _judge(sc, seeds):
    """(p95 peak mm, wall fraction, median TV) of ``sc`` over ``seeds``, in batches of CHUNK."""
    parts = [mr.simulate_batch([sc.updated({"simulation.seed": s}) for s in seeds[i:i + CHUNK]]).metrics
             for i in range(0, len(seeds), CHUNK)]
    cat = lambda k: np.concatenate([np.asarray(m[k], dtype=float) for m in parts])      # noqa: E731
    return (float(np.percentile(cat("peak_abs_error_mm"), 95)), float(np.mean(cat("wall_contact"))),
            float(np.median(cat("u_total_variation"))))


def _rows(cases, seeds, bar):
    rows = []
    for case, (base, extra) in cases.items():
        ref = _judge(base, seeds)
        bar.update()
        rows.append((case, "Fig. 3-12b (none)", *ref, 1.0))
        for name, settings in OBSERVER_SETTINGS.items():
            sc = base.updated({**{k: v for k, v in settings.items() if k != "source"}, **extra})
            r = _judge(sc, seeds)
            bar.update()
            rows.append((case, name, *r, ref[2] / r[2]))
    return rows


def _verdict(row):
    case, name, p95, wall, tv, cut = row
    if not case.startswith("nominal") or name not in GOALS:
        return ""
    cap, most, least = GOALS[name]
    ok = p95 <= cap and wall <= most and cut >= least
    return f"{'met' if ok else 'MISSED'} (p95 <= {cap}, wall <= {most:.1%}, cut >= {least:g}x)"


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=1000, help="held-out seeds (default %(default)s)")
    parser.add_argument("--start", type=int, default=5000, help="first held-out seed (default %(default)s)")
    parser.add_argument("--nominal-only", action="store_true", help="only the nominal case")
    args = parser.parse_args(argv)
    if args.start < 2200 and args.start + args.seeds > 1000:
        parser.error("the held-out seeds must avoid 1000-2199, where the settings were chosen")
    seeds = list(range(args.start, args.start + args.seeds))
    cases = _cases(args.nominal_only)
    t0 = time.perf_counter()
    with tqdm(total=3 * len(cases), desc="observer goals", unit="row") as bar:
        rows = _rows(cases, seeds, bar)
    print(f"held-out seeds {seeds[0]}-{seeds[-1]} ({len(seeds)}), {time.perf_counter() - t0:.0f} s\n")
    print("| case | placement | p95 peak (mm) | wall contact | median TV | TV cut | goal |")
    print("|---|---|---|---|---|---|---|")
    for row in rows:
        case, name, p95, wall, tv, cut = row
        print(f"| {case} | {name} | {num(p95)} | {wall:.1%} | {num(tv)} | {num(cut)}x | {_verdict(row)} |")
    return 1 if any("MISSED" in _verdict(r) for r in rows) else 0


if __name__ == "__main__":
    sys.exit(main())
