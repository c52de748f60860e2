"""Run metrics from the true position and the saturated command (pure numpy, batch-aware).

The error is ``e = p_d - p`` from the **true** position ``plant.p`` (never the measurement): signed in
1-D, the Euclidean norm in 2-D and 3-D (eq. 3-19 with its sign fixed, errata 14).
"""

import numpy as np

__all__ = ["WALL_LIMIT", "DIVERGENCE_LIMIT", "METRIC_KEYS", "tracking_error", "compute_metrics"]

#: |e| at or above this (m) touches the wall: 1 mm vessel radius - 0.3 mm bead radius (§3.1.5).
WALL_LIMIT = 0.7e-3
#: |e| above this (m), or a non-finite state, marks a run as diverged.
DIVERGENCE_LIMIT = 10e-3

METRIC_KEYS = (
    "error_min_mm", "error_max_mm", "transient_peak_mm", "hold_min_mm", "hold_max_mm",
    "peak_abs_error_mm", "max_abs_u", "rms_u", "u_total_variation", "saturated_fraction",
    "min_wall_clearance_mm", "wall_contact", "diverged",
)


def tracking_error(p_d, p):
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


def compute_metrics(t, p_d, p, u_sat, bounds, u_max=None, norm_limit=False, clearance=None):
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
        Wall clearance (m) from :func:`mrcontrol.vessel.wall_clearance`. Default ``0.7 mm - |e|``, the
        thesis's rule (§3.1.5).

    Returns
    -------
    dict
        Keys :data:`METRIC_KEYS`. Errors in mm; ``max_abs_u`` and ``rms_u`` in T/m;
        ``u_total_variation`` = Σ|Δu*| in T/m (the chattering measure, summed over axes);
        ``saturated_fraction`` the fraction of samples at the limit (any axis, or the norm);
        ``min_wall_clearance_mm`` and ``wall_contact`` (clearance at or below 0). For a single run the
        values are Python floats and bools (NaN where a window is empty); for a batch, arrays.
    """
    t = np.asarray(t, dtype=float)
    p = np.asarray(p, dtype=float)
    u_sat = np.asarray(u_sat, dtype=float)
    e = tracking_error(p_d, p) * 1e3                       # mm, (*batch, n_t)
    finite = np.all(np.isfinite(p), axis=(0, -1)) & np.all(np.isfinite(u_sat), axis=(0, -1))
    with np.errstate(invalid="ignore"):
        abs_e = np.abs(e)
        bounds = np.asarray(bounds, dtype=float)
        tol = 1e-9
        first = (t <= bounds[1] + tol) if bounds.size > 1 else np.ones_like(t, bool)
        hold = ((t >= bounds[1] - tol) & (t <= bounds[2] + tol)) if bounds.size > 2 else np.zeros_like(t, bool)
        umag = np.abs(u_sat)
        if u_max is None:
            sat = np.zeros(umag.shape[1:], bool)
        else:
            lim = np.asarray(u_max, dtype=float)[..., None]
            if norm_limit:
                sat = np.sqrt(np.sum(u_sat * u_sat, axis=0)) >= lim * (1 - 1e-12)
            else:
                sat = np.any(umag >= lim * (1 - 1e-12), axis=0)
        peak = np.max(abs_e, axis=-1)
        if clearance is None:
            min_clear_mm = WALL_LIMIT * 1e3 - peak
        else:
            min_clear_mm = np.min(np.asarray(clearance, dtype=float), axis=-1) * 1e3
        out = {
            "error_min_mm": np.min(e, axis=-1),
            "error_max_mm": np.max(e, axis=-1),
            "transient_peak_mm": _window_extreme(np.max, abs_e, first),
            "hold_min_mm": _window_extreme(np.min, e, hold),
            "hold_max_mm": _window_extreme(np.max, e, hold),
            "peak_abs_error_mm": peak,
            "max_abs_u": np.max(umag, axis=(0, -1)),
            "rms_u": np.sqrt(np.mean(np.sum(u_sat * u_sat, axis=0), axis=-1)),
            "u_total_variation": np.sum(np.abs(np.diff(u_sat, axis=-1)), axis=(0, -1)),
            "saturated_fraction": np.mean(sat, axis=-1),
            "min_wall_clearance_mm": min_clear_mm,
            "wall_contact": ~(min_clear_mm > 0),
            "diverged": ~finite | ~(peak <= DIVERGENCE_LIMIT * 1e3),
        }
    if np.ndim(out["peak_abs_error_mm"]) == 0:
        return {k: (bool(v) if v.dtype == bool else float(v)) for k, v in
                ((k, np.asarray(v)) for k, v in out.items())}
    return out
