"""Run metrics from the true position and the saturated command (pure numpy, batch-aware).

The error is ``e = p_d - p`` from the **true** position ``plant.p`` (never the measurement): signed in
1-D, the Euclidean norm in 2-D and 3-D (eq. 3-19 with its sign fixed, reading 14).
"""

from __future__ import annotations

import math
import warnings
from typing import TYPE_CHECKING, Any

import numpy as np

from ._validate import real_array
from .blocks.physics import Bead
from .errors import ParameterError
from .vessel import Vessel

if TYPE_CHECKING:
    from numpy.typing import ArrayLike

__all__ = ["WALL_LIMIT", "DIVERGENCE_LIMIT", "METRIC_KEYS", "METRIC_LABELS", "metric_name", "tracking_error",
           "finite_prefix", "compute_metrics"]

#: |e| at or above this (m) touches the wall in the default geometry: R - r, the 1 mm vessel radius less
#: the 0.3 mm bead radius (§3.1.5); a scenario's own is :attr:`mrcontrol.scenario.Scenario.wall_room`.
WALL_LIMIT = round(Vessel().radius - Bead().radius, 12)      # to the picometre: 1e-3 - 3e-4 is 7.000…01e-4
#: |e| above this (m), or a non-finite state, marks a run as diverged.
DIVERGENCE_LIMIT = 10e-3

METRIC_KEYS = (
    "error_min_mm", "error_max_mm", "transient_peak_mm", "hold_min_mm", "hold_max_mm",
    "peak_abs_error_mm", "max_abs_u", "rms_u", "u_total_variation", "saturated_fraction",
    "min_wall_clearance_mm", "wall_contact", "diverged",
)

#: What each metric is, as a reader says it, with its unit (a fraction or a flag has none): the label of
#: every picture's axis or colour bar that shows it.
METRIC_LABELS = {
    "error_min_mm": "min e (mm)", "error_max_mm": "max e (mm)", "transient_peak_mm": "transient peak |e| (mm)",
    "hold_min_mm": "hold min e (mm)", "hold_max_mm": "hold max e (mm)", "peak_abs_error_mm": "peak |e| (mm)",
    "max_abs_u": "max |u| (T/m)", "rms_u": "rms u (T/m)", "u_total_variation": "total variation Σ|Δu| (T/m)",
    "saturated_fraction": "fraction of samples saturated", "min_wall_clearance_mm": "min wall clearance (mm)",
    "wall_contact": "wall contact (0 no, 1 yes)", "diverged": "diverged (0 no, 1 yes)"}


def metric_name(metric: str) -> str:
    """A metric's label without its unit, as a title says it.

    Parameters
    ----------
    metric : str
        A key of :data:`METRIC_LABELS`.

    Returns
    -------
    str

    Examples
    --------
    >>> metric_name("peak_abs_error_mm"), metric_name("saturated_fraction")
    ('peak |e|', 'fraction of samples saturated')
    """
    label = METRIC_LABELS[metric]
    return label.rsplit(" (", 1)[0] if label.endswith(")") else label


def tracking_error(p_d: ArrayLike, p: ArrayLike) -> np.ndarray:
    """Tracking error, m: signed ``p_d - p`` for one axis, Euclidean norm for more.

    Parameters
    ----------
    p_d, p : array_like, shape (n_axes, *batch, n_t)

    Returns
    -------
    ndarray, shape (*batch, n_t)
    """
    diff = np.asarray(p_d, dtype=float) - np.asarray(p, dtype=float)
    if diff.shape[0] == 1:
        return diff[0]
    return np.sqrt(np.sum(diff * diff, axis=0))


def _window_extreme(fn, e, mask):
    if not mask.any():
        return np.full(e.shape[:-1], np.nan)
    return fn(e[..., mask], axis=-1)


def finite_prefix(p: ArrayLike, u_sat: ArrayLike) -> np.ndarray:
    """Mask of the samples before the first non-finite position or command, shape ``p.shape[1:]``.

    A run that blows up is scored on this finite part; past it nothing is counted.

    Parameters
    ----------
    p : array_like, shape (n_axes, *batch, n_t)
        Positions, m.
    u_sat : array_like, shape (n_axes, *batch, n_t)
        Saturated commands, T/m.

    Examples
    --------
    >>> finite_prefix([[0.0, 1.0, float("nan"), 2.0]], [[0.0, 0.0, 0.0, 0.0]]).tolist()
    [True, True, False, False]
    """
    ok = np.all(np.isfinite(p), axis=0) & np.all(np.isfinite(np.asarray(u_sat, dtype=float)), axis=0)
    return np.cumprod(ok, axis=-1, dtype=bool)


def _windows(t, bounds):
    # The transient (first segment) and hold (second segment) masks over the sample times. Without a
    # first segment the transient is the whole run; without a second the hold is empty (lo > hi).
    bounds = np.asarray(bounds, dtype=float)
    tol = 1e-9
    lo = bounds[1] if bounds.size > 1 else np.inf
    hi = bounds[2] if bounds.size > 2 else -np.inf
    return t <= lo + tol, (t >= lo - tol) & (t <= hi + tol)


def _saturated(u_sat, u_max, norm_limit):
    # Samples at the limit (any axis, or the norm), shape u_sat.shape[1:]. No limit (None, for the run
    # or a member) reads as NaN, which no sample reaches.
    lim = np.asarray(u_max, dtype=float)[..., None]
    if norm_limit:
        return np.sqrt(np.sum(u_sat * u_sat, axis=0)) >= lim * (1 - 1e-12)
    return np.any(np.abs(u_sat) >= lim * (1 - 1e-12), axis=0)


def _member_sums(x, counts):
    """Each member's sum of its first ``counts`` samples over every axis of ``x``, shape (k, *batch, n).

    A sum's last bits depend on the order of its terms, and numpy's order depends on the array's layout
    and length (pairwise summation over a contiguous axis, a running sum over a strided one). So each
    member's terms are copied out contiguously, row by row, and summed as one 1-D array: the same call
    on the same values for a run alone and for a member of any batch, beside any others.

    Returns
    -------
    ndarray, shape batch
    """
    k, n = x.shape[0], x.shape[-1]
    members = np.moveaxis(x.reshape(k, math.prod(x.shape[1:-1]), n), 1, 0)     # (B, k, n), a view
    sums = [np.add.reduce(np.ascontiguousarray(m[:, :c]).ravel())
            for m, c in zip(members, np.reshape(counts, -1).tolist())]
    return np.array(sums, dtype=float).reshape(x.shape[1:-1])


def _samples(name, value):
    """A rectangular array of real numbers as floats. NaN and inf are data here (a run that blew up),
    and so is None, read as NaN: a run read back from JSON, or a member's u_max meaning no limit."""
    try:
        a = np.asarray(value)
    except (ValueError, TypeError, OverflowError):          # a ragged list
        a = np.asarray([object()])
    if a.dtype.kind == "O":
        flat = [math.nan if v is None else v for v in a.ravel()]
        if flat and not any(isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, float, np.integer,
                                                                                np.floating)) for v in flat):
            with np.errstate(over="ignore"):
                return np.array(flat, dtype=float).reshape(a.shape)
    elif a.dtype.kind in "iuf":
        with np.errstate(over="ignore"):
            return a.astype(float, copy=False)
    raise ParameterError(f"compute_metrics: {name} = {_short(value)}: must be a number or a rectangular array "
                         "of real numbers (None read as NaN)")


def _short(value):
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _checked(t, p_d, p, u_sat, bounds, u_max, clearance):
    """The arguments of :func:`compute_metrics` as float arrays, their shapes checked against ``p``'s."""
    t = real_array("compute_metrics: t", t)
    p = _samples("p", p)
    if t.ndim != 1 or not t.size:
        raise ParameterError(f"compute_metrics: t of shape {t.shape}: must be a non-empty 1-D array of times")
    if not (p.ndim >= 2 and 1 <= p.shape[0] <= 3 and p.shape[-1] == t.size):
        raise ParameterError(f"compute_metrics: p of shape {p.shape}: must be (n_axes, *batch, n_t) with 1 to 3 "
                             f"axes and n_t = {t.size} samples, as t")
    out = [t]
    for name, value, shape in (("p_d", p_d, p.shape), ("p", p, p.shape), ("u_sat", u_sat, p.shape),
                               ("u_max", u_max, p.shape[1:-1]), ("clearance", clearance, p.shape[1:])):
        a = None if value is None else _samples(name, value)
        if a is not None and _broadcast(a.shape, shape) != shape:
            raise ParameterError(f"compute_metrics: {name} of shape {a.shape}: must broadcast to {shape}")
        out.append(a)
    bounds = real_array("compute_metrics: bounds", bounds, allow_inf=True)
    if bounds.ndim != 1:
        raise ParameterError(f"compute_metrics: bounds of shape {bounds.shape}: must be a 1-D array of times")
    return out[0], out[1], out[2], out[3], bounds, out[4], out[5]


def _broadcast(a, b):
    try:
        return np.broadcast_shapes(a, b)
    except ValueError:
        return None


def compute_metrics(t: ArrayLike, p_d: ArrayLike, p: ArrayLike, u_sat: ArrayLike, bounds: ArrayLike,
                    u_max: ArrayLike | None = None, norm_limit: bool = False,
                    clearance: ArrayLike | None = None) -> dict[str, Any]:
    """The ``metrics.json`` values of one run, or of a batch of runs.

    Parameters
    ----------
    t : array_like, shape (n_t,)
        Sample times, s.
    p_d, p : array_like, shape (n_axes, *batch, n_t)
        Desired and true positions, m.
    u_sat : array_like, shape (n_axes, *batch, n_t)
        Saturated command, T/m.
    bounds : array_like
        Trajectory segment boundaries (s): the transient is the first segment, the hold the second.
    u_max : float, array_like of shape batch, or None
        Actuator limit (T/m) for ``saturated_fraction``; None means no limit.
    norm_limit : bool
        The limit applies to the command vector's norm (``actuator.limit = "norm"``), not per axis.
    clearance : array_like, shape (*batch, n_t), optional
        Wall clearance (m) from :func:`mrcontrol.vessel.wall_clearance`. Default ``WALL_LIMIT - |e|``
        (0.7 mm - |e|), the thesis's rule (§3.1.5).

    Returns
    -------
    dict
        Keys :data:`METRIC_KEYS`. Errors in mm; ``max_abs_u`` and ``rms_u`` in T/m;
        ``u_total_variation`` = Σ|Δu*| in T/m (the chattering measure, summed over axes);
        ``saturated_fraction`` the fraction of samples at the limit (any axis, or the norm);
        ``min_wall_clearance_mm`` and ``wall_contact`` (clearance at or below 0). For a single run the
        values are Python floats and bools (NaN where a window is empty); for a batch, arrays. A run
        whose position or command turns non-finite is scored over the samples before that
        (:func:`finite_prefix`) and marked ``diverged``.
    """
    t, p_d, p, u_sat, bounds, u_max, clearance = _checked(t, p_d, p, u_sat, bounds, u_max, clearance)
    valid = finite_prefix(p, u_sat)                        # (*batch, n_t)
    u_sat = np.where(valid, np.asarray(u_sat, dtype=float), np.nan)
    e = np.where(valid, tracking_error(p_d, p) * 1e3, np.nan)       # mm, (*batch, n_t)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # an all-NaN window is NaN, as documented
        abs_e = np.abs(e)
        first, hold = _windows(t, bounds)
        peak = np.nanmax(abs_e, axis=-1)
        if clearance is None:
            min_clear_mm = WALL_LIMIT * 1e3 - peak
        else:
            min_clear_mm = np.nanmin(np.where(valid, np.asarray(clearance, dtype=float), np.nan), axis=-1) * 1e3
        sat = _saturated(u_sat, u_max, norm_limit) & valid
        n_valid = np.sum(valid, axis=-1)
        out = {
            "error_min_mm": np.nanmin(e, axis=-1),
            "error_max_mm": np.nanmax(e, axis=-1),
            "transient_peak_mm": _window_extreme(np.nanmax, abs_e, first),
            "hold_min_mm": _window_extreme(np.nanmin, e, hold),
            "hold_max_mm": _window_extreme(np.nanmax, e, hold),
            "peak_abs_error_mm": peak,
            "max_abs_u": np.nanmax(np.abs(u_sat), axis=(0, -1)),
            "rms_u": np.sqrt(_member_sums(np.sum(u_sat * u_sat, axis=0)[None], n_valid) / n_valid),
            "u_total_variation": _member_sums(np.abs(np.diff(u_sat)), np.maximum(n_valid - 1, 0)),
            "saturated_fraction": np.sum(sat, axis=-1) / np.maximum(np.sum(valid, axis=-1), 1),
            "min_wall_clearance_mm": min_clear_mm,
            "wall_contact": ~(min_clear_mm > 0) | ~valid[..., -1],   # a blow-up cannot claim to stay clear
            "diverged": ~valid[..., -1] | ~(peak <= DIVERGENCE_LIMIT * 1e3),
        }
    if np.ndim(out["peak_abs_error_mm"]) == 0:
        return {k: (bool(v) if v.dtype == bool else float(v)) for k, v in
                ((k, np.asarray(v)) for k, v in out.items())}
    return out
