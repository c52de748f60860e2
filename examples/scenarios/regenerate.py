"""Write the scenario files of this folder: complete TOML files, each built from the package's presets.

Run ``python examples/scenarios/regenerate.py`` after a preset changes; ``tests/test_scenario_files.py``
checks that every file still loads to the scenario :data:`SCENARIOS` builds, and runs each with
``mrcontrol simulate``. A file named after a figure (``fig-<id>.toml``) is exactly the run
``mrcontrol reproduce`` draws for it (:func:`~mrcontrol.studies.reproduce.figure_members`, its first
member), nothing added.
"""

from pathlib import Path

from mrcontrol.presets import NOISE_SCENARIO, OBSERVER_SETTINGS, TUNED_SETTINGS
from mrcontrol.studies.reproduce import figure_members, figure_scenario
from mrcontrol.toml_text import scenario_toml

HERE = Path(__file__).resolve().parent


def _noise_case(settings):
    return lambda: NOISE_SCENARIO.updated({k: v for k, v in settings.items() if k != "source"})


#: file name → (what it is, a function that builds its scenario)
SCENARIOS = {
    "fig-3-5b.toml": ("Fig. 3-5b: TDC + TSM, noise-free (Gbar = 0.001, Ktsm = 120, gamma = 0.6); the default",
                      lambda: figure_members("3-5b")[0]),
    "fig-3-12b.toml": ("Fig. 3-12b: TDC + TSM under uniform ±0.1 mm sensor noise, no gradient limit, the "
                       "thesis's best noise gains (Gbar = 0.0002, Ktsm = 370); seed 0 of mrcontrol reproduce's 50",
                       lambda: figure_members("3-12b")[0]),
    "kalman.toml": ("The thesis's noise case (Fig. 3-12b's gains, u_max = 70 mT/m) with the Kalman estimator "
                    "and its tuned settings (docs/filter-tuning.md)", _noise_case(TUNED_SETTINGS["kalman"])),
    "observer.toml": ("The thesis's noise case (Fig. 3-12b's gains, u_max = 70 mT/m) with the input-aware "
                      "disturbance observer, model-free start (benchmarks/observer_goals.py)",
                      _noise_case(OBSERVER_SETTINGS["observer"])),
    "observer-prior.toml": ("The thesis's noise case (Fig. 3-12b's gains, u_max = 70 mT/m) with the "
                            "disturbance observer started at the bead's acceleration at rest, a model assumption "
                            "(benchmarks/observer_goals.py)",
                            _noise_case(OBSERVER_SETTINGS["observer-prior"])),
    "inclined-2d.toml": ("Fig. 3-19 nominal: two axes, a 45-degree vessel, 10 mm up it in 1.5 s, "
                         "u_max = 70 mT/m per axis", lambda: figure_scenario("3-19-nominal")),
    "heavy-bead.toml": ("Fig. 3-5b with a heavier bead: r = 400 um (2.37 times the mass; 0.6 mm of room to "
                        "the wall), same gains", lambda: figure_scenario("3-5b").updated({"bead.radius": 4e-4})),
}


def main():
    for name, (what, build) in SCENARIOS.items():
        text = scenario_toml(build(), header=f"{what}\nmrcontrol scenario (SI units): mrcontrol simulate "
                                              f"examples/scenarios/{name} --out DIR")
        (HERE / name).write_text(text, encoding="utf-8")
        print(f"wrote {name}")


if __name__ == "__main__":
    main()
