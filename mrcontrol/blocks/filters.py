"""Filters against measurement noise (§2.4.3, §3.4): the names of earlier releases, from their homes.

This module re-exports; each name lives with the idea it belongs to:

- :mod:`mrcontrol.placements`: the placement table :data:`PLACEMENT_ESTIMATES` and :data:`PLACEMENTS`,
  a fact about the loop that the controller and the diagram read;
- :mod:`mrcontrol.blocks.filter_section`: the ``[filter]`` section :class:`Filter` and :data:`PRIORS`;
- :mod:`mrcontrol.blocks.lowpass`: the low-pass filter ``yfilt``/``ufilt`` (eq. 2-36) and the filtered
  differentiator of eq. 3-18 (:func:`filtered_derivative`);
- :mod:`mrcontrol.blocks.kalman`: the Kalman estimator ``kf`` (design, noise, step, kernel, block) and its
  measurement variance R (:func:`measurement_variance`).
"""

from ..placements import PLACEMENT_ESTIMATES, PLACEMENTS
from .filter_section import PRIORS, Filter
from .kalman import (
    KALMAN_COVARIANCE,
    KALMAN_NAME,
    KALMAN_STATES,
    kalman_block,
    kalman_design,
    kalman_initial_state,
    kalman_kernel,
    kalman_noise,
    kalman_step,
    measurement_variance,
)
from .lowpass import filtered_derivative, lowpass_alpha, lowpass_block, lowpass_kernel

__all__ = [
    "PLACEMENT_ESTIMATES",
    "PLACEMENTS",
    "KALMAN_NAME",
    "KALMAN_STATES",
    "KALMAN_COVARIANCE",
    "PRIORS",
    "filtered_derivative",
    "Filter",
    "lowpass_alpha",
    "lowpass_kernel",
    "lowpass_block",
    "kalman_design",
    "kalman_step",
    "kalman_initial_state",
    "kalman_noise",
    "kalman_kernel",
    "kalman_block",
    "measurement_variance",
]
