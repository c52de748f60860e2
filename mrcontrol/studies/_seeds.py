"""Noise seeds as the studies take them: a count or a list, checked once (private)."""

from numbers import Integral

import numpy as np

from ..errors import ParameterError

__all__ = []


def _span(start):
    return "0 … N-1" if start == 0 else f"{start} … {start - 1} + N"


def seed_list(seeds, name="seeds", start=0, counts_only=False):
    """The seeds of a study: a count N means ``start … start + N - 1``, a list its distinct seeds >= 0.

    Parameters
    ----------
    seeds : int or sequence of int
        A count N >= 1, or (unless ``counts_only``) a non-empty list, tuple, range or array of distinct
        integer seeds >= 0.
    name : str
        The option name the error messages use (the command line passes its flag).
    start : int
        The first seed of a count.
    counts_only : bool
        Accept a count only.

    Returns
    -------
    range or list of int
        A ``range`` for a count (never materialised), else the list.

    Raises
    ------
    ParameterError
        For a count below 1, a non-integer, negative or repeated seed, or an empty list.

    Examples
    --------
    >>> seed_list(3), seed_list(2, start=1000), seed_list([5, 2])
    (range(0, 3), range(1000, 1002), [5, 2])
    """
    if isinstance(seeds, Integral) and not isinstance(seeds, bool):
        if seeds < 1:
            raise ParameterError(f"{name} = {seeds!r}: must be >= 1 (a count N means seeds {_span(start)})")
        out = range(start, start + int(seeds))
    elif counts_only:
        raise ParameterError(f"{name} = {seeds!r}: must be an integer count N >= 1 (seeds {_span(start)})")
    else:
        out = _listed(seeds, name, start)
    return out


def _listed(seeds, name, start):
    if isinstance(seeds, np.ndarray):
        seeds = seeds.tolist()
    if not isinstance(seeds, (list, tuple, range)):
        raise ParameterError(f"{name} = {seeds!r}: must be a count N >= 1 (seeds {_span(start)}) or a "
                             "non-empty list of integer seeds >= 0, each once")
    if not seeds:
        raise ParameterError(f"{name} = {seeds!r}: must be a non-empty list of seeds (or a count N >= 1)")
    if isinstance(seeds, range):
        return seeds if seeds.start >= 0 and seeds.step > 0 else _listed(list(seeds), name, start)
    for i, s in enumerate(seeds):
        if isinstance(s, bool) or not isinstance(s, Integral) or s < 0:
            raise ParameterError(f"{name}[{i}] = {s!r}: must be an integer >= 0")
    seen = set()
    for s in seeds:
        if s in seen:
            raise ParameterError(f"{name} = {list(seeds)!r}: seed {s!r} appears more than once; give each seed once")
        seen.add(s)
    return [int(s) for s in seeds]
