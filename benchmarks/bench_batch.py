"""Benchmark: the batched engine against a hand-fused numpy loop, at 1000 and 10 000 members.

The members (:func:`members`) are the 5 s thesis run (Fig. 3-5b gains) with sensor noise ±0.1 mm on, a
different seed and Ḡ per member. For each member count B (``--members``, default 1000 10000), timed
``--repeats`` times, the repetitions interleaved (hand-fused, engine, simulate_batch, hand-fused, ...)
so that all see the same machine load; the minimum (and the median) is printed:

* hand-fused: ``reference_loops.hand_fused(scs)``, a plain numpy loop over (B,) arrays written by hand,
  timed whole (its setup included), returning p, p_d and u_sat;
* the engine, timed whole from the scenarios to the same three recorded signals: ``build_loop``,
  ``scenario_params`` per member, the stacked initial states and ``batch_response(..., record=["p",
  "p_d", "u_sat"])``;
* ``mrcontrol.simulate_batch(scs)`` (every signal recorded, metrics included), for context;
* with numba installed, the same engine call with ``engine="compiled"`` (compiled, or loaded from the disk
  cache, before the clock) and the floor: ``benchmarks/floor_numba.py``'s hand-written numba loop of the
  1-D thesis model on all threads, its setup (constants, noise tables) included.

Then the ratio engine / hand-fused (the goal is <= 1.0), the cost per member-step (a step is one sample:
2501 for 5 s) and max |Δp| between the engine and hand_fused (the script exits if it is above 1e-9).
Nothing here fails on speed.

``--also-io-and-sweep`` adds the older comparison: ``mrcontrol.simulate(sc, engine="python-control")``
(``control.input_output_response``) on ``--io-runs`` members, scaled to B, and ``mrcontrol.sweep`` on a
local process pool with one worker per core (started before the clock).

Run:  python benchmarks/bench_batch.py [--members 1000 10000] [--repeats 3] [--also-io-and-sweep]
Smoke run:  python benchmarks/bench_batch.py --members 200 --repeats 1 --duration 0.5
"""

import argparse
import os
import statistics
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

import mrcontrol as mr

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _bench import g4, machine_line, reference_loops  # noqa: E402

from mrcontrol.studies.sweep import run_members, sweep

#: The engine must reproduce hand_fused's positions to this (m).
TOL = 1e-9
RECORD = ["p", "p_d", "u_sat"]


def members(n):
    base = mr.Scenario().updated({"sensor.noise": "uniform"})
    gbars = np.linspace(0.0005, 0.002, n)
    return base, gbars, [base.updated({"simulation.seed": s, "controller.Gbar": float(g)})
                         for s, g in enumerate(gbars)]


def engine(scs, kind="numpy"):
    """The batched engine from the scenarios to the recorded p, p_d, u_sat (a BatchResult)."""
    loop = mr.build_loop(scs[0])
    params = [mr.scenario_params(s, loop.params) for s in scs]
    x0 = np.stack([mr.initial_state(s, loop) for s in scs], axis=1)
    return mr.batch_response(loop, scs[0].simulation.times, x0, params=params, record=RECORD, engine=kind)


def compiled_paths(scs):
    """With numba installed: the compiled engine (compiled first, the time printed) and the floor, the
    hand-written numba loop of benchmarks/floor_numba.py on all threads, its setup included."""
    from mrcontrol.compiled import numba_version

    if numba_version() is None:
        return {}
    import floor_numba

    t0, c0 = time.perf_counter(), time.process_time()
    engine(scs[:2], "compiled")
    floor_numba.floor_run(floor_numba.floor_inputs(scs[:2]))
    print(f"  compiled engine and floor: first runs (compile, or load from the disk cache) "
          f"{g4(time.perf_counter() - t0)} s wall, {g4(time.process_time() - c0)} s CPU")
    return {"compiled": lambda: engine(scs, "compiled"),
            "floor": lambda: floor_numba.floor_run(floor_numba.floor_inputs(scs))}


def shortened(base, scs, duration):
    """The members with ``simulation.duration`` changed (for smoke runs)."""
    if duration is None:
        return base, scs
    change = {"simulation.duration": duration}
    return base.updated(change), [s.updated(change) for s in scs]


def timed(scs, repeats, rl):
    """Interleaved wall times (s) of hand_fused, the engine and simulate_batch; max |Δp| engine vs hand."""
    extra = compiled_paths(scs)
    times = {"hand": [], "engine": [], "simulate_batch": [], **{k: [] for k in extra}}
    diff = None
    for _ in range(repeats):
        for key, fn in extra.items():
            t0 = time.perf_counter()
            fn()
            times[key].append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        hand = rl.hand_fused(scs)
        times["hand"].append(time.perf_counter() - t0)
        hand_p = hand["p"]
        del hand
        t0 = time.perf_counter()
        res = engine(scs)
        times["engine"].append(time.perf_counter() - t0)
        if diff is None:
            diff = float(np.max(np.abs(res.signals["p"][0] - hand_p.T)))   # (B, n_t) against (n_t, B)
        del res, hand_p
        t0 = time.perf_counter()
        mr.simulate_batch(scs)
        times["simulate_batch"].append(time.perf_counter() - t0)
    return times, diff


def io_and_sweep(base, gbars, scs, io_runs, repeats, batch_best):
    """The older comparison: input_output_response per member (scaled) and sweep on a process pool."""
    n = len(scs)
    steps = len(base.simulation.times)
    t0 = time.perf_counter()
    for sc in scs[:io_runs]:
        mr.simulate(sc, engine="python-control")
    io_per_member = (time.perf_counter() - t0) / io_runs

    workers = os.cpu_count() or 1
    pooled = []
    with ProcessPoolExecutor(max_workers=workers) as ex:
        list(ex.map(run_members, [scs[:2]] * workers))            # start the workers before the clock
        for _ in range(repeats):
            t0 = time.perf_counter()
            table = sweep(base, {"controller.Gbar": gbars.tolist()}, seeds=1, executor=ex,
                          batch_size=-(-n // workers))
            pooled.append(time.perf_counter() - t0)
    # the sweep's members use seed 0 for every Gbar; the in-process batch one seed per member: both are n runs

    rows = [
        ('simulate(engine="python-control")', io_per_member * n),
        ("simulate_batch, 1 process", batch_best),
        (f"sweep, {workers} processes", min(pooled)),
    ]
    print(f"  {'path':<36}{'wall for ' + str(n) + ' (s)':>20}{'s/member':>12}{'members/s':>12}"
          f"{'member-steps/s':>16}{'x io':>8}")
    for name, wall in rows:
        rate = n / wall
        print(f"  {name:<36}{g4(wall):>20}{g4(wall / n):>12}{g4(rate):>12}{g4(rate * steps):>16}"
              f"{g4(rate * io_per_member):>8}")
    print(f"  (python-control timed on {io_runs} member(s) and scaled; batched paths: best of {repeats}, "
          f"metrics included; {len(table)} sweep rows)")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--members", type=int, nargs="+", default=[1000, 10000],
                    help="member counts B (default: %(default)s)")
    ap.add_argument("--repeats", type=int, default=3, help="timed repetitions of each path (default: %(default)s)")
    ap.add_argument("--duration", type=float, default=None,
                    help="simulation.duration in s (default: the scenario's, 5 s); shorten for smoke runs")
    ap.add_argument("--also-io-and-sweep", action="store_true",
                    help="also time input_output_response (scaled) and mrcontrol.sweep on a process pool")
    ap.add_argument("--io-runs", type=int, default=2,
                    help="members run through input_output_response with --also-io-and-sweep (default: %(default)s)")
    args = ap.parse_args(argv)
    if args.repeats < 1 or args.io_runs < 1 or min(args.members) < 1:
        ap.error("--repeats, --io-runs and --members must be at least 1")
    rl = reference_loops()

    print(machine_line())
    sim = shortened(members(1)[0], [], args.duration)[0].simulation
    n_t = len(sim.times)
    print(f"members: default scenario (Fig. 3-5b), sensor noise uniform, a seed and a Ḡ per member; "
          f"{g4(sim.duration)} s at L = {g4(sim.sample_time * 1e3)} ms, {sim.substeps} RK4 sub-steps: "
          f"{n_t} steps (samples); {args.repeats} interleaved repeats; started "
          f"{time.strftime('%Y-%m-%d %H:%M:%S %Z')}")
    failures = []
    for n in args.members:
        base, gbars, scs = members(n)
        base, scs = shortened(base, scs, args.duration)
        times, diff = timed(scs, args.repeats, rl)
        best = {k: min(v) for k, v in times.items()}
        member_steps = n * n_t
        print(f"\nB = {n} members ({member_steps} member-steps)")
        labels = {"hand": "hand-fused numpy (reference_loops.hand_fused)",
                  "engine": "engine: build_loop + batch_response(p, p_d, u_sat)",
                  "simulate_batch": "simulate_batch (all signals, metrics)"}
        if "compiled" in times:
            labels.update(compiled='engine="compiled": build_loop + batch_response(p, p_d, u_sat)',
                          floor="floor: floor_numba (hand-written numba loop, all threads, with setup)")
        w = max(map(len, labels.values())) + 2
        print(f"  {'path':<{w}}{'min (s)':>10}{'median (s)':>12}{'ns/member-step':>16}{'x hand-fused':>14}")
        for key, label in labels.items():
            v = times[key]
            print(f"  {label:<{w}}{g4(min(v)):>10}{g4(statistics.median(v)):>12}"
                  f"{g4(min(v) / member_steps * 1e9):>16}{g4(min(v) / best['hand']):>14}")
        print(f"  ratio engine / hand-fused (min): {g4(best['engine'] / best['hand'])}   (goal <= 1.0); "
              f"median: {g4(statistics.median(times['engine']) / statistics.median(times['hand']))}")
        if "floor" in times:
            print(f"  ratio to the floor (min): numpy engine {g4(best['engine'] / best['floor'])}, compiled engine "
                  f"{g4(best['compiled'] / best['floor'])}   (issue 25's target: within 1.5)")
        print(f"  max |Δp| engine vs hand-fused: {g4(diff)} m   (tolerance {TOL:g})")
        if not diff <= TOL:
            failures.append(f"B = {n}: max |Δp| = {diff!r} m > {TOL:g}")
        if args.also_io_and_sweep:
            io_and_sweep(base, gbars, scs, args.io_runs, args.repeats, best["simulate_batch"])
    if failures:
        raise SystemExit("the engine and hand_fused disagree: " + "; ".join(failures))


if __name__ == "__main__":
    main()
