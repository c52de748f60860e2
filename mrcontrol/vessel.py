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

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from . import _validate as _v
from .errors import ParameterError

if TYPE_CHECKING:
    from numpy.typing import ArrayLike

__all__ = ["Vessel", "path_direction", "vessel_geometry", "centreline_distance", "wall_clearance"]


@dataclass(frozen=True)
class Vessel:
    """The ``[vessel]`` section.

    Parameters
    ----------
    radius : float
        Inner radius R, m (> 0, at most :data:`~mrcontrol.limits.MAX_POSITION`). Default 1e-3 (a 2 mm vessel).
    direction : tuple of float or None
        Direction of the centre line in the model's axes, pointing up the vessel (the flow runs the
        other way). None (default): along the desired path when the model has two or three axes and
        the path is a straight line (the vessel the path was drawn in, :func:`path_direction`);
        otherwise vertical, along +z. In 1-D the model runs along the vessel.
    point : tuple of float or None
        A point of the centre line in the model's axes, m, each value in ±1 m, for two or three axes
        (in 1-D there is no sideways offset to place). None (default): the trajectory's start.
    """

    radius: float = 1e-3
    direction: object = None
    point: object = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "radius", _v.real("vessel.radius", self.radius, gt=0))
        if self.direction is not None:
            d = _v.vector("vessel.direction", self.direction)
            if not any(d):
                raise ParameterError(f"vessel.direction = {list(d)}: must be a non-zero vector")
            object.__setattr__(self, "direction", d)
        if self.point is not None:
            object.__setattr__(self, "point", _v.vector("vessel.point", self.point))


def path_direction(points: ArrayLike, axes: Sequence[str]) -> tuple[float, ...] | None:
    """Unit direction of a straight path, pointing up (+z) where it climbs; None if it is not straight.

    Parameters
    ----------
    points : array_like, shape (n_points, n_axes)
        The trajectory's start and segment end points, m. Rest-to-rest quintic segments run along the
        straight line between their end points, so these points describe the whole path.
    axes : tuple of str
        The modelled axes.

    Returns
    -------
    tuple of float or None
        None for a path that stays at one point or bends.
    """
    rel = np.asarray(points, dtype=float) - np.asarray(points, dtype=float)[0]
    size = np.sqrt(np.sum(rel * rel, axis=1))
    if rel.shape[1] < 2 or not size.max() > 0:
        return None
    unit = rel[np.argmax(size)] / size.max()
    off = rel - np.outer(rel @ unit, unit)
    if np.sqrt(np.sum(off * off, axis=1)).max() > 1e-9 * size.max():
        return None
    z = axes.index("z") if "z" in axes else None
    if z is not None and unit[z] < 0:
        unit = -unit
    return tuple(unit.tolist())


def vessel_geometry(vessel: Vessel, axes: Sequence[str], points: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """Centre-line point and unit direction (up the vessel) in the model's axes.

    Parameters
    ----------
    vessel : Vessel
    axes : tuple of str
        The modelled axes.
    points : array_like, shape (n_axes,) or (n_points, n_axes)
        The trajectory's start, or its start and segment end points. The start is the default point;
        with two or more axes, a straight path is the default direction (:func:`path_direction`).

    Returns
    -------
    point, unit : ndarray, shape (n_axes,)
    """
    n = len(axes)
    points = np.atleast_2d(np.asarray(points, dtype=float))
    if vessel.direction is None:
        along = path_direction(points, axes) if n > 1 else None
        d = np.array(along if along is not None else [1.0 if a == "z" else 0.0 for a in axes])
        if not d.any():
            d[0] = 1.0
    else:
        d = np.asarray(vessel.direction, dtype=float)
        if d.size != n:
            raise ParameterError(f"vessel.direction = {d.tolist()}: must have {n} value(s), one per axis "
                                 f"{list(axes)}")
    point = points[0] if vessel.point is None else np.asarray(vessel.point, dtype=float)
    if point.size != n:
        raise ParameterError(f"vessel.point = {point.tolist()}: must have {n} value(s), one per axis {list(axes)}")
    d = d / np.max(np.abs(d))               # scaled first: the square of a tiny component underflows
    return point, d / np.linalg.norm(d)


def centreline_distance(p: ArrayLike, point: ArrayLike, unit: ArrayLike) -> np.ndarray:
    """Distance (m) of positions ``p`` from the line through ``point`` along ``unit``.

    Parameters
    ----------
    p : array_like, shape (n_axes, ...)
        Positions, m.
    point : array_like, shape (n_axes,)
        A point of the line, m.
    unit : array_like, shape (n_axes,)
        Unit direction of the line.

    Returns
    -------
    ndarray, shape ``p.shape[1:]``

    Examples
    --------
    >>> centreline_distance([[0.003], [0.004]], [0.0, 0.0], [0.0, 1.0]).round(12).tolist()
    [0.003]
    """
    rel = np.asarray(p, dtype=float) - np.asarray(point, dtype=float).reshape((-1,) + (1,) * (np.ndim(p) - 1))
    unit = np.asarray(unit, dtype=float)
    along = unit[0] * rel[0]
    for i in range(1, len(unit)):          # summed axis by axis, not by tensordot: BLAS's order (so the
        along = along + unit[i] * rel[i]   # last bits) depends on the batch's layout and width
    return np.sqrt(np.maximum(np.sum(rel * rel, axis=0) - along * along, 0.0))


def wall_clearance(p: ArrayLike, p_d: ArrayLike, vessel_radius: float | np.ndarray, bead_radius: float | np.ndarray,
                   point: ArrayLike, unit: ArrayLike) -> np.ndarray:
    """Wall clearance ``R - r - d`` (m), shape ``p.shape[1:]``; see the module notes for one axis.

    Parameters
    ----------
    p, p_d : array_like, shape (n_axes, ...)
        True and desired positions, m (with one axis, d = |p_d - p|).
    vessel_radius, bead_radius : float or array_like
        R and r, m (arrays broadcast over the batch).
    point, unit : array_like, shape (n_axes,)
        The centre line (:func:`vessel_geometry`).
    """
    p = np.asarray(p, dtype=float)
    if p.shape[0] == 1:
        d = np.abs(np.asarray(p_d, dtype=float)[0] - p[0])
    else:
        d = centreline_distance(p, point, unit)
    return vessel_radius - bead_radius - d
