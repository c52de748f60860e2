"""The ``mrcontrol`` command line.

``mrcontrol simulate FILE.toml --out DIR`` runs one scenario; ``mrcontrol reproduce [--out DIR]
[FIGURE ...]`` rebuilds the thesis's figures. A bad scenario, key or value gives one line on stderr and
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
