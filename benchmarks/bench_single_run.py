"""Wall time of one 5 s thesis run (default scenario, Fig. 3-5b), engine by engine, side by side.

One run of the default scenario (``--noise``: with ``sensor.noise = "uniform"``), timed ``--repeat`` times
each, the repetitions interleaved (every path once, then again, ...) so that all see the same machine
load; the minimum and the median are printed:

* the fast path ``mrcontrol.simulate(sc)`` (batched kernels, one member; builds the loop and computes
  the metrics), and the batched engine alone on a prebuilt loop (``mrcontrol.batch.loop_response``);
* the python-control path ``mrcontrol.simulate(sc, engine="python-control")`` and, alone,
  ``control.input_output_response(loop, t, 0, x0)`` on a prebuilt ``build_loop`` loop (an
  ``OrderedLoop``: one pass over the blocks in feedthrough order), what a python-control user pays;
* seven plain ``control.nlsys`` blocks (``reference_loops.run_plain(sc)``, and its
  ``input_output_response`` alone on a prebuilt ``reference_loops.plain_loop``);
* for context, the same mrcontrol loop under python-control's stock sweep (a plain
  ``control.InterconnectedSystem`` sharing the OrderedLoop's ``__dict__``);

then the ratios (python-control path / plain nlsys, whose goal is <= 1.3; fast / python-control; fast /
plain), a per-block table (the cost of one ``sys._out`` / ``sys._rhs`` call at the state of t = 1 s, the
calls per step each loop makes, counted by wrapping every block's ``outfcn`` / ``updfcn``, and their
product), and the engines' agreement: max |Δp| fast vs python-control (must be 0.0), vs the stock sweep
(0.0) and vs the plain loop (the reference, within 1e-9). A step is one sample of the run (one pass of
``input_output_response``'s time loop: one ``_out`` and one ``_rhs`` of the loop): 2501 for 5 s.

Nothing here fails on speed; the script exits with a message if the engines disagree.

Run:  python benchmarks/bench_single_run.py [--repeat 5] [--noise] [--duration 5]
Smoke run:  python benchmarks/bench_single_run.py --repeat 1 --duration 0.5
"""

import argparse
import statistics
import sys
import time
import timeit
from pathlib import Path

import control
import numpy as np

import mrcontrol as mr

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _bench import g4, machine_line, reference_loops  # noqa: E402

from mrcontrol.batch import loop_response

#: The state and inputs of the per-block table are taken at this time of the run (s), or at its end.
PROBE_TIME = 1.0
#: Steps over which the per-block calls are counted.
COUNT_STEPS = 200


def stock_loop(loop):
    """The same loop under python-control's own sweep: a plain InterconnectedSystem sharing its state."""
    stock = control.InterconnectedSystem.__new__(control.InterconnectedSystem)
    stock.__dict__.update(loop.__dict__)
    return stock


def plain_noise(sc, n_t):
    """The plain loop's input: the scenario's seeded noise table, as ``run_plain`` makes it."""
    return mr.noise_table(sc.sensor, n_t, 1, np.random.default_rng(sc.simulation.seed))[0]


def run_io(loop, t, u, x0):
    with np.errstate(all="ignore"):
        return control.input_output_response(loop, t, u, x0)


def timed_paths(sc, repeat):
    """Every path's wall times (s), interleaved, and one response of each."""
    rl = reference_loops()
    t = sc.simulation.times
    loop = mr.build_loop(sc)
    x0 = mr.initial_state(sc, loop)
    stock = stock_loop(loop)
    plain = rl.plain_loop(sc)
    px0 = rl.plain_initial_state(sc)
    noise = plain_noise(sc, len(t))
    paths = {
        "fast": ("mr.simulate(sc)  [batched engine]", lambda: mr.simulate(sc).response),
        "fast_io": ("  batched loop_response, prebuilt loop", lambda: loop_response(loop, t, x0)),
        "pc": ('mr.simulate(sc, engine="python-control")', lambda: mr.simulate(sc, engine="python-control").response),
        "pc_io": ("  input_output_response, prebuilt OrderedLoop", lambda: run_io(loop, t, 0, x0)),
        "plain": ("reference_loops.run_plain(sc)  [plain nlsys]", lambda: rl.run_plain(sc)),
        "plain_io": ("  input_output_response, prebuilt plain loop", lambda: run_io(plain, t, noise, px0)),
        "stock_io": ("input_output_response, stock sweep (context)", lambda: run_io(stock, t, 0, x0)),
    }
    paths.update(compiled_paths(sc))
    times = {k: [] for k in paths}
    resp = {}
    for _ in range(repeat):
        for key, (_, fn) in paths.items():
            t0 = time.perf_counter()
            resp[key] = fn()
            times[key].append(time.perf_counter() - t0)
    labels = {k: label for k, (label, _) in paths.items()}
    return labels, times, resp, (loop, x0, stock, plain, px0, noise)


def compiled_paths(sc):
    """With numba installed: the compiled engine (``mr.simulate(sc, engine="compiled")``, compiled once
    first, the compile time printed) and the hand-written numba loop of benchmarks/floor_numba.py, the
    floor (a 1-D scenario without noise or with the thesis's uniform noise)."""
    if mr.compiled.numba_version() is None:
        print("numba is not installed: no compiled-engine or floor rows (pip install 'mrcontrol[compiled]')")
        return {}
    import floor_numba
    t0, c0 = time.perf_counter(), time.process_time()
    mr.simulate(sc, engine="compiled")
    print(f"compiled engine: first run (compiles, or loads from the disk cache) {g4(time.perf_counter() - t0)} s wall, "
          f"{g4(time.process_time() - c0)} s CPU")
    inputs = floor_numba.floor_inputs([sc])
    t0 = time.perf_counter()
    floor_numba.floor_run(inputs)
    print(f"floor: first call (compiles) {g4(time.perf_counter() - t0)} s")
    return {"compiled": ('mr.simulate(sc, engine="compiled")', lambda: mr.simulate(sc, engine="compiled").response),
            "floor": ("floor_numba.floor_run  [hand-written numba loop]", lambda: floor_numba.floor_run(inputs))}


def max_dp(a, b):
    return float(np.max(np.abs(mr.signal(a, "p") - mr.signal(b, "p"))))


def check_agreement(resp):
    """Print max |Δp| between the engines; exit if they disagree."""
    fast, pc, stock, plain = resp["fast"], resp["pc"], resp["stock_io"], resp["plain"]
    d_pc, d_stock, d_plain = max_dp(fast, pc), max_dp(fast, stock), max_dp(fast, plain)
    same = (np.array_equal(fast.outputs, pc.outputs) and np.array_equal(fast.states, pc.states)
            and np.array_equal(fast.time, pc.time))
    print("agreement (p, m):")
    print(f"  max |Δp| fast vs python-control     {d_pc!r}   (all outputs and states bit-identical: {same})")
    print(f"  max |Δp| fast vs stock sweep        {d_stock!r}")
    print(f"  max |Δp| fast vs plain nlsys (ref.) {g4(d_plain)}   (tolerance 1e-9)")
    bad = []
    if d_pc != 0.0 or not same:
        bad.append(f"batched vs python-control differ (max |Δp| = {d_pc!r}, bit-identical: {same})")
    if d_stock != 0.0:
        bad.append(f"OrderedLoop vs stock sweep differ (max |Δp| = {d_stock!r})")
    if not d_plain <= 1e-9:
        bad.append(f"mrcontrol vs the plain nlsys reference differ (max |Δp| = {d_plain!r} > 1e-9)")
    if bad:
        raise SystemExit("engines disagree: " + "; ".join(bad))


def _slices(counts):
    edges = np.concatenate([[0], np.cumsum(counts)]).astype(int)
    return [slice(int(a), int(b)) for a, b in zip(edges[:-1], edges[1:])]


def probe_point(loop, resp, u_of_k):
    """Per block: (sys, x_block, u_block) at the sample nearest PROBE_TIME (or the run's last)."""
    t = np.asarray(resp.time)
    k = int(np.argmin(np.abs(t - min(PROBE_TIME, t[-1]))))
    x = np.asarray(resp.states)[:, k].astype(float)
    u = np.atleast_1d(np.asarray(u_of_k(k), dtype=float))
    loop._update_params({})                               # sets every block's _current_params
    ulist, _ = loop._compute_static_io(t[k], x, u)
    ins = _slices([s.ninputs for s in loop.syslist])
    sts = _slices([s.nstates for s in loop.syslist])
    return float(t[k]), [(s, x[xs].copy(), ulist[us].copy()) for s, xs, us in zip(loop.syslist, sts, ins)]


def call_cost(fn, t, x, u, repeat=5):
    """Seconds per call of ``fn(t, x, u)``, the best of ``repeat`` timeit rounds."""
    timer = timeit.Timer("f(t, x, u)", globals={"f": fn, "t": t, "x": x, "u": u})
    number, _ = timer.autorange()
    return min(timer.repeat(repeat=repeat, number=number)) / number


def count_calls(loop, t, u, x0, span):
    """Calls of each block's outfcn / updfcn per step: counted on runs of span and 2·span steps, differenced."""
    counts = {}
    saved = []
    for sys_ in loop.syslist:
        for attr in ("outfcn", "updfcn"):
            fn = getattr(sys_, attr)
            key = (sys_.name, attr)
            counts[key] = 0

            def wrapped(*a, _fn=fn, _key=key):
                counts[_key] += 1
                return _fn(*a)
            saved.append((sys_, attr, fn))
            setattr(sys_, attr, wrapped)
    try:
        totals = []
        for n in (span, 2 * span):
            for key in counts:
                counts[key] = 0
            uu = u if np.ndim(u) == 0 else u[..., :n + 1]
            run_io(loop, t[:n + 1], uu, x0)
            totals.append(dict(counts))
    finally:
        for sys_, attr, fn in saved:
            setattr(sys_, attr, fn)
    return {key: (totals[1][key] - totals[0][key]) / span for key in counts}


def block_table(loop, stock, resp, plain, plain_resp, t, x0, px0, noise, measured):
    """Print the per-block costs, calls per step and per-step costs of the mrcontrol and plain loops."""
    span = min(COUNT_STEPS, (len(t) - 1) // 2)
    ordered_calls = count_calls(loop, t, 0, x0, span)
    stock_calls = count_calls(stock, t, 0, x0, span)
    plain_calls = count_calls(plain, t, noise, px0, span)

    tk, blocks = probe_point(loop, resp, lambda k: np.zeros(0))
    ptk, pblocks = probe_point(plain, plain_resp, lambda k: noise[k:k + 1])
    print(f"per-block costs (µs; one call at the state and inputs of t = {g4(tk)} s; calls per step counted "
          f"over {span} steps):")

    def rows(blks, t_probe, calls_by_loop):
        out, totals = [], [0.0] * len(calls_by_loop)
        for sys_, xs, us in blks:
            kinds = [("_out", "outfcn", sys_._out)] + ([("_rhs", "updfcn", sys_._rhs)] if sys_.nstates else [])
            for call, attr, fn in kinds:
                cost = call_cost(fn, t_probe, xs, us) * 1e6
                cells = []
                for i, calls in enumerate(calls_by_loop):
                    n = calls[(sys_.name, attr)]
                    totals[i] += n * cost
                    cells += [g4(n), g4(n * cost)]
                out.append([sys_.name, call, g4(cost)] + cells)
        return out, totals

    def show(title, head, body, totals, measured_us):
        widths = [max(len(str(r[i])) for r in [head] + body) for i in range(len(head))]
        print(f"  {title}")
        fmt = lambda r: "    " + "  ".join(  # noqa: E731
            f"{c:<{w}}" if i < 2 else f"{c:>{w}}" for i, (c, w) in enumerate(zip(r, widths)))
        print(fmt(head))
        for r in body:
            print(fmt(r))
        for name, tot, meas in zip([h for h in head[3::2]], totals, measured_us):
            print(f"    {name}: blocks {g4(tot)} µs/step; measured input_output_response {g4(meas)} µs/step; "
                  f"python-control's interconnection and time loop {g4(meas - tot)} µs/step")

    body, totals = rows(blocks, tk, [ordered_calls, stock_calls])
    show("mrcontrol loop (build_loop)",
         ["block", "call", "µs/call", "OrderedLoop calls/step", "OrderedLoop µs/step", "stock-sweep calls/step",
          "stock-sweep µs/step"], body, totals, [measured["pc_io"], measured["stock_io"]])
    pbody, ptotals = rows(pblocks, ptk, [plain_calls])
    show("plain nlsys loop (reference_loops.plain_loop)",
         ["block", "call", "µs/call", "plain calls/step", "plain µs/step"], pbody, ptotals, [measured["plain_io"]])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5, help="timed repetitions of each path (default: %(default)s)")
    ap.add_argument("--noise", action="store_true", help='sensor.noise = "uniform" (default: no noise)')
    ap.add_argument("--duration", type=float, default=None,
                    help="simulation.duration in s (default: the scenario's, 5 s); shorten for smoke runs")
    args = ap.parse_args(argv)
    if args.repeat < 1:
        ap.error("--repeat must be at least 1")
    changes = {}
    if args.noise:
        changes["sensor.noise"] = "uniform"
    if args.duration is not None:
        changes["simulation.duration"] = args.duration
    sc = mr.Scenario().updated(changes) if changes else mr.Scenario()
    t = sc.simulation.times
    if len(t) < 3:
        ap.error("--duration must give at least 2 steps")
    n = len(t)

    print(machine_line())
    print(f"scenario: default (Fig. 3-5b){', sensor noise uniform' if args.noise else ', no sensor noise'}, "
          f"{g4(sc.simulation.duration)} s at L = {g4(sc.simulation.sample_time * 1e3)} ms, "
          f"{sc.simulation.substeps} RK4 sub-steps: {n} steps (samples); {args.repeat} interleaved repeats; "
          f"started {time.strftime('%Y-%m-%d %H:%M:%S %Z')}")
    print()

    labels, times, resp, (loop, x0, stock, plain, px0, noise) = timed_paths(sc, args.repeat)
    best = {k: min(v) for k, v in times.items()}
    width = max(len(s) for s in labels.values())
    print(f"{'path':<{width}}  {'min (s)':>10}  {'median (s)':>10}  {'µs/step (min)':>13}")
    for key, label in labels.items():
        v = times[key]
        print(f"{label:<{width}}  {g4(min(v)):>10}  {g4(statistics.median(v)):>10}  {g4(min(v) / n * 1e6):>13}")
    print()

    def ratio(name, a, b, note=""):
        print(f"  {name:<58} {g4(best[a] / best[b]):>7}{note}")
    print("ratios (of the minima):")
    ratio("python-control path / plain nlsys: simulate / run_plain", "pc", "plain", "   (goal <= 1.3)")
    ratio("  input_output_response: OrderedLoop / plain loop", "pc_io", "plain_io", "   (goal <= 1.3)")
    ratio("fast / python-control: simulate / simulate(python-control)", "fast", "pc")
    ratio("  prebuilt: loop_response / input_output_response", "fast_io", "pc_io")
    ratio("fast / plain: simulate / run_plain", "fast", "plain")
    ratio("  prebuilt: loop_response / plain input_output_response", "fast_io", "plain_io")
    ratio("stock sweep / OrderedLoop (input_output_response)", "stock_io", "pc_io")
    if "compiled" in best:
        ratio("default engine / compiled: simulate / simulate(compiled)", "fast", "compiled", "   (goal >= 30)")
        ratio("compiled / floor: simulate(compiled) / floor_run", "compiled", "floor")
    print()

    measured = {k: best[k] / n * 1e6 for k in ("pc_io", "stock_io", "plain_io")}
    block_table(loop, stock, resp["pc_io"], plain, resp["plain_io"], t, x0, px0, noise, measured)
    print()
    check_agreement(resp)
    if "compiled" in resp:
        fast, comp = mr.signal(resp["fast"], "p"), mr.signal(resp["compiled"], "p")
        floor = resp["floor"]["p"][0]
        print(f"  max |Δp| / max |p|: compiled vs fast {g4(float(np.max(np.abs(comp - fast)) / np.max(np.abs(fast))))}"
              f" (tolerance 1e-12); floor vs fast {g4(float(np.max(np.abs(floor - fast[0])) / np.max(np.abs(fast))))}")


if __name__ == "__main__":
    main()
