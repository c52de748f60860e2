"""Benchmark: the gallery's python-control loops (examples/gallery/), batched against input_output_response.

For each gallery loop (python-control's cruise control, servomechanism and inverted pendulum, each built by
its script's ``build_loop``) a grid of ``--members`` members (default 1000, from the script's own
``grid_params`` with finer axes) runs side by side in one process:

* ``mrcontrol.batch_response(loop, T, X0, params=...)``, all members at once, timed ``--repeats`` times
  (the minimum is printed), wall (``time.perf_counter``) and CPU (``time.process_time``);
* ``control.input_output_response(loop, T, 0, X0[:, m], params=member_m)`` one member at a time, timed on
  ``--io-members`` members spread over the grid (default 20) and scaled to the whole grid (the printed
  line says so).

Then the speed-up (scaled input_output_response / batch_response, wall and CPU), the blocks that ran member
by member (``BatchResult.member_by_member``: block → reason) and the largest relative difference between
the two on the timed members (per output, scaled by its max |value|; the servomechanism's saturated
command by the command's). ``--also-member-by-member`` adds ``batch_response`` with every nlsys block
declared ``mrcontrol.vectorized(block, False)`` (timed once: its functions called one member at a time).
Nothing here fails on speed.

Run:  python benchmarks/bench_gallery.py [--members 1000] [--io-members 20] [--repeats 3] [--also-member-by-member]
Smoke run:  python benchmarks/bench_gallery.py --members 40 --io-members 2 --repeats 1
"""

import argparse
import importlib.util
import sys
import time
from pathlib import Path

import control
import numpy as np

import mrcontrol as mr

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _bench import g4, machine_line  # noqa: E402

GALLERY = Path(__file__).resolve().parent.parent / "examples" / "gallery"


def gallery_module(name):
    """``examples/gallery/<name>.py``, imported by path (its ``main`` does not run)."""
    spec = importlib.util.spec_from_file_location(f"gallery_{name}", GALLERY / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _split(n):
    """Two factors a x b = n, a <= b, as close as n allows."""
    a = int(np.sqrt(n))
    while n % a:
        a -= 1
    return a, n // a


def grids(n):
    """``name -> grid_params keywords`` with about ``n`` members each (exactly n where it factors)."""
    a, b = _split(n // 2) if n % 2 == 0 else (1, n)
    c, d = _split(n)
    cruise = {"masses": np.linspace(1000.0, 1600.0, a), "kps": np.linspace(0.2, 1.0, b),
              "kaws": [0.0, 2.0] if n % 2 == 0 else [2.0]}
    return {"cruise_control": cruise,
            "dc_motor": {"umaxes": np.linspace(1.0, 20.0, c), "y0s": np.linspace(-0.3, 0.0, d)},
            "pendulum": {"theta0s": np.linspace(0.05, 1.5, d), "umaxes": np.linspace(0.25, 2.0, c)}}


#: Outputs whose difference is scaled by another output's max |value| (the saturated command by the command).
SCALE_OF = {"tau_c": "u"}


def timed_batch(loop, t, X0, params, repeats):
    """Minimum wall and CPU time (s) of ``batch_response`` over ``repeats`` runs, and the last result."""
    walls, cpus = [], []
    for _ in range(repeats):
        w0, c0 = time.perf_counter(), time.process_time()
        res = mr.batch_response(loop, t, X0, params=params)
        walls.append(time.perf_counter() - w0)
        cpus.append(time.process_time() - c0)
    return min(walls), min(cpus), res


def timed_io(loop, t, X0, params, members, res):
    """Wall and CPU time (s) of input_output_response on ``members``, and the largest relative difference."""
    wall = cpu = worst = 0.0
    for m in members:
        w0, c0 = time.perf_counter(), time.process_time()
        ref = control.input_output_response(loop, t, 0, X0[:, m], params={k: v[m] for k, v in params.items()})
        wall += time.perf_counter() - w0
        cpu += time.process_time() - c0
        outputs = dict(zip(loop.output_labels, ref.outputs))
        for label, series in outputs.items():
            scale = np.max(np.abs(outputs[SCALE_OF.get(label, label)]))
            worst = max(worst, float(np.max(np.abs(res.signals[label][0, m] - series)) / scale))
    return wall, cpu, worst


def timed_member_by_member(mod, t, X0, params):
    """Wall and CPU time (s) of one ``batch_response`` with every nlsys block declared member by member."""
    loop = mod.build_loop()
    for block in loop.syslist:
        if not isinstance(block, control.StateSpace):
            mr.vectorized(block, False)
    wall, cpu, res = timed_batch(loop, t, X0, params, 1)
    return wall, cpu, len(res.member_by_member)


def bench(name, grid, io_members, repeats, member_by_member=False):
    """One gallery loop: print its batched and scaled input_output_response times and the speed-ups."""
    mod = gallery_module(name)
    loop = mod.build_loop()
    params, X0 = mod.grid_params(**grid)
    B, t = X0.shape[1], mod.T
    wall_b, cpu_b, res = timed_batch(loop, t, X0, params, repeats)
    members = np.unique(np.linspace(0, B - 1, min(io_members, B)).round().astype(int))
    wall_io, cpu_io, worst = timed_io(loop, t, X0, params, members, res)
    scale = B / len(members)
    slow = dict(res.member_by_member) if isinstance(res.member_by_member, dict) else \
        {k: "(no reason given)" for k in res.member_by_member}
    print(f"\n{name}: {B} members x {len(t)} steps (dt = {g4(t[1] - t[0])}), {loop.nstates} states, "
          f"blocks {', '.join(s.name for s in loop.syslist)}")
    print(f"  {'path':<58}{'wall (s)':>10}{'CPU (s)':>10}{'ms/member':>11}")
    print(f"  {f'batch_response, {B} members (min of {repeats})':<58}{g4(wall_b):>10}{g4(cpu_b):>10}"
          f"{g4(wall_b / B * 1e3):>11}")
    label = f"input_output_response, {len(members)} members timed, x {g4(scale)} -> {B}"
    print(f"  {label:<58}{g4(wall_io * scale):>10}{g4(cpu_io * scale):>10}{g4(wall_io / len(members) * 1e3):>11}")
    if member_by_member:
        wall_m, cpu_m, n_slow = timed_member_by_member(mod, t, X0, params)
        label = f"batch_response, {n_slow} nlsys block(s) declared member by member"
        print(f"  {label:<58}{g4(wall_m):>10}{g4(cpu_m):>10}{g4(wall_m / B * 1e3):>11}")
    print(f"  speed-up: {g4(wall_io * scale / wall_b)} x wall, {g4(cpu_io * scale / cpu_b)} x CPU")
    print(f"  member by member: {'; '.join(f'{k} ({v})' for k, v in slow.items()) or 'none'}")
    print(f"  max relative difference on the {len(members)} timed members: {g4(worst)}")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--members", type=int, default=1000, help="members per loop (default: %(default)s)")
    ap.add_argument("--io-members", type=int, default=20,
                    help="members timed through input_output_response, scaled (default: %(default)s)")
    ap.add_argument("--repeats", type=int, default=3, help="batch_response repetitions (default: %(default)s)")
    ap.add_argument("--also-member-by-member", action="store_true",
                    help="also time batch_response with every nlsys block declared member by member")
    ap.add_argument("--only", nargs="+", choices=["cruise_control", "dc_motor", "pendulum"],
                    help="run these loops only (default: all three)")
    args = ap.parse_args(argv)
    if args.members < 4 or args.io_members < 1 or args.repeats < 1:
        ap.error("--members must be at least 4, --io-members and --repeats at least 1")
    print(machine_line())
    print(f"started {time.strftime('%Y-%m-%d %H:%M:%S %Z')}; one process")
    for name, grid in grids(args.members).items():
        if args.only is None or name in args.only:
            bench(name, grid, args.io_members, args.repeats, args.also_member_by_member)


if __name__ == "__main__":
    main()
