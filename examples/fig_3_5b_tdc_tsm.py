"""Fig. 3-5b of the thesis: TDC + TSM with Gbar = 0.001, K_tsm = 120, gamma = 0.6.

Builds the Fig. 3-1 loop for the thesis's default scenario from Python, simulates the 5 s run and plots
it as the thesis does: left the position error e = p_d - p in mm, right the field gradient u* in mT/m
(with the actuator limit as a dashed black line when the scenario has one). Prints the run's metrics.

Run:  python examples/fig_3_5b_tdc_tsm.py [--out fig_3_5b.png]
"""

import argparse

import matplotlib.pyplot as plt

import mrcontrol
from mrcontrol.plotting import show_or_save


def plot_run(ax_e, ax_u, response, scenario, label=None):
    """Plot one run on a pair of axes: error (mm) and saturated gradient (mT/m)."""
    t = response.time
    ax_e.plot(t, mrcontrol.signal(response, "e")[0] * 1e3, lw=1, label=label)
    u = mrcontrol.signal(response, "u_sat")[0] * 1e3
    ax_u.plot(t, u, lw=1, label=label)
    u_max = scenario.actuator.u_max
    if u_max is not None:                       # the limit, dashed black as in the thesis
        ax_u.axhline(u_max * 1e3, color="k", ls="--", lw=1)
        if u.min() < -0.5 * u_max * 1e3:        # the lower limit only when the command goes near it
            ax_u.axhline(-u_max * 1e3, color="k", ls="--", lw=1)
    ax_e.set(xlabel="time (s)", ylabel="position error e = p_d - p (mm)")
    ax_u.set(xlabel="time (s)", ylabel="field gradient u* (mT/m)")
    for ax in (ax_e, ax_u):
        ax.grid(True, alpha=0.3)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="fig_3_5b.png", help="PNG to write (default: %(default)s)")
    args = parser.parse_args(argv)

    scenario = mrcontrol.Scenario()          # the thesis default is the Fig. 3-5b run
    loop = mrcontrol.build_loop(scenario)
    print(f"loop: {loop.ninputs} inputs, {loop.nstates} states, {loop.noutputs} outputs, dt = {loop.dt} s")
    response, metrics, _ = mrcontrol.simulate(scenario)

    c = scenario.controller
    print(f"Fig. 3-5b  (Gbar = {c.Gbar}, Ktsm = {c.Ktsm}, gamma = {c.gamma})")
    for key in mrcontrol.METRIC_KEYS:
        print(f"  {key:20s} {metrics[key]}")

    fig, (ax_e, ax_u) = plt.subplots(1, 2, figsize=(11, 4), layout="constrained")
    plot_run(ax_e, ax_u, response, scenario)
    ax_e.set_title("Fig. 3-5b: position error")
    ax_u.set_title("Fig. 3-5b: magnetic field gradient")
    fig.suptitle(f"TDC + TSM, Ḡ = {c.Gbar}, K_tsm = {c.Ktsm}, γ = {c.gamma}")
    show_or_save(fig, args.out)


if __name__ == "__main__":
    main()
