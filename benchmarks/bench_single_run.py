"""Wall time of one 5 s thesis run (default scenario, Fig. 3-5b) through control.input_output_response.

Times, separately and ``--repeat`` times each: building the interconnected loop (``build_loop``) and
simulating it (``control.input_output_response`` on that loop). Prints a small table with the minimum
and median, the number of steps and the simulation cost per step.

Run:  python benchmarks/bench_single_run.py [--repeat 3]
"""

import argparse
import platform
import statistics
import time

import control
import numpy as np

import mrcontrol


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3, help="timed repetitions (default: %(default)s)")
    args = parser.parse_args(argv)
    if args.repeat < 1:
        parser.error("--repeat must be at least 1")

    scenario = mrcontrol.Scenario()
    t = scenario.simulation.times
    n_steps = scenario.simulation.n_steps
    build, run = [], []
    for _ in range(args.repeat):
        t0 = time.perf_counter()
        loop = mrcontrol.build_loop(scenario)
        t1 = time.perf_counter()
        x0 = mrcontrol.initial_state(scenario, loop)
        t2 = time.perf_counter()
        with np.errstate(all="ignore"):
            resp = control.input_output_response(loop, t, 0, x0)
        t3 = time.perf_counter()
        build.append(t1 - t0)
        run.append(t3 - t2)
    assert resp.outputs.shape[-1] == len(t)

    print(f"mrcontrol {mrcontrol.__version__}, control {control.__version__}, numpy {np.__version__}, "
          f"Python {platform.python_version()}")
    print(f"scenario: default (Fig. 3-5b), {scenario.simulation.duration:g} s at L = "
          f"{scenario.simulation.sample_time * 1e3:g} ms, {scenario.simulation.substeps} RK4 sub-steps, "
          f"{args.repeat} repeats")
    print(f"steps: {n_steps} ({len(t)} samples)")
    print()
    print(f"{'phase':28s} {'min (s)':>10s} {'median (s)':>11s} {'µs/step (min)':>14s}")
    total = [b + r for b, r in zip(build, run)]
    rows = [("build_loop", build, False), ("input_output_response", run, True), ("total", total, True)]
    for name, times, per_step in rows:
        us = f"{min(times) / n_steps * 1e6:14.1f}" if per_step else f"{'-':>14s}"
        print(f"{name:28s} {min(times):10.4f} {statistics.median(times):11.4f} {us}")


if __name__ == "__main__":
    main()
