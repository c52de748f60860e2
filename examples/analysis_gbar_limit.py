"""Fig. 3-4c predicted: the TDC gain limit from control.linearize of the very loop that is simulated.

The thesis found by trial and error that Ḡ = 0.004 makes the TDC loop oscillate (Fig. 3-4c) while
0.003 does not (Fig. 3-4b). This script linearises the sampled closed loop at hover with
``control.find_operating_point`` and ``control.linearize``, sweeps Ḡ for both acceleration estimates,
prints the critical Ḡ where the spectral radius reaches 1, checks it against the nonlinear simulation,
prints the loop margins at the actuator input, and plots the spectral radius against Ḡ.

Run:  python examples/analysis_gbar_limit.py [--out analysis_gbar_limit.png]
"""

import argparse
from dataclasses import replace

import matplotlib.pyplot as plt
import numpy as np

import mrcontrol
from mrcontrol.plotting import show_or_save
from mrcontrol.studies import linear_analysis as analysis


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="analysis_gbar_limit.png", help="PNG to write (default: %(default)s)")
    args = parser.parse_args(argv)

    hover = analysis.hover_scenario(mrcontrol.Scenario().updated({"controller.law": "tdc"}))
    d = analysis.desired_dynamics(20, 100)
    print(f"desired poles {d['poles']}, zeta {d['damping_ratio']}, wn {d['natural_frequency']} rad/s, "
          f"2 % settling {d['settling_time']:.3f} s")
    print(f"trim command (hand force balance) {analysis.trim_command(hover)[0] * 1e3:.3f} mT/m")

    fig, ax = plt.subplots(figsize=(7, 4), constrained_layout=True)
    gbars = np.linspace(0.0005, 0.01, 80)
    for est, color in (("delayed", "C0"), ("central", "C1")):
        h = replace(hover, controller=replace(hover.controller, acceleration_estimate=est))
        rho = [analysis.spectral_radius(replace(h, controller=replace(h.controller, Gbar=g))) for g in gbars]
        g_crit = analysis.gbar_critical(h)
        ax.plot(gbars * 1e3, rho, color=color, label=f"{est} estimate: critical Ḡ = {g_crit:.4g}")
        print(f"{est:>8}: critical Gbar (spectral radius 1) = {g_crit:#.4g}")
    g_lin = analysis.gbar_critical(hover)
    g_nl, _ = analysis.gbar_critical_nonlinear(hover, np.linspace(0.9, 1.1, 81) * g_lin)
    print(f"nonlinear simulation limit (delayed) = {g_nl:#.4g} ({(g_nl / g_lin - 1) * 100:+.2f} % from linear)")
    for g in (0.003, 0.004):
        print(f"  Gbar = {g}: spectral radius "
              f"{analysis.spectral_radius(replace(hover, controller=replace(hover.controller, Gbar=g))):.4f}")
    m = analysis.loop_margins(replace(hover, controller=replace(hover.controller, Gbar=0.001)))
    print(f"Gbar = 0.001: gain margin {m['gain_margin']:.3f}, phase margin {m['phase_margin']:.1f} deg")

    ax.axhline(1.0, color="k", lw=0.9)
    for g, lab in ((3.0, "Fig. 3-4b"), (4.0, "Fig. 3-4c")):
        ax.axvline(g, color="C3", ls="--", lw=0.8)
        ax.text(g, ax.get_ylim()[0], f" {lab}", rotation=90, va="bottom", fontsize=8)
    ax.axvline(hover.bead.tdc_gain * 1e3, color="k", ls=":", lw=0.8, label="m/(V M)")
    ax.set(xlabel="Ḡ (×1e-3 (T/m)/(m/s²))", ylabel="spectral radius of the sampled loop",
           title="Fig. 3-4c predicted: the TDC gain limit at hover, mean flow")
    ax.legend(fontsize=8)
    ax.grid(True, alpha=0.3)
    show_or_save(fig, args.out)


if __name__ == "__main__":
    main()
