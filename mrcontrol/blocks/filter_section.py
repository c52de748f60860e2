"""The ``[filter]`` section: where a filter sits and how the low-pass, Kalman and observer blocks are tuned.

One section serves three block modules: ``time_constant`` tunes the low-pass filter and the filtered
differentiator (:mod:`~mrcontrol.blocks.lowpass`); ``measurement_variance``, ``process_noise`` and
``initial_covariance`` the Kalman estimator (:mod:`~mrcontrol.blocks.kalman`); these and ``input_gain``
and ``prior`` the disturbance observer (:mod:`~mrcontrol.blocks.observer`). ``placement`` is one of
:data:`~mrcontrol.placements.PLACEMENTS`, the places of the loop.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import _validate as _v
from ..errors import ParameterError
from ..placements import PLACEMENTS

__all__ = ["PRIORS", "Filter"]

#: Where the observer's disturbance estimate starts (``filter.prior``): at 0, or from the model.
PRIORS = ("none", "model")


def _covariance(name, value):
    try:
        m = np.asarray(value, dtype=float)
        if np.asarray(value).dtype.kind not in "iuf":     # booleans and strings are not variances
            m = None
    except (TypeError, ValueError, OverflowError):      # OverflowError: an int past the largest float
        m = None
    if m is not None and m.shape == (3,):
        m = np.diag(m)
    if m is None or m.shape != (3, 3) or not np.all(np.isfinite(m)):
        raise ParameterError(f"{name} = {_v.shown(value)}: must be 3 variances or a 3x3 matrix")
    big = np.max(np.abs(m))
    c = m / big if big > 1e307 else m    # near the largest float c + cᵀ overflows: judge m scaled to 1
    # Symmetry to rounding, relative to each entry (variances here span 1e-9 m² to 1e2 (m/s²)²).
    asym = np.abs(c - c.T) > 1e-12 * np.maximum(np.abs(c), np.abs(c.T)) + 1e-300
    # Positive definite: the eigenvalues of c + cᵀ (twice the symmetric part) are all > 0 (an all-zero
    # matrix fails here too).
    if asym.any() or np.any(np.linalg.eigvalsh(c + c.T) <= 0):
        raise ParameterError(f"{name} = {value!r}: must be symmetric positive definite")
    return tuple(map(tuple, m.tolist()))


@dataclass(frozen=True)
class Filter:
    """The ``[filter]`` section.

    Parameters
    ----------
    placement : {"none", "feedback", "command", "velocity", "acceleration", "kalman", "observer"}
        Default "none". ``observer`` is the input-aware disturbance observer
        (:mod:`mrcontrol.blocks.observer`).
    time_constant : float
        T_c of the low-pass filter or the filtered differentiator, s (> 0). Default 0.01 (§3.4).
    measurement_variance : float or None
        Kalman (and observer) R, m² (> 0). None (default) takes it from the sensor's noise spec.
    process_noise : float
        Kalman q, the spectral density of the white jerk, m²/s⁵ (> 0); for the observer, of the white
        rate of change of its disturbance d (the same units). Default 3e5: with the default
        (Fig. 3-5b) gains under ±0.1 mm noise and 70 mT/m it keeps the 95th-percentile peak error over
        seeds 0-49 at 0.56 mm (q = 1e3 lags: 1.72 mm).
    initial_covariance : 3 variances, a 3x3 matrix, or None
        Kalman P_0 for (p, v, a) in m², (m/s)², (m/s²)² (the observer's for (p, v, d)); must be
        symmetric positive definite. None (default) is diag(R, 1e-4, 1e2).
    input_gain : float or None
        The observer's b̄ in p̈ = b̄ u* + d, (m/s²)/(T/m) (> 0). None (default) is 1/Ḡ, the controller's
        own input gain.
    prior : {"none", "model"}
        Where the observer's d̂ starts: ``none`` (default) at 0, model-free; ``model`` at the bead's
        acceleration at rest with no command (weight, the flow's drag at t = 0, the disturbance): a model
        assumption.
    """

    placement: str = "none"
    time_constant: float = 0.01
    measurement_variance: float | None = None
    process_noise: float = 3e5
    initial_covariance: tuple[tuple[float, ...], ...] | None = None
    input_gain: float | None = None
    prior: str = "none"

    def __post_init__(self) -> None:
        _v.choice("filter.placement", self.placement, PLACEMENTS)
        object.__setattr__(self, "time_constant", _v.real("filter.time_constant", self.time_constant, gt=0))
        if self.measurement_variance is not None:
            object.__setattr__(self, "measurement_variance",
                               _v.real("filter.measurement_variance", self.measurement_variance, gt=0))
        object.__setattr__(self, "process_noise", _v.real("filter.process_noise", self.process_noise, gt=0))
        if self.initial_covariance is not None:
            object.__setattr__(self, "initial_covariance",
                               _covariance("filter.initial_covariance", self.initial_covariance))
        if self.input_gain is not None:
            object.__setattr__(self, "input_gain", _v.real("filter.input_gain", self.input_gain, gt=0))
        _v.choice("filter.prior", self.prior, PRIORS)
