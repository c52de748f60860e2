"""What the linear analysis's modules share: its error, the finite-difference step, the loop with the
TSM term off, the states nothing depends on, and the pieces of the diagram it rebuilds
(:func:`loop_connections`, :func:`scenario_kalman_design`, re-exported from :mod:`mrcontrol.closed_loop`).

**What linearisation does to the TSM term.** The TSM term ``K_tsm |x|^γ sat(λ x)`` behaves like
``K_tsm λ |x|^γ x`` near the sliding manifold, so for γ > 0 its derivative at x = 0 is exactly zero:
the TSM term drops out of the linear model, whose dynamics are those of the TDC law alone (:func:`tdc_only`).
"""

from __future__ import annotations

from dataclasses import replace
from typing import TYPE_CHECKING

import numpy as np

from ...closed_loop import loop_connections, scenario_kalman_design
from ...errors import MrcontrolError

if TYPE_CHECKING:
    from ...scenario import Scenario

__all__ = ["AnalysisError", "LINEARIZE_EPS", "tdc_only", "dead_states", "loop_connections", "scenario_kalman_design"]


#: The finite-difference step of ``control.linearize`` (its default 1e-6 is one-sided and the same for
#: every state: in metres it is large, and ρ at Ḡ = 0.003 came out 0.982743 against 0.982872 from a
#: central difference scaled per state, ``tests/studies/test_linear_analysis_independent.py``). 1e-9
#: agrees with that reference to 2e-7.
LINEARIZE_EPS = 1e-9


class AnalysisError(MrcontrolError, ValueError):
    """The analysis cannot be done for this scenario (no operating point, an unstable loop, …)."""


def tdc_only(scenario: Scenario) -> Scenario:
    """The scenario with the TSM term off (``controller.Ktsm = 0``): the loop the linear model describes.

    Parameters
    ----------
    scenario : Scenario

    Returns
    -------
    Scenario
    """
    return replace(scenario, controller=replace(scenario.controller, Ktsm=0.0))


def dead_states(A: np.ndarray, C: np.ndarray) -> list[int]:
    """Indices of states nothing depends on (no other state, no output), removed repeatedly.

    Parameters
    ----------
    A : ndarray, shape (n, n)
        The state matrix.
    C : ndarray, shape (p, n)
        The output matrix.

    Returns
    -------
    list of int
        The indices of the states kept, increasing.
    """
    keep = list(range(A.shape[0]))
    changed = True
    while changed:
        changed = False
        for i in list(keep):
            others = [j for j in keep if j != i]
            if not np.any(A[others, i]) and not np.any(C[:, i]):
                keep.remove(i)
                changed = True
    return keep
