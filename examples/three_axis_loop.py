"""Fig. 3-19, taken to three axes: the bead climbs a vessel inclined in 3-D, under one law per axis.

Builds the Fig. 3-1 loop on the axes x, y, z from Python: a straight vessel along (1, 1, 2) through the
origin, the blood flowing down it, a rest-to-rest quintic move of 10 mm up the centre line in 1.5 s with
a 0.5 s hold, the Fig. 3-5b gains (with a larger Ktsm on z, which carries the weight: gains may be
given per axis), and u_max = 70 mT/m per axis. It simulates the loop with ``mrcontrol.simulate`` (the
batched kernels, the same bits as ``control.input_output_response``), prints the metrics (the wall
clearance among them) and draws the path in the x-z and y-z planes with the wall clearance over time.

Run:  python examples/three_axis_loop.py [--out three_axis_loop.png]
"""

import argparse

import matplotlib.pyplot as plt
import numpy as np

import mrcontrol
from mrcontrol.plotting import show_or_save

DIRECTION = np.array([1.0, 1.0, 2.0])


def scenario():
    end = (10e-3 * DIRECTION / np.linalg.norm(DIRECTION)).tolist()
    return mrcontrol.scenario_from_dict({
        "simulation": {"duration": 2.0, "axes": ["x", "y", "z"]},
        "trajectory": {"start": [0.0, 0.0, 0.0],
                       "segments": [{"to": end, "duration": 1.5}, {"to": end, "duration": 0.5}]},
        "vessel": {"direction": DIRECTION.tolist()},
        "controller": {"Ktsm": [120.0, 120.0, 150.0]},
        "actuator": {"u_max": 0.07},
    })


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="three_axis_loop.png", help="PNG to write (default: %(default)s)")
    args = parser.parse_args(argv)

    sc = scenario()
    loop = mrcontrol.build_loop(sc)
    print(f"loop: {loop.nstates} states, outputs {loop.output_labels[:3]} ... dt = {loop.dt}")
    resp, metrics, _ = mrcontrol.simulate(sc)
    for key, value in metrics.items():
        print(f"  {key:22s} {value:.4g}" if isinstance(value, float) else f"  {key:22s} {value}")

    t = resp.time
    p, p_d = mrcontrol.signal(resp, "p") * 1e3, mrcontrol.signal(resp, "p_d") * 1e3
    point, unit = sc.geometry
    clearance = mrcontrol.wall_clearance(p * 1e-3, p_d * 1e-3, sc.vessel.radius, sc.bead.radius, point, unit)
    fig, axes = plt.subplots(1, 3, figsize=(14, 4), constrained_layout=True)
    for ax, (i, j) in zip(axes[:2], [(0, 2), (1, 2)]):
        ax.plot(p_d[i], p_d[j], "k-", lw=1, label="desired")
        ax.plot(p[i], p[j], ":", lw=1.6, label="actual")
        ax.set(xlabel=f"{sc.axes[i]} (mm)", ylabel=f"{sc.axes[j]} (mm)")
        ax.legend(fontsize=8)
        ax.grid(True, alpha=0.3)
    axes[2].plot(t, clearance * 1e3, lw=1)
    axes[2].axhline(0.0, color="C3", ls=":", lw=1, label="wall")
    axes[2].set(xlabel="time (s)", ylabel="wall clearance R - r - d (mm)")
    axes[2].legend(fontsize=8)
    axes[2].grid(True, alpha=0.3)
    fig.suptitle("Fig. 3-19 in three axes: a vessel along (1, 1, 2), Fig. 3-5b gains, u_max = 70 mT/m per axis")
    show_or_save(fig, args.out)


if __name__ == "__main__":
    main()
