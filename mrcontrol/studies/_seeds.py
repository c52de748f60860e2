"""Noise seeds as the studies take them: a count or a list, checked once; the batches they run in
(private)."""

from __future__ import annotations

from collections.abc import Iterable, Sequence, Sized
from numbers import Integral
from typing import TYPE_CHECKING, Any, TypeVar

import numpy as np

from ..errors import ParameterError
from ..limits import MAX_BATCH_BYTES, MAX_SEED, MAX_SEEDS

if TYPE_CHECKING:
    from ..scenario import Scenario

_T = TypeVar("_T")

__all__ = ["BYTES_PER_SAMPLE", "seed_span", "seed_list", "batch_members", "in_batches"]


#: Peak bytes of one batch per axis, member and sample: the recorded signals p, p_d, u_sat, the noise
#: table and the metrics' temporaries (``tracemalloc`` measures about 10.5 float64 in ``simulate_batch``).
BYTES_PER_SAMPLE = 11 * 8


def seed_span(seeds: Iterable[int]) -> str:
    """Seeds as a reader reads them: ``0–49`` for a run of consecutive seeds, ``7`` for one, else the list.

    Parameters
    ----------
    seeds : sequence of int
        The seeds, in order (at least one).

    Returns
    -------
    str

    Examples
    --------
    >>> seed_span(range(1000, 2000)), seed_span([7]), seed_span([1, 5, 9])
    ('1000–1999', '7', '[1, 5, 9]')
    """
    seeds = [int(s) for s in seeds]
    if len(seeds) > 1 and seeds == list(range(seeds[0], seeds[0] + len(seeds))):
        return f"{seeds[0]}–{seeds[-1]}"
    return str(seeds[0]) if len(seeds) == 1 else str(seeds)


def _span(start):
    return "0 … N-1" if start == 0 else f"{start} … {start - 1} + N"


def seed_list(seeds: Any, name: str = "seeds", start: int = 0, counts_only: bool = False,
              most: int | None = MAX_SEEDS) -> range | list[int]:
    """The seeds of a study: a count N means ``start … start + N - 1``, a list its distinct seeds >= 0.

    Parameters
    ----------
    seeds : int or sequence of int
        A count N from 1 to ``most``, or (unless ``counts_only``) a non-empty list, tuple, range or array
        of at most ``most`` distinct integer seeds from 0 to :data:`~mrcontrol.limits.MAX_SEED`.
    name : str
        The option name the error messages use (the command line passes its flag).
    start : int
        The first seed of a count.
    counts_only : bool
        Accept a count only.
    most : int or None
        The most seeds (default :data:`~mrcontrol.limits.MAX_SEEDS`); None: no bound here (a sweep
        bounds its members instead).

    Returns
    -------
    range or list of int
        A ``range`` for a count (never materialised), else the list.

    Raises
    ------
    ParameterError
        For a count below 1 or above ``most``, a non-integer, negative, too large or repeated seed, or an
        empty or too long list; before any seed is made.

    Examples
    --------
    >>> seed_list(3), seed_list(2, start=1000), seed_list([5, 2])
    (range(0, 3), range(1000, 1002), [5, 2])
    """
    if isinstance(seeds, Integral) and not isinstance(seeds, bool):
        if int(seeds) < 1:
            raise ParameterError(f"{name} = {seeds!r}: must be >= 1 (a count N means seeds {_span(start)})")
        if most is not None and int(seeds) > most:
            raise ParameterError(f"{name} = {seeds!r}: must be 1 to {most} seeds{_which(most, '; ')}a count N "
                                 f"means seeds {_span(start)})")
        if start + int(seeds) - 1 > MAX_SEED:
            raise ParameterError(f"{name} = {seeds!r}: seeds {_span(start)} pass the largest seed {MAX_SEED} "
                                 "(mrcontrol.limits.MAX_SEED)")
        out = range(start, start + int(seeds))
    elif counts_only:
        raise ParameterError(f"{name} = {seeds!r}: must be an integer count N >= 1 (seeds {_span(start)})")
    else:
        _check_length(seeds, name, most)
        out = _listed(seeds, name, start)
    return out


def _check_length(seeds, name, most):
    """Refuse a list of more than ``most`` seeds before reading it (``len`` of a range or array is free)."""
    if most is not None and isinstance(seeds, Sized) and not isinstance(seeds, (str, bytes)) and len(seeds) > most:
        raise ParameterError(f"{name}: {len(seeds)} seeds listed; at most {most}{_which(most, ')')}")


def _which(most, end):
    """`` (mrcontrol.limits.MAX_SEEDS`` and ``end`` when ``most`` is that limit, else `` (`` or nothing."""
    if most == MAX_SEEDS:
        return f" (mrcontrol.limits.MAX_SEEDS{end}"
    return " (" if end != ")" else ""


def _listed(seeds, name, start):
    if isinstance(seeds, np.ndarray):
        seeds = seeds.tolist()
    if not isinstance(seeds, (list, tuple, range)):
        raise ParameterError(f"{name} = {seeds!r}: must be a count N >= 1 (seeds {_span(start)}) or a "
                             "non-empty list of integer seeds >= 0, each once")
    if not seeds:
        raise ParameterError(f"{name} = {seeds!r}: must be a non-empty list of seeds (or a count N >= 1)")
    if isinstance(seeds, range):
        if seeds.start >= 0 and seeds.step > 0 and seeds[-1] <= MAX_SEED:
            return seeds
        return _listed(list(seeds), name, start)
    for i, s in enumerate(seeds):
        if isinstance(s, bool) or not isinstance(s, Integral) or not 0 <= s <= MAX_SEED:
            raise ParameterError(f"{name}[{i}] = {s!r}: must be an integer >= 0 and <= {MAX_SEED} "
                                 "(mrcontrol.limits.MAX_SEED)")
    seen = set()
    for s in seeds:
        if s in seen:
            raise ParameterError(f"{name} = {list(seeds)!r}: seed {s!r} appears more than once; give each seed once")
        seen.add(s)
    return [int(s) for s in seeds]


def batch_members(scenario: Scenario, signals: int = 0) -> int:
    """The most members like ``scenario`` one batched run may hold within :data:`~mrcontrol.limits.MAX_BATCH_BYTES`.

    The estimate is :mod:`~mrcontrol.studies.sweep`'s: its bytes per axis, member and sample, plus 8 bytes
    per further recorded signal. At least 1: one run of :data:`~mrcontrol.limits.MAX_STEPS` periods on
    three axes fits (about 0.3 GB).

    Parameters
    ----------
    scenario : Scenario
        A member of the batch (its axes and periods count).
    signals : int
        Recorded signals beyond those of :func:`mrcontrol.simulate_batch`'s default.

    Returns
    -------
    int

    Examples
    --------
    >>> from mrcontrol import Scenario
    >>> batch_members(Scenario())            # 5 s at 2 ms on one axis
    19514
    """
    per_member = (BYTES_PER_SAMPLE + 8 * signals) * len(scenario.axes) * (scenario.simulation.n_steps + 1)
    return max(1, MAX_BATCH_BYTES // per_member)


def in_batches(members: Sequence[_T], size: int) -> list[Sequence[_T]]:
    """``members`` in consecutive slices of at most ``size``: the batches of one study's run.

    Parameters
    ----------
    members : sequence
        The members (scenarios, seeds, ...).
    size : int
        The most members per batch (>= 1).

    Returns
    -------
    list of sequence

    Examples
    --------
    >>> in_batches([1, 2, 3, 4, 5], 2)
    [[1, 2], [3, 4], [5]]
    """
    return [members[i:i + size] for i in range(0, len(members), size)]
