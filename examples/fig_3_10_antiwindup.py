"""Fig. 3-10a/b/c of the thesis: the anti-windup schemes under a saturated actuator.

All three runs use the Fig. 3-5b gains, an actuator limit u_max = 0.07 T/m (70 mT/m) and a downward
disturbance step of 2.5e-6 N from t = 1 s (reading 10), which asks for more gradient than the limit:

* (a) no anti-windup;
* (b) TDC anti-windup (the TDC term uses the previous saturated command, reading 12);
* (c) TDC plus TSM anti-windup with K_aw = 2 (reading 11: the thesis's "30" diverges with the written law).

One row per case: left the position error in mm, right the field gradient in mT/m with the limit as a
dashed black line. Prints each run's windup excursion, -min(e), in mm.

Run:  python examples/fig_3_10_antiwindup.py [--out fig_3_10.png]
"""

import argparse

import matplotlib.pyplot as plt

import mrcontrol
from mrcontrol.plotting import show_or_save

BASE = {"actuator.u_max": 0.07, "disturbance.force": -2.5e-6, "disturbance.start": 1.0}
CASES = [
    ("a", "no anti-windup", {}),
    ("b", "TDC anti-windup", {"controller.tdc_antiwindup": True}),
    ("c", "TDC + TSM anti-windup (K_aw = 2)", {"controller.tdc_antiwindup": True, "controller.Kaw": 2.0}),
]


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="fig_3_10.png", help="PNG to write (default: %(default)s)")
    args = parser.parse_args(argv)

    fig, axes = plt.subplots(len(CASES), 2, figsize=(11, 9), sharex=True, layout="constrained")
    print(f"{'case':5s} {'scheme':34s} {'excursion -e_min (mm)':>22s} {'saturated':>10s}")
    for (tag, label, changes), (ax_e, ax_u) in zip(CASES, axes):
        scenario = mrcontrol.Scenario().updated({**BASE, **changes})
        response, metrics, _ = mrcontrol.simulate(scenario)
        print(f"3-10{tag} {label:34s} {-metrics['error_min_mm']:22.3f} {metrics['saturated_fraction']:10.1%}")

        t = response.time
        ax_e.plot(t, mrcontrol.signal(response, "e")[0] * 1e3, lw=1)
        u = mrcontrol.signal(response, "u_sat")[0] * 1e3
        u_max_mT = scenario.actuator.u_max * 1e3
        ax_u.axhline(u_max_mT, color="k", ls="--", lw=1, label=f"limit u_max = {u_max_mT:g} mT/m")
        if u.min() < -0.5 * u_max_mT:       # draw the lower limit only when the command goes near it
            ax_u.axhline(-u_max_mT, color="k", ls="--", lw=1)
        ax_u.plot(t, u, lw=1, label="u*")
        ax_u.legend(loc="lower right", fontsize=8)
        ax_e.set(ylabel="error e = p_d - p (mm)", title=f"Fig. 3-10{tag}: {label}, position error")
        ax_u.set(ylabel="field gradient u* (mT/m)", title=f"Fig. 3-10{tag}: field gradient")
        for ax in (ax_e, ax_u):
            ax.grid(True, alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("time (s)")
    fig.suptitle("Fig. 3-10: anti-windup, u_max = 70 mT/m, disturbance -2.5e-6 N from 1 s")
    show_or_save(fig, args.out)


if __name__ == "__main__":
    main()
