"""Benchmark: the batched runner against ``control.input_output_response`` on the same diagram.

A 1000-member sweep of the 5 s thesis run (Fig. 3-5b gains, sensor noise ±0.1 mm on, a different seed
and Ḡ per member), metrics included, run three ways in one go:

* python-control's ``input_output_response`` on the interconnected loop (a few members, timed per member);
* the batched runner in this process (``mrcontrol.simulate_batch``);
* ``mrcontrol.sweep`` on a local process pool with one worker per core (the pool is started before the
  clock, as a sweep service would keep it).

Run:  python benchmarks/bench_batch.py [--members 1000] [--io-runs 2]
"""

import argparse
import os
import platform
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np

import mrcontrol as mr
from mrcontrol.studies.sweep import run_members, sweep


def members(n):
    base = mr.Scenario().updated({"sensor.noise": "uniform"})
    gbars = np.linspace(0.0005, 0.002, n)
    return base, gbars, [base.updated({"simulation.seed": s, "controller.Gbar": float(g)})
                         for s, g in enumerate(gbars)]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--members", type=int, default=1000)
    ap.add_argument("--io-runs", type=int, default=2)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args(argv)
    n = args.members
    base, gbars, scs = members(n)
    steps = base.simulation.n_steps
    print(f"mrcontrol {mr.__version__}, numpy {np.__version__}, Python {platform.python_version()}, "
          f"{os.cpu_count()} cores; {n} members x {steps} steps, {base.simulation.substeps} RK4 sub-steps")

    t0 = time.perf_counter()
    for sc in scs[:args.io_runs]:
        io_metrics = mr.simulate(sc).metrics
    io_per_member = (time.perf_counter() - t0) / args.io_runs

    batch = []
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        res = mr.simulate_batch(scs)
        batch.append(time.perf_counter() - t0)
    assert res.metrics["peak_abs_error_mm"][0] == io_metrics["peak_abs_error_mm"] or args.io_runs != 1

    workers = os.cpu_count() or 1
    pooled = []
    with ProcessPoolExecutor(max_workers=workers) as ex:
        list(ex.map(run_members, [scs[:2]] * workers))            # start the workers before the clock
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            table = sweep(base, {"controller.Gbar": gbars.tolist()}, seeds=1, executor=ex,
                          batch_size=-(-n // workers))
            pooled.append(time.perf_counter() - t0)
    # the sweep's members use seed 0 for every Gbar; the in-process batch one seed per member: both are n runs

    rows = [
        ("input_output_response", io_per_member * n, io_per_member, 1.0 / io_per_member),
        ("simulate_batch, 1 process", min(batch), min(batch) / n, n / min(batch)),
        (f"sweep, {workers} processes", min(pooled), min(pooled) / n, n / min(pooled)),
    ]
    print(f"\n{'path':<28}{'wall for ' + str(n) + ' (s)':>18}{'s/member':>12}{'members/s':>12}{'member-steps/s':>16}"
          f"{'x io':>8}")
    for name, wall, per, rate in rows:
        print(f"{name:<28}{wall:>18.3f}{per:>12.2e}{rate:>12.1f}{rate * steps:>16.3e}{rate * io_per_member:>8.0f}")
    print(f"\n(input_output_response timed on {args.io_runs} member(s) and scaled; batched paths: best of "
          f"{args.repeats}, metrics included; {len(table)} sweep rows)")


if __name__ == "__main__":
    main()
