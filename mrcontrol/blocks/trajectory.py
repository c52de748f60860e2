"""Desired trajectory: rest-to-rest quintic segments (eqs. 3-6 to 3-13) and its source block.

A trajectory starts at a point and moves through segments; each segment is a quintic polynomial from
the previous point to its ``to`` point in ``duration`` seconds, with zero velocity and acceleration at
both ends (the boundary conditions of eqs. 3-7 to 3-12). After the last segment the trajectory holds
its final point.

The printed third segment of eq. 3-13 does not start at 10 mm (reading 5); the ``thesis-1d`` preset
builds it from the boundary conditions instead, which gives ``p(t) = 0.01 - q(t - 3.5)``.
"""

from __future__ import annotations

import bisect
from dataclasses import dataclass, field
from functools import cached_property
from typing import TYPE_CHECKING, Any

import numpy as np

from .. import _validate as _v
from ..errors import ParameterError
from ..limits import MAX_POSITION, MAX_SEGMENT_DURATION, MIN_SEGMENT_DURATION
from .kernel import Kernel, io_block, vector_labels

if TYPE_CHECKING:
    import control
    from numpy.typing import ArrayLike

__all__ = [
    "Segment",
    "Trajectory",
    "check_position",
    "TRAJECTORY_PRESETS",
    "trajectory_preset",
    "quintic_coefficients",
    "evaluate_trajectory",
    "trajectory_kernel",
    "trajectory_source",
]


def quintic_coefficients(p0: ArrayLike, pf: ArrayLike, tf: float, v0: ArrayLike = 0.0, vf: ArrayLike = 0.0,
                         a0: ArrayLike = 0.0, af: ArrayLike = 0.0) -> np.ndarray:
    """Coefficients a_0 … a_5 of the quintic of eqs. 3-7 to 3-12.

    Eq. 3-11 is printed with ``30 p_f - 30 p_0``; the quintic that meets the boundary conditions (and
    the coefficients printed in eq. 3-13) has ``30 p_0 - 30 p_f``, which is what is used here.

    Parameters
    ----------
    p0, pf : float or array_like
        Start and end positions, m, each within ±:data:`~mrcontrol.limits.MAX_POSITION` (1 m), as
        :class:`Segment`'s.
    tf : float
        Segment duration, s (:data:`~mrcontrol.limits.MIN_SEGMENT_DURATION` to
        :data:`~mrcontrol.limits.MAX_SEGMENT_DURATION`, 1e-6 to 1e6).
    v0, vf, a0, af : float or array_like
        Start and end velocities (m/s) and accelerations (m/s²), finite.

    Returns
    -------
    ndarray, shape (6, *broadcast shape)
        ``a[k]`` multiplies ``t**k``.

    Raises
    ------
    ParameterError
        If an argument is out of its range or not real numbers, the shapes do not broadcast, or a
        coefficient overflows (velocities or accelerations too large for the duration).

    Examples
    --------
    >>> [round(float(a), 6) for a in quintic_coefficients(0.0, 0.01, 1.5)]
    [0.0, 0.0, 0.0, 0.02963, -0.02963, 0.007901]
    """
    f = "quintic_coefficients"
    tf = _v.real(f"{f}: tf", tf, ge=MIN_SEGMENT_DURATION, le=MAX_SEGMENT_DURATION)
    ends = {name: _v.real_array(f"{f}: {name}", x, ge=-MAX_POSITION, le=MAX_POSITION) for name, x in
            (("p0", p0), ("pf", pf))}
    rates = {name: _v.real_array(f"{f}: {name}", x) for name, x in (("v0", v0), ("vf", vf), ("a0", a0), ("af", af))}
    try:
        args = np.broadcast_arrays(*ends.values(), *rates.values())
    except ValueError:
        shapes = ", ".join(f"{name} {x.shape}" for name, x in {**ends, **rates}.items())
        raise ParameterError(f"{f}: the shapes {shapes} do not broadcast") from None
    with np.errstate(over="ignore", invalid="ignore"):
        a = _quintic_coefficients(tf, *args)
    if not np.all(np.isfinite(a)):
        raise ParameterError(f"{f}: a coefficient overflows (past 1.798e+308): v0, vf, a0 or af is too large "
                             f"for tf = {tf!r}")
    return a


def _quintic_coefficients(tf, p0, pf, v0, vf, a0, af):
    # eqs. 3-7 to 3-12 on checked, broadcast arrays
    a_0 = p0
    a_1 = v0
    a_2 = a0 / 2.0
    a_3 = (20 * pf - 20 * p0 - (8 * vf + 12 * v0) * tf - (3 * a0 - af) * tf**2) / (2 * tf**3)
    a_4 = (30 * p0 - 30 * pf + (14 * vf + 16 * v0) * tf + (3 * a0 - 2 * af) * tf**2) / (2 * tf**4)
    a_5 = (12 * pf - 12 * p0 - (6 * vf + 6 * v0) * tf - (a0 - af) * tf**2) / (2 * tf**5)
    return np.stack([a_0, a_1, a_2, a_3, a_4, a_5])


@dataclass(frozen=True)
class Segment:
    """One rest-to-rest quintic move.

    Parameters
    ----------
    to : tuple of float
        End point, m, one value per axis, each in [-:data:`~mrcontrol.limits.MAX_POSITION`,
        :data:`~mrcontrol.limits.MAX_POSITION`] (1 m).
    duration : float
        Time of the move, s (:data:`~mrcontrol.limits.MIN_SEGMENT_DURATION` to
        :data:`~mrcontrol.limits.MAX_SEGMENT_DURATION`, 1e-6 to 1e6).
    """

    to: tuple
    duration: float

    def __post_init__(self) -> None:
        to, duration = _checked_segment("trajectory.segments", self.to, self.duration)
        object.__setattr__(self, "to", to)
        object.__setattr__(self, "duration", duration)

    @classmethod
    def at(cls, index: int, to: ArrayLike, duration: float) -> Segment:
        """The segment ``trajectory.segments[index]``: as ``Segment(to, duration)``, with the index in
        the messages of the values it refuses.

        Parameters
        ----------
        index : int
            The segment's place in ``trajectory.segments``, from 0.
        to, duration
            As :class:`Segment`.

        Examples
        --------
        >>> Segment.at(2, [0.01], 1e9)
        Traceback (most recent call last):
        ...
        mrcontrol.errors.ParameterError: trajectory.segments[2].duration = 1000000000.0: must be >= 1e-06 and <= 1e+06
        """
        return cls(*_checked_segment(f"trajectory.segments[{index}]", to, duration))


def check_position(name: str, value: ArrayLike) -> tuple[float, ...]:
    """``value`` as a tuple of floats, each within ±:data:`~mrcontrol.limits.MAX_POSITION` (m), or raise
    :class:`~mrcontrol.errors.ParameterError` naming ``name[i]``, the value and the range.

    Far outside it the float spacing swallows the vessel: at 1e300 m, p_d - p is 0 whatever the error.

    Parameters
    ----------
    name : str
        The dotted key, e.g. ``"trajectory.start"`` or ``"vessel.point"``.
    value : array_like
        The position, m, one value per axis.

    Returns
    -------
    tuple of float

    Examples
    --------
    >>> check_position("trajectory.start", [1e300])
    Traceback (most recent call last):
    ...
    mrcontrol.errors.ParameterError: trajectory.start[0] = 1e+300: must be >= -1 and <= 1
    """
    if isinstance(value, (list, tuple)):
        for i, v in enumerate(value):
            _v.real(f"{name}[{i}]", v, ge=-MAX_POSITION, le=MAX_POSITION)
    return _v.vector(name, value)


def _segment_from(index, table):
    # A segment given as a table {"to": ..., "duration": ...}
    if not isinstance(table, dict) or set(table) != {"to", "duration"}:
        raise ParameterError(f"trajectory.segments[{index}] = {_v.shown(table)}: must be a Segment or a table "
                             "with exactly 'to' and 'duration'")
    return Segment.at(index, table["to"], table["duration"])


def _checked_segment(prefix, to, duration):
    return (check_position(f"{prefix}.to", to),
            _v.real(f"{prefix}.duration", duration, ge=MIN_SEGMENT_DURATION, le=MAX_SEGMENT_DURATION))


@dataclass(frozen=True)
class Trajectory:
    """A start point and a sequence of :class:`Segment`.

    Parameters
    ----------
    start : tuple of float
        Start point, m, one value per axis, each in [-:data:`~mrcontrol.limits.MAX_POSITION`,
        :data:`~mrcontrol.limits.MAX_POSITION`] (1 m).
    segments : tuple of Segment
        The moves, in order; each ``to`` has as many values as ``start``.
    """

    start: tuple = (0.0,)
    segments: tuple = field(default_factory=lambda: _thesis_1d_segments())

    def __post_init__(self) -> None:
        object.__setattr__(self, "start", check_position("trajectory.start", self.start))
        if isinstance(self.segments, (str, bytes)) or not hasattr(self.segments, "__iter__"):
            raise ParameterError(f"trajectory.segments = {self.segments!r}: must be a list of segments")
        segs = tuple(s if isinstance(s, Segment) else _segment_from(i, s) for i, s in enumerate(self.segments))
        for i, s in enumerate(segs):
            if len(s.to) != len(self.start):
                raise ParameterError(
                    f"trajectory.segments[{i}].to = {list(s.to)}: must have {len(self.start)} "
                    f"value(s), like trajectory.start")
        object.__setattr__(self, "segments", segs)

    @property
    def n_axes(self) -> int:
        """Number of axes the trajectory moves on."""
        return len(self.start)

    @cached_property
    def boundaries(self) -> np.ndarray:
        """Segment start and end times, s: array of length ``len(segments) + 1``, from 0."""
        b = np.concatenate([[0.0], np.cumsum([s.duration for s in self.segments])])
        b.setflags(write=False)
        return b

    @cached_property
    def _coef(self):
        if not self.segments:
            return np.asarray(self.start, dtype=float)[None, None, :] * np.eye(6)[:1, :, None]
        points = [self.start] + [s.to for s in self.segments]
        c = np.stack([quintic_coefficients(points[i], points[i + 1], s.duration)
                      for i, s in enumerate(self.segments)])
        c.setflags(write=False)
        return c

    @cached_property
    def _rows(self):
        # The boundaries and each segment's coefficients per axis as Python floats, for one time point
        return self.boundaries.tolist(), [c.T.tolist() for c in self._coef]

    def coefficients(self) -> np.ndarray:
        """Quintic coefficients, shape (n_segments, 6, n_axes); a_k multiplies τ**k."""
        return self._coef.copy()

    def __call__(self, t: ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Desired position, velocity and acceleration at ``t`` (see :func:`evaluate_trajectory`)."""
        return evaluate_trajectory(self, t)


def _thesis_1d_segments():
    return (Segment((0.01,), 1.5), Segment((0.01,), 2.0), Segment((0.0,), 1.5))


#: Named trajectories: the thesis's 1-D profile (eq. 3-13) and its 2-D 45° move (§3.1.4-A).
TRAJECTORY_PRESETS = {
    "thesis-1d": lambda: Trajectory((0.0,), _thesis_1d_segments()),
    "thesis-2d": lambda: Trajectory((0.0, 0.0), (Segment((0.01, 0.01), 1.5),)),
}


def trajectory_preset(name: str) -> Trajectory:
    """The :class:`Trajectory` of a preset name (eq. 3-13 read as in reading 5; §3.1.4-A).

    Parameters
    ----------
    name : {"thesis-1d", "thesis-2d"}
        A key of :data:`TRAJECTORY_PRESETS`.

    Returns
    -------
    Trajectory

    Examples
    --------
    >>> trajectory_preset("thesis-1d").boundaries.tolist()
    [0.0, 1.5, 3.5, 5.0]
    """
    _v.choice("trajectory.preset", name, tuple(TRAJECTORY_PRESETS))
    return TRAJECTORY_PRESETS[name]()


def evaluate_trajectory(traj: Trajectory, t: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Desired position, velocity and acceleration.

    Parameters
    ----------
    traj : Trajectory
        The desired path.
    t : float or array_like, shape (n_t,)
        Time, s, not NaN. Before 0 (down to -inf) the trajectory is at its start; after the end (up to
        inf) it holds its last point.

    Returns
    -------
    p_d, v_d, a_d : ndarray, shape (n_axes,) or (n_axes, n_t)
        In m, m/s and m/s².

    Raises
    ------
    ParameterError
        If ``traj`` is not a :class:`Trajectory` or ``t`` is not real numbers (NaN included).

    Examples
    --------
    >>> p_d, v_d, a_d = evaluate_trajectory(trajectory_preset("thesis-1d"), 0.75)
    >>> round(float(p_d[0]), 9), round(float(v_d[0]), 9), round(float(a_d[0]), 9)
    (0.005, 0.0125, 0.0)
    """
    if not isinstance(traj, Trajectory):
        raise ParameterError(f"evaluate_trajectory: traj = {_v.shown(traj)}: must be a Trajectory")
    t = _v.real_array("evaluate_trajectory: t", t, allow_inf=True)
    if t.ndim == 0:                                  # one time point: Python floats, the same bits
        p, v, a = _at(traj, float(t))
        return np.array(p), np.array(v), np.array(a)
    bounds = traj.boundaries
    coef = traj._coef                                # (n_seg, 6, n_axes)
    idx = np.clip(np.searchsorted(bounds, t, side="right") - 1, 0, coef.shape[0] - 1)
    tau = np.clip(t, 0.0, bounds[-1]) - bounds[idx]
    return _quintic(np.moveaxis(np.moveaxis(coef[idx], -1, 0), -1, 0), tau)   # c: (6, n_axes, n_t)


def _quintic(c, tau):
    # p, v, a of the quintic with coefficients c[0..5] at τ (Horner)
    p = c[0] + tau * (c[1] + tau * (c[2] + tau * (c[3] + tau * (c[4] + tau * c[5]))))
    v = c[1] + tau * (2 * c[2] + tau * (3 * c[3] + tau * (4 * c[4] + tau * 5 * c[5])))
    a = 2 * c[2] + tau * (6 * c[3] + tau * (12 * c[4] + tau * 20 * c[5]))
    return p, v, a


def _at(traj, t):
    # p_d, v_d, a_d at one time t (s) as lists of floats, one per axis; held before 0 and after the end
    bounds, rows = traj._rows
    i = min(max(bisect.bisect_right(bounds, t) - 1, 0), len(rows) - 1)
    tau = min(max(t, 0.0), bounds[-1]) - bounds[i]
    pva = [_quintic(c, tau) for c in rows[i]]
    return [x[0] for x in pva], [x[1] for x in pva], [x[2] for x in pva]


def trajectory_kernel(traj: Trajectory) -> Kernel:
    """The :class:`~mrcontrol.blocks.Kernel` of :func:`trajectory_source` (outputs of shape (3 n_axes, 1)).

    Parameters
    ----------
    traj : Trajectory
        The desired path.

    Returns
    -------
    Kernel

    Examples
    --------
    >>> trajectory_kernel(trajectory_preset("thesis-1d")).outputs
    ('p_d[0]', 'v_d[0]', 'a_d[0]')
    """
    n = traj.n_axes

    def output(t, x, u, p=None):
        p_d, v_d, a_d = _at(traj, float(t))
        return np.array(p_d + v_d + a_d)[:, None]

    def timeline(times, p=None):
        return np.concatenate(evaluate_trajectory(traj, times))

    return Kernel(inputs=(), outputs=tuple(vector_labels("p_d", n) + vector_labels("v_d", n)
                                           + vector_labels("a_d", n)), output=output, timeline=timeline)


def trajectory_source(traj: Trajectory, *, name: str = "traj") -> control.NonlinearIOSystem:
    """Trajectory source block.

    A static block (``dt=None``, no states, no inputs), so it connects to the sampled loop.

    Parameters
    ----------
    traj : Trajectory
        The desired path.
    name : str
        System name.

    Returns
    -------
    control.NonlinearIOSystem
        Outputs ``p_d[i]``, ``v_d[i]``, ``a_d[i]`` for each axis i (m, m/s, m/s²).

    Examples
    --------
    >>> blk = trajectory_source(trajectory_preset("thesis-2d"))
    >>> blk.output_labels, round(float(blk.output(1.5, [], [])[0]), 9)
    (['p_d[0]', 'p_d[1]', 'v_d[0]', 'v_d[1]', 'a_d[0]', 'a_d[1]'], 0.01)

    Notes
    -----
    Equations: eqs. 3-6 to 3-12 per segment; eq. 3-13 for the thesis-1d preset.
    """
    return io_block(trajectory_kernel(traj), name=name, dt=None)
