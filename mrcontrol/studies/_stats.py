"""Percentile summaries over noise seeds, shared by the studies (private).

Every study that summarises a metric over seeds (``compare-filters``, ``reproduce``, ``tune``) reads its
percentiles here: numpy's default linear percentiles, NaNs ignored.
"""

import numpy as np

__all__ = []


def percentiles(values, qs=(5, 50, 95), empty=float("nan")):
    """The percentiles ``qs`` of ``values`` (NaNs ignored), as a tuple of floats.

    Parameters
    ----------
    values : array_like
        One value per seed.
    qs : sequence of float
        Percentiles, 0 to 100.
    empty : float
        What every percentile is when no value is finite.

    Returns
    -------
    tuple of float

    Examples
    --------
    >>> percentiles([1.0, 2.0, float("nan"), 3.0], (0, 50, 100))
    (1.0, 2.0, 3.0)
    >>> percentiles([float("nan")], (50,), empty=float("inf"))
    (inf,)
    """
    v = np.asarray(values, dtype=float)
    if not np.isfinite(v).any():
        return tuple(float(empty) for _ in qs)
    return tuple(float(x) for x in np.nanpercentile(v, list(qs)))


def summary(values):
    """Median and 5-95 % range of ``values`` over seeds: ``{"median", "p5", "p95"}`` (NaN when none is finite).

    Parameters
    ----------
    values : array_like
        One value per seed (booleans count as 0 and 1).

    Returns
    -------
    dict

    Examples
    --------
    >>> summary([0.0, 1.0, 2.0, 3.0, 4.0])
    {'median': 2.0, 'p5': 0.2, 'p95': 3.8}
    """
    p5, med, p95 = percentiles(values)
    return {"median": med, "p5": p5, "p95": p95}
