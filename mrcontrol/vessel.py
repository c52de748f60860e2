"""The blood vessel: a straight tube, its centre line, and the bead's clearance to the wall.

The vessel is given by a point on its centre line, a direction and an inner radius R (1 mm, §3.1.5).
Blood flows along the centre line, down the vessel. The wall clearance at each time is
``R - r - d``, with r the bead radius and d the bead's distance from the centre line; ``wall_contact``
means the clearance went to zero or below.

A model with a single axis, along the vessel, cannot represent a sideways offset. There the tracking
error is taken as the offset the bead may have (the thesis's rule of §3.1.5), so ``d = |e|`` and wall
contact is ``|e| >= R - r``, the 0.7 mm rule for the default geometry. With two or more axes, d is the
true distance of the bead from the centre line.
"""

from dataclasses import dataclass

import numpy as np

from . import _validate as _v
from .errors import ParameterError

__all__ = ["Vessel", "vessel_geometry", "centreline_distance", "wall_clearance"]


@dataclass(frozen=True)
class Vessel:
    """The ``[vessel]`` section.

    Parameters
    ----------
    radius : float
        Inner radius R, m (> 0). Default 1e-3 (a 2 mm vessel).
    direction : tuple of float or None
        Direction of the centre line in the model's axes, pointing up the vessel (the flow runs the
        other way). None (default): vertical, along +z (along the first axis when z is not modelled).
    point : tuple of float or None
        A point of the centre line in the model's axes, m. None (default): the trajectory's start.
    """

    radius: float = 1e-3
    direction: object = None
    point: object = None

    def __post_init__(self):
        object.__setattr__(self, "radius", _v.real("vessel.radius", self.radius, gt=0))
        if self.direction is not None:
            d = _v.vector("vessel.direction", self.direction)
            if not any(d):
                raise ParameterError(f"vessel.direction = {list(d)}: must be a non-zero vector")
            object.__setattr__(self, "direction", d)
        if self.point is not None:
            object.__setattr__(self, "point", _v.vector("vessel.point", self.point))


def vessel_geometry(vessel, axes, start):
    """Centre-line point and unit direction (up the vessel) in the model's axes.

    Parameters
    ----------
    vessel : Vessel
    axes : tuple of str
        The modelled axes.
    start : array_like, shape (n_axes,)
        The trajectory's start (the default point).

    Returns
    -------
    point, unit : ndarray, shape (n_axes,)
    """
    n = len(axes)
    if vessel.direction is None:
        d = np.array([1.0 if a == "z" else 0.0 for a in axes])
        if not d.any():
            d[0] = 1.0
    else:
        d = np.asarray(vessel.direction, dtype=float)
        if d.size != n:
            raise ParameterError(f"vessel.direction = {d.tolist()}: must have {n} value(s), one per axis "
                                 f"{list(axes)}")
    point = np.asarray(start if vessel.point is None else vessel.point, dtype=float)
    if point.size != n:
        raise ParameterError(f"vessel.point = {point.tolist()}: must have {n} value(s), one per axis {list(axes)}")
    return point, d / np.linalg.norm(d)


def centreline_distance(p, point, unit):
    """Distance (m) of positions ``p`` (shape (n_axes, …)) from the line through ``point`` along ``unit``."""
    rel = np.asarray(p, dtype=float) - np.asarray(point, dtype=float).reshape((-1,) + (1,) * (np.ndim(p) - 1))
    along = np.tensordot(unit, rel, axes=(0, 0))
    return np.sqrt(np.maximum(np.sum(rel * rel, axis=0) - along * along, 0.0))


def wall_clearance(p, p_d, vessel_radius, bead_radius, point, unit):
    """Wall clearance ``R - r - d`` (m), shape ``p.shape[1:]``; see the module notes for one axis."""
    p = np.asarray(p, dtype=float)
    if p.shape[0] == 1:
        d = np.abs(np.asarray(p_d, dtype=float)[0] - p[0])
    else:
        d = centreline_distance(p, point, unit)
    return vessel_radius - bead_radius - d
