"""The ``mrcontrol`` command line.

``mrcontrol simulate FILE.toml --out DIR`` runs one scenario; ``mrcontrol reproduce [--out DIR]
[FIGURE ...]`` rebuilds the thesis's figures; ``compare-filters`` runs one noisy scenario under every
filter placement; ``analyze``, ``sweep`` and ``tune`` do the linear analysis, batched parameter sweeps
and gain tuning judged on held-out seeds. A bad scenario, key, value or option gives one line on
stderr and exit status 2, never a traceback. The outputs of a command appear in ``--out`` whole or not
at all (:func:`mrcontrol._io.output_dir`). Each option's default is its function's own.
"""

from __future__ import annotations

import argparse
import contextlib
import inspect
import io
import os
import signal
import sys
import threading
import warnings
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from . import _io
from . import _validate as _v
from ._format import num, percent
from .errors import MrcontrolError, ParameterError
from .limits import MAX_MAXITER, MAX_SEEDS

if TYPE_CHECKING:
    from .single_run import SimulationResult

__all__ = ["main", "timeseries_csv"]


def timeseries_csv(result: SimulationResult) -> str:
    """CSV text of a run: a header ``t,p_z,v_z,…`` (each signal per axis), one row per sample.

    Values keep full precision (17 significant digits, so each reads back as the same float).

    Parameters
    ----------
    result : SimulationResult
        What :func:`mrcontrol.simulate` returns.
    """
    from .closed_loop import LOOP_OUTPUTS
    from .single_run import signal as loop_signal

    resp = result.response
    cols, names = [resp.time], ["t"]
    for s in LOOP_OUTPUTS:
        rows = loop_signal(resp, s)
        for i, axis in enumerate(result.scenario.axes):
            cols.append(rows[i])
            names.append(f"{s}_{axis}")
    buf = io.StringIO()
    np.savetxt(buf, np.column_stack(cols), delimiter=",", header=",".join(names), comments="", fmt="%.17g")
    return buf.getvalue()


def _cmd_simulate(args):
    from .plotting import plot_run, save_figure
    from .scenario import load_scenario
    from .single_run import simulate

    scenario = load_scenario(args.scenario)
    with _fallbacks() as fell:
        result = simulate(scenario, engine=args.engine)
    for line in fell:                     # the compiled engine fell back: one line, not a warning's two
        print(line, file=sys.stderr)
    csv = timeseries_csv(result)
    fig = plot_run(result, title=_io.printable_name(os.path.basename(args.scenario)))
    save_figure(fig, os.path.join(args.out, "plot.png"))
    _io.write_text(os.path.join(args.out, "timeseries.csv"), csv)
    _io.write_json(os.path.join(args.out, "metrics.json"), result.metrics)
    m = result.metrics
    print(f"peak |e| {m['peak_abs_error_mm']:.4g} mm, max |u| {m['max_abs_u'] * 1e3:.4g} mT/m, "
          f"wall contact {m['wall_contact']}, diverged {m['diverged']} -> {args.destination}")
    return 0


def _shown(args, path):
    """Where an output file will be once the staged outputs are moved in (``path`` may be relative)."""
    return os.path.join(args.destination, os.path.relpath(os.path.join(args.out, path), args.out))


def _cmd_reproduce(args):
    from .studies.reproduce import reproduce

    table = reproduce(args.figures, out=args.out, progress=not args.quiet)
    n_pass = sum(r["verdict"] == "pass" for r in table.values())
    for i, r in table.items():
        print(f"Fig. {i:<6} {r['verdict']:<5} {r['title']}")
    print(f"{n_pass}/{len(table)} figures match the thesis -> {_shown(args, 'results.md')}")
    return 1 if args.strict and n_pass != len(table) else 0


def _load(path):
    from .scenario import Scenario, load_scenario
    return Scenario() if path is None else load_scenario(path)


def _cmd_analyze(args):
    from .studies.analysis_report import analyze
    from .studies.analysis_text import break_name

    _v.integer("--seeds", args.seeds, ge=1, le=MAX_SEEDS)      # analyze checks it too, as seeds
    r = analyze(_load(args.scenario), out=args.out, progress=not args.quiet, seeds=args.seeds)
    g, s = r["gbar_critical"], r["margins"]["smallest"]
    rho = r["closed_loop_spectral_radius"]
    gm = ("GM none (no phase crossover)" if s["gain_margin"] is None else
          f"GM {num(s['gain_margin'])} (broken {break_name(s['gain_margin_at'])}, "
          f"{num(s['phase_crossover_rad_s'])} rad/s)")
    pm = ("PM none (no gain crossover)" if s["phase_margin_deg"] is None else
          f"PM {num(s['phase_margin_deg'])} deg (broken {break_name(s['phase_margin_at'])}, "
          f"{num(s['gain_crossover_rad_s'])} rad/s)")
    print(f"desired poles {', '.join(num(complex(*p).real) for p in r['desired_poles'])}, zeta "
          f"{num(r['damping_ratio'])}; spectral radius {num(rho)} ({'stable' if rho < 1 else 'unstable'}); "
          f"critical Gbar delayed {num(g['delayed'])} (nonlinear {num(r['gbar_critical_nonlinear']['delayed'])}), "
          f"central {num(g['central'])}; smallest margins {gm}, {pm} -> "
          f"{_shown(args, 'analysis.md')}")
    return 0


def _cmd_sweep(args):
    from .errors import ParameterError
    from .metrics import METRIC_KEYS
    from .studies.sweep import parse_grid_spec, sweep, write_sweep
    if args.metric not in METRIC_KEYS:
        raise ParameterError(f"--metric {args.metric!r}: must be one of {', '.join(METRIC_KEYS)}")
    sc = _load(args.scenario)
    grid = dict(parse_grid_spec(g, sc) for g in args.grid)
    if len(grid) != len(args.grid):
        raise ParameterError("--grid: each key may be given once")
    if args.seeds is not None and args.seeds < 1:
        raise ParameterError(f"--seeds = {args.seeds}: must be >= 1")
    if args.seeds is not None and "simulation.seed" in grid:
        raise ParameterError("--seeds and --grid simulation.seed both set the seeds; give only one")
    if args.workers is not None and args.workers < 1:
        raise ParameterError(f"--workers = {args.workers}: must be >= 1")
    import math

    from . import _pool
    members = math.prod(len(v) for v in grid.values()) * (args.seeds or 1)    # no more processes than this
    # one worker: in this process (a thread), never the default pool of one worker per core; workers die
    # with this process, and an error or an interrupt kills them (see mrcontrol._pool)
    with _pool.executor(args.workers, jobs=members, name="--workers") as executor:
        table = sweep(sc, grid, seeds=args.seeds, executor=executor, progress=not args.quiet)
    # the scenario's own point marked (off the grid: named in the legend), its limits drawn
    written = write_sweep(table, args.out, metric=args.metric, scenario=sc)
    n_div = int(sum(r["diverged"] for r in table))
    picture = f" -> {_shown(args, written['figure'])}" if written["figure"] else ""
    print(f"{len(table)} runs ({n_div} diverged) -> {args.destination}; {written['message']}{picture}")
    return 0


def _cmd_tune(args):
    from .errors import ParameterError
    from .studies.tune import seed_sets, tune, write_tuning

    seeds, held = seed_sets(args.seeds, args.validation_seeds, names=("--seeds", "--validation-seeds"))
    _v.integer("--maxiter", args.maxiter, ge=0, le=MAX_MAXITER)
    if args.tv_bound is not None and not 0 < args.tv_bound < float("inf"):
        raise ParameterError(f"--tv-bound = {args.tv_bound}: must be a finite number > 0 (T/m)")
    if not 0 <= args.wall_margin < float("inf"):
        raise ParameterError(f"--wall-margin = {args.wall_margin}: must be a finite number >= 0 (mm)")
    sc = _load(args.scenario) if args.scenario is not None else None
    r = tune(sc, seeds=seeds, validation_seeds=held, tv_bound=args.tv_bound, wall_margin_mm=args.wall_margin,
             maxiter=args.maxiter, progress=not args.quiet, source=args.scenario)
    write_tuning(r, args.out)
    v, d = r["validation"], r["dynamics"]
    b, name = (v["start"], "start") if r["start"] is not None else (v["references"]["Fig. 3-12b"], "Fig. 3-12b")
    gains = " ".join(f"{k.split('.')[-1]}={num(x)}" for k, x in r["gains"].items())
    print(f"tuned {gains} (zeta {num(d['damping_ratio'])}, omega_n {num(d['natural_frequency_rad_s'])} rad/s); "
          f"on {len(held)} held-out seeds: p95 peak {num(v['p95_peak_abs_error_mm'])} mm ({name} "
          f"{num(b['p95_peak_abs_error_mm'])}), wall contact {percent(v['wall_contact_fraction'])} ({name} "
          f"{percent(b['wall_contact_fraction'])}), median TV {num(v['median_u_total_variation'])} T/m ({name} "
          f"{num(b['median_u_total_variation'])}; bound {num(r['tuning_set']['tv_bound'])}, "
          f"{r['tuning_set']['tv_bound_from']}) -> {_shown(args, 'tuning.md')}, "
          f"{_shown(args, 'tuned.toml')}")
    if not v["meets_wall_goal"]:
        print(f"WALL GOAL NOT MET: {percent(v['wall_contact_fraction'])} of the held-out seeds touch the wall"
              f"{' or diverge' if v['diverged_any'] else ''} (goal: at most {percent(r['wall_goal'])}); a larger "
              f"--tv-bound trades chattering for distance from the wall")
    return 0


_FRONTIER_OPTIONS = {"tuning_seeds": "--tuning-seeds", "held_out_seeds": "--held-out-seeds", "budget": "--budget"}


def _cmd_frontier(args):
    from .scenario import load_scenario
    from .studies.frontier import check_budget, frontier, frontier_seeds, pareto_lines, write_frontier

    if args.kalman_low_chatter:
        raise ParameterError("--kalman-low-chatter does not apply to --frontier (every placement is tuned)")
    opts = {k: getattr(args, k) if getattr(args, k) is not None else _default(frontier, k) for k in _FRONTIER_OPTIONS}
    check_budget(opts["budget"], "--budget")
    opts["tuning_seeds"], opts["held_out_seeds"] = frontier_seeds(
        opts["tuning_seeds"], opts["held_out_seeds"], names=("--tuning-seeds", "--held-out-seeds"))
    scenario = load_scenario(args.scenario) if args.scenario is not None else None
    label = _io.printable_name(os.path.basename(args.scenario)) if args.scenario is not None else None
    r = frontier(scenario, progress=not args.quiet, label=label, **opts)
    write_frontier(r, args.out)
    b, source = r["baseline"], next(p["source"] for p in r["points"] if p["kind"] == "baseline")
    print(f"baseline {source}: p95 peak "
          f"{num(b['p95_peak_abs_error_mm'])} mm, median TV {num(b['median_u_total_variation'])} T/m, wall contact "
          f"{percent(b['wall_contact_fraction'])} on {len(r['held_out_seeds'])} held-out seeds")
    for line in pareto_lines(r):              # each distinct point once, the caps that kept it named together
        print(line)
    print(f"{len(r['points'])} points in {num(r['runtime_s'])} s -> {_shown(args, 'frontier.md')}, "
          f"{_shown(args, 'frontier.csv')}, {_shown(args, 'frontier.png')}")
    return 0


def _cmd_compare_filters(args):
    from .presets import SETTINGS_PRESETS, TUNED_SETTINGS
    from .scenario import load_scenario
    from .studies._seeds import seed_list
    from .studies.filter_comparison import compare_filters, write_comparison

    if args.frontier:
        return _cmd_frontier(args)
    given = [flag for k, flag in _FRONTIER_OPTIONS.items() if getattr(args, k) is not None]
    if given:
        raise ParameterError(f"{', '.join(given)}: only with --frontier")
    seed_list(args.seeds, "--seeds", counts_only=True)        # compare_filters checks it too, as seeds

    scenario = load_scenario(args.scenario) if args.scenario is not None else None
    label = _io.printable_name(os.path.basename(args.scenario)) if args.scenario is not None else None
    settings = dict(SETTINGS_PRESETS[args.settings])
    if args.kalman_low_chatter:
        settings["kalman"] = TUNED_SETTINGS["kalman-low-chatter"]
    result = compare_filters(scenario, seeds=args.seeds, settings=settings, progress=not args.quiet, label=label)
    paths = write_comparison(result, args.out)
    g = result["goal"]
    print(f"baseline: {g['baseline']}")
    for name, r in result["placements"].items():
        verdict = "meets the goal" if r["goal"]["meets_goal"] else "goal not met"
        print(f"{name:<13} p95 peak {r['peak_abs_error_mm']['p95']:#.4g} mm, median TV "
              f"{r['u_total_variation']['median']:#.4g} T/m, {r['goal']['tv_vs_baseline']}, "
              f"wall contact {r['wall_contact_rate']:.0%}: {verdict}; settings: {r['source']}")
    print(f"{len(result['seeds'])} seeds x {len(result['placements'])} placements in {result['runtime_s']:#.4g} s "
          f"-> {_shown(args, paths['md'])}")
    return 0


def _cmd_diagram(args):
    from .closed_loop import build_loop
    from .drawing import diagram

    loop = build_loop(_load(args.scenario))
    d = diagram(loop, out=args.out)
    print(d.connections)
    print(f"{len(loop.syslist)} blocks -> {', '.join(_shown(args, os.path.basename(p)) for p in d.files)}")
    return 0


def _cmd_defaults(args):
    from .toml_text import default_scenario_toml

    sys.stdout.write(default_scenario_toml())
    return 0


def _default(func, name):
    """The default of ``func``'s parameter ``name``: one home for each default, the function's own."""
    return inspect.signature(func).parameters[name].default


def _parser(command=None):
    """The command line's parser; given the ``command`` about to run, with only that command's parser
    (the others import the modules they describe: python-control, scipy, matplotlib)."""
    from . import __version__
    p = _Parser(prog="mrcontrol", description=__doc__.splitlines()[0].replace("``", ""))
    p.add_argument("--version", action="version", version=f"mrcontrol {__version__}")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)
    commands = _commands()
    for add in [commands[command]] if command in commands else commands.values():
        add(sub)
    return p


def _commands():
    """Each command's name → the function that adds its parser, in the order ``--help`` lists them."""
    return {"simulate": _add_simulate, "reproduce": _add_reproduce, "analyze": _add_analyze, "sweep": _add_sweep,
            "tune": _add_tune, "compare-filters": _add_compare_filters, "diagram": _add_diagram,
            "defaults": _add_defaults}


def _add_diagram(sub):
    g = sub.add_parser("diagram", help="draw the scenario's block diagram (Fig. 3-1): DOT, Mermaid, SVG",
                       description="Print the connections of the scenario's closed loop and write diagram.dot, "
                       "diagram.mmd (Mermaid) and diagram.svg, read from the live interconnection. The SVG is "
                       "drawn by Graphviz's dot if it is on PATH, else with matplotlib.")
    g.add_argument("scenario", nargs="?", help="scenario TOML file (default: the thesis's)")
    g.add_argument("--out", default="mrcontrol-diagram", help="output directory (default: %(default)s)")
    g.set_defaults(func=_cmd_diagram)


def _add_defaults(sub):
    d = sub.add_parser("defaults", help="print the complete default scenario as commented TOML",
                       description="Print the complete default scenario (the thesis's Fig. 3-5b run) as TOML, "
                       "each key with its meaning, unit and range; it loads back to the default exactly. "
                       "Start a scenario file from it: mrcontrol defaults > my.toml")
    d.set_defaults(func=_cmd_defaults)


def _out_and_quiet(cmd, out):
    cmd.add_argument("--out", default=out, help="output directory (default: %(default)s)")
    cmd.add_argument("--quiet", action="store_true", help="no progress bar")


def _add_simulate(sub):
    from .single_run import ENGINES
    s = sub.add_parser("simulate", help="run one scenario TOML file")
    s.add_argument("scenario", help="scenario TOML file (SI units)")
    s.add_argument("--out", default="mrcontrol-out", help="output directory (default: %(default)s)")
    s.add_argument("--engine", choices=ENGINES, default=None,
                   help="the batched kernels or control.input_output_response (the same bits), or the kernels "
                        "compiled by numba (within 1e-12; pip install 'mrcontrol[compiled]') (default: compiled "
                        "when $MRCONTROL_ENGINE is compiled, else batched)")
    s.set_defaults(func=_cmd_simulate)


def _add_reproduce(sub):
    from .studies.reproduce import figure_ids
    r = sub.add_parser("reproduce", help="rebuild the thesis's figures and compare with its numbers",
                       epilog=f"figure ids: {', '.join(figure_ids())}; a group is a prefix such as 3-10")
    r.add_argument("figures", nargs="*", metavar="FIGURE", help="figure ids or groups, e.g. 3-5b 3-10 (default all)")
    _out_and_quiet(r, "mrcontrol-results")
    r.add_argument("--strict", action="store_true", help="exit with status 1 when a verdict fails")
    _engine_option(r)
    r.set_defaults(func=_cmd_reproduce)


def _add_analyze(sub):
    from .studies.analysis_report import analyze
    a = sub.add_parser("analyze", help="linear analysis: desired dynamics, stability limit, margins, noise paths")
    a.add_argument("scenario", nargs="?", help="scenario TOML file (default: the thesis's)")
    a.add_argument("--seeds", type=int, default=_default(analyze, "seeds"),
                   help=f"Monte-Carlo seeds per placement, 1 to {MAX_SEEDS} (default: %(default)s)")
    _out_and_quiet(a, "mrcontrol-analysis")
    a.set_defaults(func=_cmd_analyze)


def _add_sweep(sub):
    from .metrics import METRIC_KEYS
    from .studies.sweep import write_sweep
    w = sub.add_parser("sweep", help="run a grid of scenario values over seeds in batches",
                       epilog=f"metrics (for --metric, and the columns of sweep.csv): {', '.join(METRIC_KEYS)}")
    w.add_argument("scenario", help="scenario TOML file")
    w.add_argument("--grid", action="append", default=[], metavar="KEY=START:STOP:NUM",
                   help="a dotted scenario key and its values (START:STOP:NUM or V1,V2,...); repeat for more keys")
    w.add_argument("--seeds", type=int, default=None,
                   help="noise seeds 0..N-1 per grid point (default: the scenario's simulation.seed)")
    w.add_argument("--workers", type=int, default=None,
                   help="worker processes (default: one per core for large sweeps)")
    w.add_argument("--metric", default=_default(write_sweep, "metric"),
                   help="metric of the picture: a line plot for one --grid key, a heat map for two, heat maps "
                        "for three or more (default: %(default)s)")
    _out_and_quiet(w, "mrcontrol-sweep")
    _engine_option(w)
    w.set_defaults(func=_cmd_sweep)


def _add_tune(sub):
    from .studies.tune import tune
    t = sub.add_parser("tune", help="search the gains with scipy.optimize over batched runs, judged on "
                                    "held-out seeds")
    t.add_argument("scenario", nargs="?", help="scenario TOML file; its own settings are the starting point: the "
                   "search starts from them, the default --tv-bound is theirs, and tuning.md judges the result "
                   "against them (default: the thesis's noise case, 70 mT/m, from Fig. 3-12b's gains)")
    t.add_argument("--seeds", type=int, default=_default(tune, "seeds"),
                   help="tuning seeds 0..N-1 per candidate (default: %(default)s)")
    t.add_argument("--validation-seeds", type=int, default=_default(tune, "validation_seeds"),
                   help="held-out seeds 1000..999+N the result, the starting point and the thesis's sets are "
                        "judged on "
                        "(default: %(default)s)")
    t.add_argument("--wall-margin", type=float, default=_default(tune, "wall_margin_mm"),
                   help="margin (mm) the tuning seeds' normal 1st percentile of the wall clearance must keep "
                        "(default: %(default)s)")
    t.add_argument("--tv-bound", type=float, default=_default(tune, "tv_bound"),
                   help="largest median u_total_variation (T/m) allowed (default: the starting point's on the "
                        "tuning seeds: the scenario file's own settings, or Fig. 3-12b's without a file)")
    t.add_argument("--maxiter", type=int, default=_default(tune, "maxiter"),
                   help=f"generations of the search, 0 (the first population only) to {MAX_MAXITER} "
                        "(default: %(default)s)")
    _out_and_quiet(t, "mrcontrol-tune")
    _engine_option(t)
    t.set_defaults(func=_cmd_tune)


def _add_compare_filters(sub):
    from .presets import SETTINGS_PRESETS
    from .studies.filter_comparison import compare_filters
    c = sub.add_parser("compare-filters", help="run one noisy scenario under every filter placement over seeds",
                       description="Run one noisy scenario under every filter placement over the seeds 0..N-1. "
                       "By default every placement runs the scenario's own controller and filter settings; "
                       "only the placement changes. The baseline of the goal is placement none.")
    c.add_argument("scenario", nargs="?", default=None,
                   help="scenario TOML file (default: the thesis's noise case, ±0.1 mm, u_max = 70 mT/m, whose "
                   "own controller is Fig. 3-12b's: Gbar 0.0002, Ktsm 370, gamma 0.6, lam 50, Kd 20, Kp 100)")
    c.add_argument("--seeds", type=int, default=_default(compare_filters, "seeds"),
                   help="noise seeds 0..N-1 per placement (default: %(default)s)")
    c.add_argument("--settings", choices=tuple(SETTINGS_PRESETS), default=_default(compare_filters, "settings"),
                   help="per-placement settings: 'scenario' = the scenario's own for every placement; 'thesis' = "
                   "the thesis's gain set for each placement it gives one for (Figs. 3-12b, 3-15a, 3-15b, 3-17a, "
                   "3-18c; kalman and observer keep the scenario's own); 'tuned' = 'thesis' plus the tuned Kalman "
                   "set (seeds 1000-1249) and the tuned disturbance observer set (grid on seeds 1000-1039, chosen "
                   "on 2000-2199), so the kalman and observer rows change too. A set replaces only the keys it "
                   "names (default: %(default)s)")
    c.add_argument("--kalman-low-chatter", action="store_true",
                   help="run the Kalman estimator with the tuned set that cuts the chattering 3x below Fig. 3-12b "
                   "(p95 peak ~0.77 mm), with any --settings")
    from .studies.frontier import MIN_HELD_OUT, frontier
    c.add_argument("--frontier", action="store_true",
                   help="tune every placement's gains and filter knob per p95-peak cap on the tuning seeds, then "
                   "judge them, the thesis's sets and the baseline on disjoint held-out seeds: the Pareto frontier "
                   "of median TV against p95 peak (frontier.md, .csv, .json, .png)")
    c.add_argument("--tuning-seeds", type=int, default=None, metavar="N",
                   help=f"with --frontier: tuning seeds 0..N-1 (default: {_default(frontier, 'tuning_seeds')})")
    c.add_argument("--held-out-seeds", type=int, default=None, metavar="N",
                   help=f"with --frontier: held-out seeds 1000..999+N, N >= {MIN_HELD_OUT} "
                   f"(default: {_default(frontier, 'held_out_seeds')})")
    c.add_argument("--budget", type=int, default=None, metavar="N",
                   help=f"with --frontier: candidate sets per placement and cap "
                   f"(default: {_default(frontier, 'budget')})")
    _out_and_quiet(c, "mrcontrol-compare")
    _engine_option(c)
    c.set_defaults(func=_cmd_compare_filters)


def _engine_option(p):
    from .engine import ENGINE_ENV, KERNEL_ENGINES
    p.add_argument("--engine", dest="kernel_engine", choices=KERNEL_ENGINES, default=None,
                   help=f"the engine of every run: the numpy kernels, or the same kernels compiled by numba "
                        f"(within 1e-12; pip install 'mrcontrol[compiled]'; each loop structure compiles once, "
                        f"then loads from the disk cache) (default: ${ENGINE_ENV}, else numpy)")


@contextlib.contextmanager
def _study_engine(args):
    """The study's engine set for this process and its workers (``$MRCONTROL_ENGINE``, restored after), and
    after the command, for the compiled engine, one line saying so, with each block it fell back on."""
    from .compiled import numba_version
    from .engine import ENGINE_ENV, default_engine

    saved = os.environ.get(ENGINE_ENV)
    if args.kernel_engine is not None:
        os.environ[ENGINE_ENV] = args.kernel_engine
    try:
        engine = default_engine()                     # a bad $MRCONTROL_ENGINE: refused in one line
        if engine == "compiled" and numba_version() is None:      # refused before any run, naming the extra
            raise ParameterError("the compiled engine needs numba: pip install 'mrcontrol[compiled]'")
        with _fallbacks() as fell:
            yield
        if engine == "compiled":                      # the default (numpy) goes without saying
            print(f"engine: compiled (numba {numba_version()}, disk cache {_cache_shown()})"
                  + "".join(f"; {line}" for line in dict.fromkeys(fell)))
    finally:
        if saved is None:
            os.environ.pop(ENGINE_ENV, None)
        else:
            os.environ[ENGINE_ENV] = saved


@contextlib.contextmanager
def _fallbacks():
    """The compiled engine's fallback warnings inside the block, caught as one line each (the list given),
    every other warning passed on as it was."""
    from .compiled import CompiledFallbackWarning

    fell: list[str] = []
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", CompiledFallbackWarning)
        yield fell
        fell += [_oneline(w.message) for w in caught if issubclass(w.category, CompiledFallbackWarning)]
    for w in caught:
        if not issubclass(w.category, CompiledFallbackWarning):
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)


def _cache_shown():
    from .compiled_cache import cache_dir
    where = cache_dir()
    return "off" if where is None else _io.printable_name(str(where))


class _Once(argparse._StoreAction):
    """An option's value, refused when the option is given twice (the first value would be dropped in silence)."""

    def __call__(self, parser, namespace, values, option_string=None):
        given = namespace.__dict__.setdefault("_given", set())
        if option_string is not None and self.dest in given:
            parser.error(f"{'/'.join(self.option_strings)}: given more than once; give it once")
        given.add(self.dest)
        super().__call__(parser, namespace, values, option_string)


class _Parser(argparse.ArgumentParser):
    """argparse that reports a usage error in one line (exit status 2), like every other error, and
    refuses an option given twice."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.register("action", None, _Once)
        self.register("action", "store", _Once)

    def error(self, message):
        self.exit(2, f"mrcontrol: error: {message} (see {self.prog} --help)\n")


def _on_sigterm(signum, frame):
    raise KeyboardInterrupt


def _run(args):
    # The command, with its outputs staged: they appear in --out whole, or not at all.
    if hasattr(args, "kernel_engine"):
        func = args.func
        del args.func

        def study(args):
            with _study_engine(args):
                return func(args)
        args.func = study
    if getattr(args, "out", None) is None:
        return args.func(args)
    # The report names where the outputs will be, so it is held back until they are there: a run whose
    # outputs cannot be moved in prints only its error. A name that is not UTF-8 is shown as U+FFFD.
    args.destination = _io.printable_name(args.out)
    report = io.StringIO()
    with _io.output_dir(args.out) as stage:
        args.out = stage
        with contextlib.redirect_stdout(report):
            status = args.func(args)
    sys.stdout.write(report.getvalue())
    return status


def main(argv: Sequence[str] | None = None) -> int | str | None:
    """Entry point; returns the exit status (0 success, 1 a failed verdict with ``--strict``, 2 a usage
    or input error, 130 interrupted).

    Parameters
    ----------
    argv : list of str, optional
        The arguments after ``mrcontrol`` (default: ``sys.argv[1:]``).
    """
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv == ["--version"]:             # without the commands' parsers, which import python-control
        from . import __version__
        print(f"mrcontrol {__version__}")
        return 0
    try:
        args = _parser(argv[0] if argv else None).parse_args(argv)
    except SystemExit as exc:             # --help (0) or a usage error, already reported in one line (2)
        return exc.code
    from concurrent.futures import BrokenExecutor
    old = signal.signal(signal.SIGTERM, _on_sigterm) if threading.current_thread() is threading.main_thread() else None
    try:
        return _run(args)
    except MrcontrolError as exc:
        print(f"mrcontrol: error: {_oneline(exc)}", file=sys.stderr)
        return 2
    except BrokenExecutor:                # a worker process killed (kill -9, out of memory) mid-run
        print("mrcontrol: error: a worker process died before its work was done (killed, or out of memory?); "
              "no output written", file=sys.stderr)
        return 2
    except OSError as exc:
        where = _io.printable_name(os.fsdecode(exc.filename)) if exc.filename else ""
        print(f"mrcontrol: error: {_oneline(exc.strerror or exc)}: {where}".rstrip(": "), file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("mrcontrol: interrupted; no output written", file=sys.stderr)
        return 130
    finally:
        if old is not None:
            signal.signal(signal.SIGTERM, old)


def _oneline(text):
    return " ".join(str(text).split())
