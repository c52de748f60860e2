"""How the batched runner reads signals through a diagram's maps, and the loop outputs it records.

:func:`signal_gather` says how to read the rows of a map (a slice, an index array with gains, or a
fixed-order sum), :func:`signal_reader` reads them, and :class:`Records` keeps the recorded loop outputs
of a run of :mod:`mrcontrol.engine`, one sample at a time.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from .scheduling import FixedSum, output_owners

if TYPE_CHECKING:
    from typing import TypeAlias

    from numpy.typing import ArrayLike

    #: What :func:`signal_gather` returns.
    _Gather: TypeAlias = "slice | np.ndarray | tuple[np.ndarray, np.ndarray] | None"

__all__ = ["signal_gather", "signal_reader", "Records"]


def signal_gather(rows: np.ndarray) -> _Gather:
    """How to read signals through ``rows`` of a map.

    Parameters
    ----------
    rows : ndarray, shape (n_rows, n_columns)
        Rows of a connection or output map (destinations × sources).

    Returns
    -------
    slice, ndarray, (ndarray, ndarray) or None
        A slice of consecutive sources, an index array, (sources, gains of shape (n_rows, 1)), or None
        (each row's fixed-order sum over its sources, :class:`~mrcontrol.scheduling.FixedSum`) when a
        row sums several sources or has none.
    """
    if not rows.size or not np.all(np.count_nonzero(rows, axis=1) == 1):
        return None
    src = np.argmax(rows != 0, axis=1)
    gain = rows[np.arange(len(src)), src]
    if np.all(gain == 1.0):
        if np.array_equal(src, np.arange(src[0], src[0] + len(src))):
            return slice(int(src[0]), int(src[0]) + len(src))
        return src
    return (src, gain[:, None])


def signal_reader(gather: _Gather, matrix: np.ndarray,
                  order: ArrayLike | None = None) -> Callable[..., np.ndarray]:
    """A function ``Z -> rows`` reading signals as :func:`signal_gather` says (a view for a slice).

    A sum adds its sources in ``order`` (:class:`~mrcontrol.scheduling.FixedSum`: not a matrix product,
    whose last bits follow the batch's width), as :class:`~mrcontrol.scheduling.OrderedLoop` does.

    Parameters
    ----------
    gather : slice, ndarray, tuple or None
        What :func:`signal_gather` returned for ``matrix``.
    matrix : ndarray, shape (n_rows, n_columns)
        The rows of the map.
    order : ndarray of int, optional
        Each column's rank in the summing order (:class:`~mrcontrol.scheduling.FixedSum`).
    """
    if not matrix.shape[0]:                  # a source: no inputs
        return lambda Z, empty=np.zeros((0, 1)): empty
    if gather is None:
        return FixedSum(matrix, order)
    if isinstance(gather, tuple):
        src, gain = gather
        return lambda Z: Z[src] * gain
    return lambda Z: Z[gather]


def _zeros(n, B):
    # a reader of inputs no loop output reads: zeros (never read by the output map's sums)
    zeros = np.zeros((n, B))
    zeros.setflags(write=False)
    return lambda Z: zeros


def _as_slice(idx):
    # consecutive indices as a slice (a view when indexing), else the index array
    idx = np.asarray(idx, dtype=int)
    if idx.size and np.array_equal(idx, np.arange(idx[0], idx[0] + idx.size)):
        return slice(int(idx[0]), int(idx[0]) + idx.size)
    return idx if idx.size else slice(0, 0)


class Records:
    """The recorded loop outputs, one sample at a time, kept time-major: each sample is a contiguous
    row of the signal's array (n_t, rows, B), and :meth:`take` hands the array out time-last, as the
    (rows, B, n_t) view of it (writing a sample straight into time-last order would touch a cache line
    per member and row; moving the samples there afterwards costs a second pass over memory). Rows of a
    source every member shares (no inputs, no states, the same parameter values: the desired path,
    say) are kept once, in an array (n_t, rows), and handed out as a read-only broadcast view.
    ``groups`` are the row counts of the recorded signals (in order); ``take(g)`` gives signal g."""

    def __init__(self, plan_: Any, sel: Sequence[int], shared: Sequence[bool] | np.ndarray, B: int, n_t: int,
                 groups: Sequence[int]) -> None:
        """Arrays for the recorded rows.

        Parameters
        ----------
        plan_ : mrcontrol.engine.Plan
            The plan as the runner lays its signals out.
        sel : list of int
            The loop outputs recorded (rows of the output map), in order.
        shared : list of bool
            Whether each block of the plan is a source every member shares.
        B : int
            Members.
        n_t : int
            Samples.
        groups : list of int
            The row counts of the recorded signals, in the order of ``sel``.
        """
        omap, n_out = plan_.output_map[sel], plan_.n_outputs
        self.B, self.n_t = B, n_t
        self.matrix = None if not np.any(omap[:, n_out:]) else omap
        src = None
        if self.matrix is None:
            g = signal_gather(omap[:, :n_out])
            src = (np.arange(n_out)[g] if g is not None and not isinstance(g, tuple) else None)
        if src is None:                        # gains, sums or probes: every row in full, summed in order
            cols = np.arange(n_out) if plan_.columns is None else np.asarray(plan_.columns)
            order = np.concatenate([cols, n_out + np.arange(omap.shape[1] - n_out)])
            self.matrix = FixedSum(omap, order)
            src, shared = np.arange(len(sel)), np.zeros(len(sel), dtype=bool)
            by_input = sorted(plan_.blocks, key=lambda rec: rec.inp.start)     # the input list's order
            probed = np.any(omap[:, n_out:] != 0, axis=0)                   # the inputs an output reads
            self.inputs = [signal_reader(rec.gather, plan_.connect_map[rec.inp], plan_.columns)
                           if probed[rec.inp].any() else _zeros(rec.inp.stop - rec.inp.start, B)
                           for rec in by_input if rec.inp.stop > rec.inp.start]    # a source adds no rows
        else:
            owner = output_owners([rec.out for rec in plan_.blocks], n_out)
            shared = np.array([shared[owner[r]] for r in src], dtype=bool)
            self.matrix = None
        self.shared = shared
        self.one = _as_slice(src[shared])
        # each group's rows (a signal's axes) in an array of their own, as one would keep each signal:
        # arrays of a few tens of MB come back warm from the allocator, one of a hundred MB does not
        edges = np.concatenate([[0], np.cumsum(groups)]).astype(int)
        self.groups = [(a, b, _as_slice(src[a:b][~shared[a:b]])) for a, b in zip(edges[:-1], edges[1:])]
        self.out = [np.empty((n_t, int(np.count_nonzero(~shared[a:b])), B)) for a, b, _ in self.groups]
        self.once = np.empty((n_t, int(np.count_nonzero(shared))))
        self.writes = [(out, rows) for out, (_, _, rows) in zip(self.out, self.groups) if out.shape[1]]
        # the rows of every loop output (recorded or not), and each member's samples before the first
        # non-finite one: one sum a step finds that there is one (a sum that overflows only looks closer)
        self.watch = _as_slice(np.nonzero(np.any(plan_.output_map[:, :n_out] != 0, axis=0))[0])
        self.finite = np.full(B, n_t)

    def record(self, k: int, Y: np.ndarray) -> None:
        """Keep sample ``k`` of the signal array ``Y`` (n_outputs, B), and note members turned non-finite."""
        if not np.isfinite(np.add.reduce(Y[self.watch], axis=None)):
            bad = ~np.all(np.isfinite(Y[self.watch]), axis=0) & (self.finite > k)
            self.finite[bad] = k
        if self.matrix is not None:
            Y = self.matrix(np.concatenate([Y] + [read(Y) for read in self.inputs]))
        for out, rows in self.writes:
            out[k] = Y[rows]
        if self.once.shape[1]:
            self.once[k] = Y[self.one, 0]

    def take(self, g: int) -> np.ndarray:
        """Group g's rows, (rows, B, n_t)."""
        a, b, _ = self.groups[g]
        shared = self.shared[a:b]
        if not shared.any():
            return self.out[g].transpose(1, 2, 0)
        once = np.cumsum(self.shared) - 1
        if shared.all():
            view = self.once[:, once[a]:once[b - 1] + 1].T[:, None, :]
            return np.broadcast_to(view, (b - a, self.B, self.n_t))
        rows, var = [], iter(self.out[g].transpose(1, 2, 0))
        for r in range(a, b):
            rows.append(np.broadcast_to(self.once[:, once[r]], (self.B, self.n_t)) if self.shared[r] else next(var))
        return np.stack(rows)

