"""What python-control ``params`` cost per controller step: the old closed-over values against the new mechanism.

Before (``--before REV``, default ``ea7b93e``) every block closed over its numbers and a changed value
meant building the loop again; after (the working tree) every block declares python-control
``params`` and its kernel reads ``p``, prepared once per new params dict (``io_block``'s identity
check) or once per distinct member (the batched runner's ``stack_members``). Both trees are timed in one
run, the same snippet in two subprocesses whose ``PYTHONPATH`` is the old tree (exported with
``git archive REV mrcontrol`` into a temporary folder; the repository is never written to) and the
working tree; each checks that ``mrcontrol.__file__`` is the tree it should time.

Measured, best of ``--repeats`` (``time.perf_counter``), per controller step (the run's time divided by
its number of samples, 501 for the 1 s run) and, for the batched runner, per step per member:

(a) ``control.input_output_response(loop, T, 0, X0)`` on the default loop;
(b) a parameter change, ``controller.Gbar = 0.0006``: after, the same call with ``params={...}``;
    before, the loop rebuilt for the changed scenario (``build_loop(sc.updated(...))``), then run. The
    rebuild is reported on its own row (both trees), and after's one-off re-prepare of every block for
    the new values on another;
(c) the batched runner at B members (default 1000): ``mrcontrol.simulate_batch`` of B noisy scenarios
    that differ in seed and in Ḡ (both trees; metrics included), and after,
    ``mrcontrol.batch_response(loop, T, X0, params={"simulation.seed": list(range(B))}, record=["p"])``.
    The one-off setup (kernels built or members prepared and stacked, plan, initial states) is timed
    separately, and the stepping row (``run_kernels``) leaves it out: after, ``run_kernels`` prepares
    the members' values itself, and that time is subtracted.

Before and after must give the same ``p`` for (a): the script prints the largest difference.

Run from anywhere (about 20 s on 2 cores; ``--quick``: a 0.2 s run and B = 100, a few seconds)::

    python benchmarks/params_cost.py [--before ea7b93e] [--repeats 5] [--members 1000] [--quick]

Speed is reported here, never asserted in tests: timings depend on the machine and its load.
"""

import argparse
import io
import json
import os
import platform
import subprocess
import sys
import tarfile
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
GBAR = 0.0006


def _best(fn, repeats):
    """(best wall time of ``repeats`` calls, the last call's result)."""
    best, out = float("inf"), None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def worker(label, expect, duration, members, repeats):
    """Time one tree (run in a subprocess whose PYTHONPATH is that tree); print a JSON line."""
    import control
    import numpy as np

    import mrcontrol as mr
    from mrcontrol import batch

    where = Path(mr.__file__).resolve()
    if not where.is_relative_to(Path(expect).resolve()):
        sys.exit(f"{label}: imported {where}, not the tree under {expect} (an install shadows PYTHONPATH?)")

    sc = mr.Scenario().updated({"simulation.duration": duration})
    T = sc.simulation.times
    n_t = len(T)
    loop = mr.build_loop(sc)
    X0 = mr.initial_state(sc, loop)
    has_params = bool(getattr(loop, "params", None))
    r = {"label": label, "file": str(where), "n_t": n_t, "B": members}

    # (a) the default loop through python-control
    t, res = _best(lambda: control.input_output_response(loop, T, 0, X0), repeats)
    r["io"] = t / n_t
    r["p_final"] = np.asarray(res.outputs)[:, -1].tolist()

    # (b) one parameter changed
    changed = sc.updated({"controller.Gbar": GBAR})
    r["rebuild"], loop2 = _best(lambda: mr.build_loop(changed), repeats)
    if has_params:
        t, _ = _best(lambda: control.input_output_response(loop, T, 0, X0, params={"controller.Gbar": GBAR}),
                     repeats)
        r["io_changed"] = t / n_t
        values = {**loop.params, "controller.Gbar": GBAR}
        kernels = [s.kernel for s in loop.syslist if getattr(s, "kernel", None) is not None]
        r["reprepare"], _ = _best(lambda: [k.prepared(values) for k in kernels], repeats)
    else:
        X0c = mr.initial_state(changed, loop2)
        t, _ = _best(lambda: control.input_output_response(loop2, T, 0, X0c), repeats)
        r["io_changed"] = t / n_t

    # (c) the batched runner
    # members that really differ: their own noise and their own Ḡ
    scs = [sc.updated({"simulation.seed": s, "sensor.noise": "uniform", "controller.Gbar": 5e-4 + 1e-6 * s})
           for s in range(members)]
    t, _ = _best(lambda: mr.simulate_batch(scs), repeats)
    r["sb"] = t / (n_t * members)
    keep = ["p", "p_d", "u_sat"]
    if has_params:
        from mrcontrol.closed_loop import scenario_params

        def setup():
            lp = mr.build_loop(scs[0])
            pl = batch.plan(lp)
            ms = [scenario_params(s, pl.params) for s in scs]
            x0 = np.stack([mr.initial_state(s, lp) for s in scs], axis=1)
            return pl, ms, x0, [batch._prepared(rec, ms) for rec in pl.blocks]

        r["sb_setup"], (pl, ms, x0, _) = _best(setup, repeats)
        t, _ = _best(lambda: batch.run_kernels(pl, x0, T, keep, ms), repeats)
        # run_kernels prepares the members' values first (before, build_kernels did, in the setup)
        prep, _ = _best(lambda: [batch._prepared(rec, ms) for rec in pl.blocks], repeats)
        r["sb_run"] = (t - prep) / (n_t * members)

        seeds = {"simulation.seed": list(range(members))}
        t, _ = _best(lambda: mr.batch_response(loop, T, X0, params=seeds, record=["p"]), repeats)
        r["br"] = t / (n_t * members)

        def br_setup():
            pl = batch.plan(loop)
            ms, _ = batch._members(seeds, 0, pl.params)
            return [batch._prepared(rec, ms) for rec in pl.blocks]

        r["br_setup"], _ = _best(br_setup, repeats)
    else:
        from mrcontrol.closed_loop import build_kernels

        def setup():
            kernels = build_kernels(scs)
            lp = mr.build_loop(scs[0])
            x0 = np.stack([mr.initial_state(s, lp) for s in scs], axis=1)
            return batch.plan(lp, kernels), x0

        r["sb_setup"], (pl, x0) = _best(setup, repeats)
        t, _ = _best(lambda: batch.run_kernels(pl, x0, T, keep), repeats)
        r["sb_run"] = t / (n_t * members)
    print(json.dumps(r))


def _export(rev, dest):
    """``git archive REV mrcontrol`` unpacked into ``dest`` (the repository is only read)."""
    blob = subprocess.run(["git", "-C", str(ROOT), "archive", rev, "mrcontrol"], capture_output=True, check=True)
    with tarfile.open(fileobj=io.BytesIO(blob.stdout)) as tar:
        kwargs = {"filter": "data"} if hasattr(tarfile, "data_filter") else {}
        tar.extractall(dest, **kwargs)


def _run(label, tree, args):
    env = {**os.environ, "PYTHONPATH": str(tree), "MPLBACKEND": "Agg"}
    cmd = [sys.executable, str(Path(__file__).resolve()), "--worker", label, "--expect", str(tree),
           "--duration", str(args.duration), "--members", str(args.members), "--repeats", str(args.repeats)]
    proc = subprocess.run(cmd, cwd=tree, env=env, capture_output=True, text=True)
    if proc.returncode:
        sys.exit(f"{label} worker failed ({proc.returncode}):\n{proc.stderr.strip()}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def _g(v, scale=1.0):
    return "—" if v is None else f"{v * scale:.4g}"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--before", default="ea7b93e", help="the git revision without params (default %(default)s)")
    ap.add_argument("--repeats", type=int, default=5, help="timed repeats, best kept (default %(default)s)")
    ap.add_argument("--members", type=int, default=1000, help="B for the batched runner (default %(default)s)")
    ap.add_argument("--duration", type=float, default=1.0, help="simulated time, s (default %(default)s)")
    ap.add_argument("--quick", action="store_true", help="0.2 s, B = 100, 2 repeats")
    ap.add_argument("--worker", help=argparse.SUPPRESS)
    ap.add_argument("--expect", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.worker:
        return worker(args.worker, args.expect, args.duration, args.members, args.repeats)
    if args.quick:
        args.duration, args.members, args.repeats = 0.2, 100, 2
    if args.repeats < 1 or args.members < 1 or args.duration <= 0:
        ap.error("--repeats and --members must be at least 1, --duration positive")

    import control
    import numpy as np

    with tempfile.TemporaryDirectory() as tmp:
        _export(args.before, tmp)
        before = _run(f"before ({args.before})", Path(tmp), args)
    after = _run("after (working tree)", ROOT, args)

    n_t, B = after["n_t"], args.members
    us = 1e6
    rows = [
        ("(a) input_output_response, µs/step", before["io"], after["io"], us),
        ("(b) Gbar changed: run, µs/step", before["io_changed"], after["io_changed"], us),
        ("(b) build_loop(sc.updated(...)), ms", before["rebuild"], after["rebuild"], 1e3),
        ("(b) re-prepare all blocks, ms (one-off)", None, after.get("reprepare"), 1e3),
        (f"(c) simulate_batch B={B}, µs/step/member", before["sb"], after["sb"], us),
        ("(c)   its run_kernels, µs/step/member", before["sb_run"], after["sb_run"], us),
        ("(c)   its setup, ms (one-off)", before["sb_setup"], after["sb_setup"], 1e3),
        (f"(c) batch_response B={B}, µs/step/member", None, after.get("br"), us),
        ("(c)   its setup, ms (one-off)", None, after.get("br_setup"), 1e3),
    ]
    proc = platform.processor() or platform.machine()
    print(f"machine: {proc}, {os.cpu_count()} cores; Python {platform.python_version()}, numpy {np.__version__}, "
          f"python-control {control.__version__}")
    print(f"{n_t} samples ({args.duration:g} s), B = {B}, best of {args.repeats}; before = {args.before} "
          f"({before['file']}), after = {after['file']}")
    w = max(len(r[0]) for r in rows)
    print(f"\n{'quantity':<{w}} | {'before':>10} | {'after':>10} | {'after/before':>12}")
    print(f"{'-' * w}-+-{'-' * 10}-+-{'-' * 10}-+-{'-' * 12}")
    for name, b, a, scale in rows:
        ratio = None if a is None or b is None else a / b
        print(f"{name:<{w}} | {_g(b, scale):>10} | {_g(a, scale):>10} | {_g(ratio):>12}")
    diff = max(abs(x - y) for x, y in zip(before["p_final"], after["p_final"]))
    print(f"\n(a)'s final outputs, before vs after: largest difference {diff:.3g}")
    print("(b) before = the rebuilt loop run; after = the same loop run with params={'controller.Gbar': "
          f"{GBAR}}} (its re-prepare happens inside that run, once)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
