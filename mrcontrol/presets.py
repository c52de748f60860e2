"""Named gain sets and scenarios: the thesis's (Figs. 3-4 to 3-19), its noise case and the tuned sets.

One home for every preset the commands share (``compare-filters``, ``analyze``, ``tune``). The thesis's
gain sets are read from the figures' scenarios in ``mrcontrol/data/thesis_results.json`` (what
``mrcontrol reproduce`` runs), so a figure's gains are written once: :func:`figure_settings` picks the
controller and filter keys of a figure, on top of the gains common to every figure
(:data:`THESIS_GAINS`, the JSON's ``common`` row). How the tuned sets were found is in
``docs/filter-tuning.md``.

Examples
--------
>>> REFERENCE_SETS["Fig. 3-12b"]["controller.Ktsm"], THESIS_SETTINGS["feedback"]["source"]
(370.0, 'thesis Fig. 3-15a')
>>> NOISE_SCENARIO.sensor.noise, NOISE_SCENARIO.controller.Gbar
('uniform', 0.0002)
"""

from __future__ import annotations

from typing import Any

from .errors import UnknownKeyError
from .scenario import Scenario
from .thesis_data import thesis_figures

__all__ = [
    "THESIS_GAINS", "NOISE_CASE", "figure_settings", "THESIS_GBARS", "REFERENCE_SETS", "BASELINE_SETTINGS",
    "NOISE_SCENARIO", "NOISE_SCENARIO_LABEL", "THESIS_SETTINGS", "TUNED_SETTINGS", "PLACEMENT_SETTINGS",
    "SETTINGS_PRESETS", "NOISE_SETTINGS", "preset",
]

#: The gains every figure of the thesis shares (K_d = 20, K_p = 100, γ = 0.6, λ = 50: the ``common`` row of
#: ``thesis_results.json``); a figure's scenario names only what it changes.
THESIS_GAINS = {"controller.gamma": 0.6, "controller.lam": 50.0, "controller.Kd": 20.0, "controller.Kp": 100.0}

#: The thesis's noise case (§3.4): uniform measurement noise of ±0.1 mm (reading 17) and the 70 mT/m
#: gradient limit (reading 2).
NOISE_CASE = {"sensor.noise": "uniform", "sensor.amplitude": 1e-4, "actuator.u_max": 0.07}

_SECTIONS = ("controller.", "filter.")


def figure_settings(fig_id: str) -> dict[str, Any]:
    """The controller and filter keys of a thesis figure's scenario, as ``thesis_results.json`` gives them.

    Parameters
    ----------
    fig_id : str
        A figure id of ``thesis_results.json`` (``"3-12b"``).

    Returns
    -------
    dict
        Dotted scenario key → value, only the ``controller.*`` and ``filter.*`` keys (a new dict).

    Raises
    ------
    UnknownKeyError
        For an unknown figure id.

    Examples
    --------
    >>> figure_settings("3-12b")
    {'controller.Gbar': 0.0002, 'controller.Ktsm': 370.0}
    >>> figure_settings("3-15a")["filter.time_constant"]
    0.01
    """
    rows = {f["id"]: f for f in thesis_figures()["figures"]}
    if fig_id not in rows:
        raise UnknownKeyError(f"figure {fig_id!r}: not in thesis_results.json; known figures are {', '.join(rows)}")
    return {k: v for k, v in rows[fig_id]["scenario"].items() if k.startswith(_SECTIONS)}


#: Fig. 3-4's TDC gains Ḡ of Figs. 3-4b and 3-4c: the thesis found 0.003 stable and 0.004 unstable (delayed
#: acceleration estimate); ``analyze`` checks both.
THESIS_GBARS = tuple(figure_settings(i)["controller.Gbar"] for i in ("3-4b", "3-4c"))

#: The thesis's hand-tuned sets for noise (Fig. 3-12), ``tune``'s references: the figure's keys and
#: :data:`THESIS_GAINS`.
REFERENCE_SETS = {f"Fig. {i}": {**figure_settings(i), **THESIS_GAINS} for i in ("3-12a", "3-12b", "3-12c")}


def _thesis_set(source, fig_id, placement):
    """One placement's thesis set for ``compare-filters``: the figure's keys, the common gains, the law."""
    keys = {k: v for k, v in figure_settings(fig_id).items() if k != "filter.placement"}
    return {"source": source, "filter.placement": placement, **keys, **THESIS_GAINS,
            "controller.law": "tdc-tsm"}


#: The thesis's best noise setting (Fig. 3-12b, no filter): the ``none`` row of the ``thesis`` and
#: ``tuned`` presets, and the controller of :data:`NOISE_SCENARIO`.
BASELINE_SETTINGS = _thesis_set("thesis Fig. 3-12b", "3-12b", "none")

#: The thesis's noise case (:data:`NOISE_CASE`); its own controller is Fig. 3-12b's
#: (:data:`BASELINE_SETTINGS`), its filter settings the package defaults.
NOISE_SCENARIO = Scenario().updated({**NOISE_CASE, **{k: v for k, v in BASELINE_SETTINGS.items() if k != "source"}})
#: How rows that run :data:`NOISE_SCENARIO`'s own settings are labelled (``"scenario " + label``).
NOISE_SCENARIO_LABEL = "thesis noise case (Fig. 3-12b gains)"

#: The thesis's gain sets per placement (the thesis has no Kalman filter, so there is no ``kalman`` entry).
#: Their ``filter.time_constant`` is T_c in seconds (reading 13); Figs. 3-17 and 3-18 use K_tsm = 150
#: (reading 16).
THESIS_SETTINGS = {
    "none": BASELINE_SETTINGS,
    "feedback": _thesis_set("thesis Fig. 3-15a", "3-15a", "feedback"),
    "command": _thesis_set("thesis Fig. 3-15b", "3-15b", "command"),
    "velocity": _thesis_set("thesis Fig. 3-17a", "3-17a", "velocity"),
    "acceleration": _thesis_set("thesis Fig. 3-18c (Fig. 3-17b gains, best T_c = 0.005 s)", "3-18c",
                                "acceleration"),
}

#: Kalman settings found by the search of ``docs/filter-tuning.md`` (tuning seeds 1000–1249, never 0–49).
TUNED_SETTINGS = {
    # The most chattering cut found with the 95th-percentile peak under the wall (p95 0.69 mm on seeds
    # 1000-1049, 0.65 mm on 1050-1249; median TV 1.44x below Fig. 3-12b's on both).
    "kalman": {
        "source": "tuned (seeds 1000-1249): most TV cut with p95 peak < 0.7 mm",
        "filter.placement": "kalman", "controller.acceleration_estimate": "central",
        "controller.Gbar": 4.7e-4, "controller.Ktsm": 427.0, "controller.gamma": 0.65,
        "controller.lam": 5.5, "controller.Kd": 41.3, "controller.Kp": 170.0,
        "filter.process_noise": 5.3e4, "filter.initial_covariance": [4.15e-9, 2.6e-3, 1.29e4],
    },
    # The best tracking found with the median TV cut 3x: p95 0.78 mm on seeds 1000-1049 and 0.75 mm on
    # 1050-1249 (Fig. 3-12b: 0.77 and 0.80 mm), median TV 3.15x below Fig. 3-12b's.
    "kalman-low-chatter": {
        "source": "tuned (seeds 1000-1249): best p95 peak with TV cut 3x",
        "filter.placement": "kalman", "controller.acceleration_estimate": "central",
        "controller.tdc_antiwindup": True,
        "controller.Gbar": 3.71e-4, "controller.Ktsm": 773.0, "controller.gamma": 0.625,
        "controller.lam": 2.94, "controller.Kd": 33.4, "controller.Kp": 125.0,
        "filter.process_noise": 8.2e3, "filter.initial_covariance": [1.39e-9, 1.78e-3, 4.29e3],
    },
}

#: The disturbance observer's settings (``filter.placement = "observer"``): a grid over q, K_d, K_p and
#: K_tsm on tuning seeds 1000-1039, the choice made on seeds 2000-2199, and the result judged on held-out
#: seeds by ``benchmarks/observer_goals.py``. Ḡ is the bead's ρ_r / M = 0.0041 (T/m)/(m/s²), so the
#: observer's b̄ = 1/Ḡ is its V M / m, and the TDC term cancels the last command; with TDC anti-windup the
#: law builds on the saturated command the observer sees.
OBSERVER_SETTINGS = {
    "observer": {
        "source": "tuned (grid on seeds 1000-1039, chosen on 2000-2199): observer, model-free start",
        "filter.placement": "observer", "filter.prior": "none", "filter.process_noise": 0.1,
        "controller.acceleration_estimate": "central", "controller.tdc_antiwindup": True,
        "controller.Gbar": 0.0041, "controller.Kd": 30.0, "controller.Kp": 3200.0, "controller.Ktsm": 50.0,
    },
    "observer-prior": {
        "source": "tuned (grid on seeds 1000-1039, chosen on 2000-2199): observer, d̂ from the model at rest",
        "filter.placement": "observer", "filter.prior": "model", "filter.process_noise": 0.1,
        "controller.acceleration_estimate": "central", "controller.tdc_antiwindup": True,
        "controller.Gbar": 0.0041, "controller.Kd": 30.0, "controller.Kp": 3200.0, "controller.Ktsm": 20.0,
    },
}

#: The ``tuned`` preset: placement → dotted scenario keys, plus ``source``. The thesis's set where it
#: gives one; the Kalman estimator's and the observer's are tuned (:data:`TUNED_SETTINGS`,
#: :data:`OBSERVER_SETTINGS`; the observer's model-free one).
PLACEMENT_SETTINGS = {**THESIS_SETTINGS, "kalman": TUNED_SETTINGS["kalman"],
                      "observer": OBSERVER_SETTINGS["observer"]}

#: The named settings of ``compare-filters``: preset → placement → dotted scenario keys. A placement a
#: preset does not name runs the scenario's own settings.
SETTINGS_PRESETS = {"scenario": {}, "thesis": THESIS_SETTINGS, "tuned": PLACEMENT_SETTINGS}

#: Settings per filter placement for ``analyze``'s noise paths: those of :data:`PLACEMENT_SETTINGS`
#: without ``source`` and ``filter.placement``, so ``analyze`` and ``compare-filters`` rank the same loops.
NOISE_SETTINGS = {p: {k: v for k, v in s.items() if k not in ("source", "filter.placement")}
                  for p, s in PLACEMENT_SETTINGS.items()}


def preset(name: str, placement: str) -> dict[str, Any]:
    """The settings of one placement in a named preset of :data:`SETTINGS_PRESETS`.

    Parameters
    ----------
    name : str
        ``"scenario"``, ``"thesis"`` or ``"tuned"``.
    placement : str
        A filter placement.

    Returns
    -------
    dict
        Dotted scenario keys (and ``source``); ``{}`` when the preset keeps the scenario's own settings.

    Raises
    ------
    UnknownKeyError
        For an unknown preset.

    Examples
    --------
    >>> preset("tuned", "kalman")["filter.process_noise"]
    53000.0
    >>> preset("thesis", "kalman"), preset("scenario", "none")
    ({}, {})
    """
    if name not in SETTINGS_PRESETS:
        raise UnknownKeyError(f"preset {name!r}: must be one of {', '.join(SETTINGS_PRESETS)}")
    return SETTINGS_PRESETS[name].get(placement, {})
