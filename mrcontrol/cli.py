"""The ``mrcontrol`` command line.

``mrcontrol simulate FILE.toml --out DIR`` runs one scenario; ``mrcontrol reproduce [--out DIR]
[FIGURE ...]`` rebuilds the thesis's figures; ``analyze``, ``sweep`` and ``tune`` do the linear
analysis, batched parameter sweeps and automatic gain tuning. A bad scenario, key or value gives one line on stderr and
exit status 2, never a traceback. Every output file is written whole or not at all.
"""

import argparse
import io
import os
import sys

import numpy as np

from . import _io
from .errors import MrcontrolError
from .loop import LOOP_OUTPUTS, signal

__all__ = ["main", "timeseries_csv"]


def timeseries_csv(result):
    """CSV text of a run: a header ``t,p_z,v_z,…`` (each signal per axis), one row per sample."""
    resp = result.response
    cols, names = [resp.time], ["t"]
    for s in LOOP_OUTPUTS:
        rows = signal(resp, s)
        for i, axis in enumerate(result.scenario.axes):
            cols.append(rows[i])
            names.append(f"{s}_{axis}")
    buf = io.StringIO()
    np.savetxt(buf, np.column_stack(cols), delimiter=",", header=",".join(names), comments="", fmt="%.12g")
    return buf.getvalue()


def _cmd_simulate(args):
    from .plotting import plot_run, save_figure
    from .scenario import load_scenario
    from .loop import simulate

    scenario = load_scenario(args.scenario)
    result = simulate(scenario)
    os.makedirs(args.out, exist_ok=True)
    csv = timeseries_csv(result)
    fig = plot_run(result, title=os.path.basename(args.scenario))
    save_figure(fig, os.path.join(args.out, "plot.png"))
    _io.write_text(os.path.join(args.out, "timeseries.csv"), csv)
    _io.write_json(os.path.join(args.out, "metrics.json"), result.metrics)
    m = result.metrics
    print(f"peak |e| {m['peak_abs_error_mm']:.3f} mm, max |u| {m['max_abs_u'] * 1e3:.1f} mT/m, "
          f"wall contact {m['wall_contact']}, diverged {m['diverged']} -> {args.out}")
    return 0


def _cmd_reproduce(args):
    from .reproduce import reproduce

    table = reproduce(args.figures, out=args.out, progress=not args.quiet)
    n_pass = sum(r["verdict"] == "pass" for r in table.values())
    for i, r in table.items():
        print(f"Fig. {i:<6} {r['verdict']:<5} {r['title']}")
    print(f"{n_pass}/{len(table)} figures match the thesis -> {os.path.join(args.out, 'results.md')}")
    return 1 if args.strict and n_pass != len(table) else 0


def _load(path):
    from .scenario import Scenario, load_scenario
    return Scenario() if path is None else load_scenario(path)


def _cmd_analyze(args):
    from .analyze import analyze

    r = analyze(_load(args.scenario), out=args.out, progress=not args.quiet, seeds=args.seeds)
    g = r["gbar_critical"]
    print(f"desired poles {r['desired_poles']}, zeta {r['damping_ratio']:g}; spectral radius "
          f"{r['closed_loop_spectral_radius']:.5f}; critical Gbar delayed {g['delayed']:.5g} (nonlinear "
          f"{r['gbar_critical_nonlinear']['delayed']:.5g}), central {g['central']:.5g}; GM "
          f"{r['gain_margin']:.3f}, PM {r['phase_margin']:.1f} deg -> {os.path.join(args.out, 'analysis.md')}")
    return 0


def _cmd_sweep(args):
    from .errors import ParameterError
    from .sweeps import parse_grid_spec, sweep, write_sweep

    from .metrics import METRIC_KEYS
    if args.metric not in METRIC_KEYS:
        raise ParameterError(f"--metric {args.metric!r}: must be one of {', '.join(METRIC_KEYS)}")
    sc = _load(args.scenario)
    grid = dict(parse_grid_spec(g, sc) for g in args.grid)
    if len(grid) != len(args.grid):
        raise ParameterError("--grid: each key may be given once")
    if args.seeds < 1:
        raise ParameterError(f"--seeds = {args.seeds}: must be >= 1")
    executor = None
    if args.workers is not None:
        if args.workers < 1:
            raise ParameterError(f"--workers = {args.workers}: must be >= 1")
        from concurrent.futures import ProcessPoolExecutor
        executor = ProcessPoolExecutor(max_workers=args.workers) if args.workers > 1 else None
    try:
        table = sweep(sc, grid, seeds=args.seeds, executor=executor, progress=not args.quiet)
    finally:
        if executor is not None:
            executor.shutdown()
    keys = list(grid)
    mark = None
    if len(keys) == 2:
        d = sc.to_dict()
        vals = []
        for k in keys:
            node = d
            for part in k.split("."):
                node = node.get(part) if isinstance(node, dict) else None
            vals.append(node if isinstance(node, (int, float)) else None)
        mark = tuple(vals) if None not in vals else None
    write_sweep(table, args.out, metric=args.metric, mark=mark)
    n_div = int(sum(r["diverged"] for r in table))
    print(f"{len(table)} runs ({n_div} diverged) -> {args.out}")
    return 0


def _cmd_tune(args):
    from .tune import tune, write_tuning

    sc = _load(args.scenario) if args.scenario else None
    r = tune(sc, seeds=args.seeds, maxiter=args.maxiter, progress=not args.quiet)
    write_tuning(r, args.out)
    m, b = r["metrics"], r["references"]["Fig. 3-12b"]
    print(f"tuned {r['gains']}: p95 peak {m['p95_peak_abs_error_mm']:.3f} mm (Fig. 3-12b "
          f"{b['p95_peak_abs_error_mm']:.3f}), median TV {m['median_u_total_variation']:.2f} T/m (Fig. 3-12b "
          f"{b['median_u_total_variation']:.2f}) -> {os.path.join(args.out, 'tuning.md')}")
    return 0


def _cmd_compare_filters(args):
    from .compare import THESIS_SETTINGS, TUNED_SETTINGS, compare_filters, write_comparison
    from .scenario import load_scenario

    scenario = load_scenario(args.scenario) if args.scenario else None
    settings = dict(THESIS_SETTINGS) if args.thesis_gains else {}
    if args.kalman_low_chatter:
        settings["kalman"] = TUNED_SETTINGS["kalman-low-chatter"]
    result = compare_filters(scenario, seeds=args.seeds, settings=settings or None, progress=not args.quiet)
    paths = write_comparison(result, args.out)
    g = result["goal"]
    for name, r in result["placements"].items():
        verdict = "meets the goal" if r["goal"]["meets_goal"] else "goal not met"
        print(f"{name:<13} p95 peak {r['peak_abs_error_mm']['p95']:.3f} mm, median TV "
              f"{r['u_total_variation']['median']:.3g} T/m ({r['goal']['tv_ratio']:.2f}x below {g['baseline']}), "
              f"wall contact {r['wall_contact_rate']:.0%}: {verdict}")
    print(f"{len(result['seeds'])} seeds x {len(result['placements'])} placements in {result['runtime_s']:.1f} s "
          f"-> {paths['md']}")
    return 0


def _parser():
    p = argparse.ArgumentParser(prog="mrcontrol", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="command", required=True)

    s = sub.add_parser("simulate", help="run one scenario TOML file")
    s.add_argument("scenario", help="scenario TOML file (SI units)")
    s.add_argument("--out", default="mrcontrol-out", help="output directory (default: %(default)s)")
    s.set_defaults(func=_cmd_simulate)

    r = sub.add_parser("reproduce", help="rebuild the thesis's figures and compare with its numbers")
    r.add_argument("figures", nargs="*", metavar="FIGURE", help="figure ids or groups, e.g. 3-5b 3-10 (default all)")
    r.add_argument("--out", default="mrcontrol-results", help="output directory (default: %(default)s)")
    r.add_argument("--quiet", action="store_true", help="no progress bar")
    r.add_argument("--strict", action="store_true", help="exit with status 1 when a verdict fails")
    r.set_defaults(func=_cmd_reproduce)

    a = sub.add_parser("analyze", help="linear analysis: desired dynamics, stability limit, margins, noise paths")
    a.add_argument("scenario", nargs="?", help="scenario TOML file (default: the thesis's)")
    a.add_argument("--out", default="mrcontrol-analysis", help="output directory (default: %(default)s)")
    a.add_argument("--seeds", type=int, default=20, help="Monte-Carlo seeds per placement (default: %(default)s)")
    a.add_argument("--quiet", action="store_true", help="no progress bar")
    a.set_defaults(func=_cmd_analyze)

    w = sub.add_parser("sweep", help="run a grid of scenario values over seeds in batches")
    w.add_argument("scenario", help="scenario TOML file")
    w.add_argument("--grid", action="append", default=[], metavar="KEY=START:STOP:NUM",
                   help="a dotted scenario key and its values (START:STOP:NUM or V1,V2,...); repeat for more keys")
    w.add_argument("--seeds", type=int, default=1, help="noise seeds per grid point (default: %(default)s)")
    w.add_argument("--workers", type=int, default=None, help="worker processes (default: one per core for large sweeps)")
    w.add_argument("--metric", default="peak_abs_error_mm", help="metric of the heat map (default: %(default)s)")
    w.add_argument("--out", default="mrcontrol-sweep", help="output directory (default: %(default)s)")
    w.add_argument("--quiet", action="store_true", help="no progress bar")
    w.set_defaults(func=_cmd_sweep)

    t = sub.add_parser("tune", help="search the gains with scipy.optimize over batched runs")
    t.add_argument("scenario", nargs="?", help="scenario TOML file (default: the thesis's noise case, 70 mT/m)")
    t.add_argument("--seeds", type=int, default=20, help="noise seeds per candidate (default: %(default)s)")
    t.add_argument("--maxiter", type=int, default=25, help="generations of the search (default: %(default)s)")
    t.add_argument("--out", default="mrcontrol-tune", help="output directory (default: %(default)s)")
    t.add_argument("--quiet", action="store_true", help="no progress bar")
    t.set_defaults(func=_cmd_tune)

    c = sub.add_parser("compare-filters", help="run one noisy scenario under every filter placement over seeds")
    c.add_argument("scenario", nargs="?", default=None,
                   help="scenario TOML file (default: the thesis's noise case, +-0.1 mm, u_max = 70 mT/m)")
    c.add_argument("--seeds", type=int, default=50, help="noise seeds 0..N-1 per placement (default: %(default)s)")
    c.add_argument("--out", default="mrcontrol-compare", help="output directory (default: %(default)s)")
    c.add_argument("--thesis-gains", action="store_true",
                   help="use the thesis's gain set for each placement it gives one for, instead of the tuned ones")
    c.add_argument("--kalman-low-chatter", action="store_true",
                   help="run the Kalman estimator with the tuned set that cuts the chattering 3x (p95 peak ~0.77 mm)")
    c.add_argument("--quiet", action="store_true", help="no progress bar")
    c.set_defaults(func=_cmd_compare_filters)
    return p


def main(argv=None):
    """Entry point; returns the exit status (0 success, 1 a failed verdict with ``--strict``, 2 a usage
    or input error)."""
    args = _parser().parse_args(argv)
    try:
        return args.func(args)
    except MrcontrolError as exc:
        print(f"mrcontrol: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:
        print(f"mrcontrol: error: {exc.strerror or exc}: {exc.filename or ''}".rstrip(": "), file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("mrcontrol: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
