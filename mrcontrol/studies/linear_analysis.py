"""Linear analysis of the block diagram: desired dynamics, operating points, the sampled closed loop,
the Ḡ stability limit, loop margins and noise paths — on python-control's LTI tools.

**What linearisation does to the TSM term.** The TSM term ``K_tsm |x|^γ sat(λ x)`` behaves like
``K_tsm λ |x|^γ x`` near the sliding manifold, so for γ > 0 its derivative at x = 0 is exactly zero:
the TSM term drops out of the linear model, whose dynamics are those of the TDC law alone. Finite
differences cannot see that (the slope of ``|x|^{1+γ}`` over a step h is ``h^γ``, which vanishes only
slowly), so :func:`linearize_loop` linearises the loop with ``K_tsm = 0`` — the same diagram, with the
derivative the TSM term has at the operating point. The TSM's nonlinear effect must be judged by
simulation. The manifold's integral then feeds nothing back, and states that no other state or output
depends on (that integral, unused differentiator-filter states) are left out of the eigenvalues: their
eigenvalue 1 is not a property of the loop. :func:`linearize` is ``control.linearize`` with those states
removed; a noise path's H2 norm is taken over the states the noise reaches and that reach the output
(:func:`noise_path`), so that no such state, nor an estimator's covariance, puts a mode on the unit
circle into it.

**Margins with more than one axis.** The loop is broken at one command direction at a time, the
others closed (:func:`loop_margins`, :func:`multiaxis_margins`, :data:`MARGIN_DEFINITION`): at each
axis, and along and across the vessel, where the linear loop decouples into its modes. The crossovers
are found on the frequency response (:func:`frequency_margins`), not by ``control.margin``. The
nonlinear check of the Ḡ limit displaces the bead along and across the vessel
(:func:`perturbation_directions`), so that it excites every mode.

**Where things live now.** This module re-exports the names it has always had; each idea has its own
module in :mod:`mrcontrol.studies.linear`: :mod:`~mrcontrol.studies.linear.desired` (desired dynamics,
the sliding manifold), :mod:`~mrcontrol.studies.linear.operating_point` (hover scenario, trim, operating
point, runs from it), :mod:`~mrcontrol.studies.linear.limit` (linearisation, the Ḡ limit),
:mod:`~mrcontrol.studies.linear.margins` (loop margins) and :mod:`~mrcontrol.studies.linear.noise`
(noise paths), with :mod:`~mrcontrol.studies.linear.common` for what they share.
"""

from ..closed_loop import build_loop  # noqa: F401  (was importable from here)
from .linear.common import LINEARIZE_EPS, AnalysisError  # noqa: F401
from .linear.desired import desired_dynamics, sliding_manifold
from .linear.limit import (
    LinearLoop,
    gbar_critical,
    gbar_critical_nonlinear,
    linearize,
    linearize_loop,
    perturbation_directions,
    spectral_radius,
)
from .linear.margins import (
    MARGIN_DEFINITION,
    frequency_margins,
    loop_margins,
    margin_directions,
    multiaxis_margins,
    open_loop,
)
from .linear.noise import noise_input_loop, noise_path
from .linear.operating_point import (
    UPDATE_TOLERANCE,
    hover_scenario,
    operating_point,
    run_from_operating_point,
    trim_command,
)

__all__ = [
    "AnalysisError", "desired_dynamics", "sliding_manifold", "hover_scenario", "trim_command",
    "operating_point", "run_from_operating_point", "linearize_loop", "LinearLoop", "spectral_radius", "gbar_critical",
    "gbar_critical_nonlinear", "perturbation_directions", "open_loop", "MARGIN_DEFINITION", "margin_directions",
    "loop_margins", "multiaxis_margins", "frequency_margins", "noise_input_loop", "noise_path", "linearize",
    "UPDATE_TOLERANCE",
]
