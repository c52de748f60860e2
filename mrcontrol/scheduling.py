"""The order in which a diagram's blocks compute their outputs, and a loop that uses it in python-control.

python-control finds the signals of an ``InterconnectedSystem`` at each call by sweeping every block
until the inputs stop changing (``_compute_static_io``): a chain of k direct-feedthrough blocks costs
k + 1 sweeps, and ``input_output_response`` asks twice per step (once for the outputs, once for the
update). Fig. 3-1 has a chain of four (``sensor → err/ctrl → sat``), so each block's output function
ran about ten times per step.

Ordered once by feedthrough (:func:`feedthrough_order`), one pass gives the same signals to the last
bit: every block then reads inputs that are already final. :class:`OrderedLoop` is python-control's
``InterconnectedSystem`` with that one pass, and it keeps the signals of the last (t, x, u) for the
update that follows the output at the same point. :func:`ordered` makes any loop one; the loops of
:func:`~mrcontrol.closed_loop.build_loop`, :func:`~mrcontrol.compose.insert_block` and
:func:`~mrcontrol.compose.replace_block` are. The batched runner (:mod:`mrcontrol.engine`) steps blocks
in the same order.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

import control
import numpy as np
from control.statesp import LinearICSystem, StateSpace

from .errors import AlgebraicLoopError, ParameterError

if TYPE_CHECKING:
    from numpy.typing import ArrayLike

__all__ = ["direct_inputs", "output_owners", "feedthrough_order", "signal_layout", "FixedSum", "OrderedLoop",
           "ordered"]


def direct_inputs(sys: control.InputOutputSystem) -> list[int]:
    """Indices of the inputs of ``sys`` that reach its outputs directly (feedthrough).

    A kernel-backed block says so itself (:meth:`~mrcontrol.blocks.Kernel.direct_inputs`); a linear
    system's are the nonzero columns of D; any other block is taken to feed every input through.

    Parameters
    ----------
    sys : control.InputOutputSystem
        A subsystem of an interconnection.

    Returns
    -------
    list of int

    Examples
    --------
    >>> import control
    >>> direct_inputs(control.ss([[-1.0]], [[1.0, 0.0]], [[1.0]], [[0.0, 2.0]]))
    [1]
    """
    if not isinstance(sys, control.InputOutputSystem):
        raise ParameterError(f"direct_inputs(sys={type(sys).__name__}): must be a control.InputOutputSystem")
    kernel = getattr(sys, "kernel", None)
    if kernel is not None:
        return list(kernel.direct_inputs())
    if isinstance(sys, StateSpace):
        return [int(i) for i in np.nonzero(np.any(np.asarray(sys.D) != 0, axis=0))[0]]
    return list(range(sys.ninputs))


def output_owners(outputs: Sequence[slice], n_outputs: int) -> np.ndarray:
    """For each row of an interconnection's output list, the index of the block it belongs to.

    Parameters
    ----------
    outputs : sequence of slice
        Per block, its rows in the output list.
    n_outputs : int
        The length of the output list.

    Returns
    -------
    ndarray of int, shape (n_outputs,)

    Examples
    --------
    >>> output_owners([slice(0, 2), slice(2, 3)], 3).tolist()
    [0, 0, 1]
    """
    owner = np.empty(n_outputs, dtype=int)
    for j, rows in enumerate(outputs):
        if not isinstance(rows, slice) or not 0 <= (rows.start or 0) <= (rows.stop or 0) <= n_outputs:
            raise ParameterError(f"output_owners: block {j}'s rows {rows!r} are not a slice within the "
                                 f"{n_outputs} outputs")
        owner[rows] = j
    return owner


def feedthrough_order(direct: Sequence[Sequence[int]], inputs: Sequence[slice], outputs: Sequence[slice],
                      connect_map: ArrayLike, names: Sequence[str]) -> list[int]:
    """Block indices in an order where each block's direct inputs come from blocks before it.

    Parameters
    ----------
    direct : sequence of sequence of int
        Per block, the indices of its direct-feedthrough inputs (its own numbering).
    inputs, outputs : sequence of slice
        Per block, its rows in the loop's input list and output list.
    connect_map : ndarray, shape (n_inputs, n_outputs)
        The interconnection's connection map.
    names : sequence of str
        Block names, for the error.

    Returns
    -------
    list of int

    Raises
    ------
    AlgebraicLoopError
        If direct-feedthrough blocks form a cycle, naming them.
    """
    connect_map = np.asarray(connect_map)
    if not len(direct) == len(inputs) == len(outputs) == len(names) or connect_map.ndim != 2 or \
            connect_map.shape[0] != sum(r.stop - r.start for r in inputs):
        raise ParameterError(f"feedthrough_order: {len(direct)} direct lists, {len(inputs)} input slices, "
                             f"{len(outputs)} output slices and {len(names)} names, and a connect_map of "
                             f"shape {connect_map.shape}: give one of each per block, the map (inputs × outputs)")
    owner = output_owners(outputs, connect_map.shape[1])
    deps = []
    for d, rows in zip(direct, inputs):
        used = connect_map[rows][list(d)]
        deps.append({int(owner[c]) for c in np.nonzero(np.any(used != 0, axis=0))[0]})
    order: list[int] = []
    done: set[int] = set()
    while len(order) < len(deps):
        ready = [j for j in range(len(deps)) if j not in done and deps[j] <= done]   # a self-loop never is
        if not ready:
            cycle = sorted(names[j] for j in range(len(deps)) if j not in done)
            raise AlgebraicLoopError(f"algebraic loop through direct-feedthrough blocks: {', '.join(cycle)}; break "
                                     "it with a block whose output does not read its input at once (a state, "
                                     "such as a unit delay)")
        order += ready
        done.update(ready)
    return order


def signal_layout(outputs: Sequence[slice], sources: Sequence[Sequence[int] | None]) -> list[int]:
    """An order of the blocks' output rows in which blocks read their inputs as one contiguous run.

    A block whose inputs are, in order, the whole outputs of some blocks (the controller reads the
    sensor's ``y``, the trajectory's ``p_d, v_d, a_d``, the saturation's ``u_sat`` and its own ``u``)
    reads them as a view of the signal array, not a copy, when those blocks sit side by side in that
    order. The blocks that read the most rows are served first; a block whose wish contradicts one
    already granted reads a copy, as before.

    Parameters
    ----------
    outputs : sequence of slice
        Per block, its rows in the output list.
    sources : sequence of (sequence of int or None)
        Per block, the output rows its inputs read, in input order (None: not a plain gather).

    Returns
    -------
    list of int
        The block indices in the order their output rows are to be laid out.

    Examples
    --------
    Block 2 reads block 1's row, then block 0's two rows:

    >>> signal_layout([slice(0, 2), slice(2, 3), slice(3, 4)], [None, None, [2, 0, 1]])
    [1, 0, 2]
    """
    if isinstance(outputs, (str, bytes)) or not hasattr(outputs, "__len__") or not hasattr(sources, "__len__") \
            or len(outputs) != len(sources) or not all(isinstance(r, slice) for r in outputs):
        raise ParameterError("signal_layout: give per block its output rows (a slice) and its sources (a list "
                             "or None), two sequences of the same length")
    start = {rows.start: j for j, rows in enumerate(outputs) if rows.stop > rows.start}
    after: dict[int, int] = {}
    before: dict[int, int] = {}
    j: int | None
    for src in sorted((s for s in sources if s is not None and len(s)), key=len, reverse=True):
        chain, i = [], 0
        while i < len(src) and src[i] in start:          # the next rows: a whole block's output, in order?
            j = start[src[i]]
            rows = range(outputs[j].start, outputs[j].stop)
            if list(src[i:i + len(rows)]) != list(rows):
                break
            chain.append(j)
            i += len(rows)
        pairs = list(zip(chain, chain[1:]))
        if i < len(src) or len(set(chain)) < len(chain) or not all(
                after.get(a, b) == b and before.get(b, a) == a for a, b in pairs) or _closes(after, pairs):
            continue
        after.update(pairs)
        before.update((b, a) for a, b in pairs)
    order = []
    for j in sorted(range(len(outputs)), key=lambda j: outputs[j].start):
        if j not in before:
            while j is not None:
                order.append(j)
                j = after.get(j)
    return order


def _closes(after, pairs):
    # whether adding the pairs a -> b to the chains makes a cycle
    nxt = {**after, **dict(pairs)}
    for a, _ in pairs:
        seen, j = set(), a
        while j in nxt:
            if j in seen:
                return True
            seen.add(j)
            j = nxt[j]
    return False


class FixedSum:
    """A map (destination rows × source columns) applied as, for each row, the sum over its nonzero
    columns in a fixed order of gain × column: plain elementwise products and sums. A column of the
    result has the same bits alone or beside any others, where a matrix product (BLAS) sums in an
    order, blocked and with fused multiply-adds, that follows the number of columns. The batched runner
    (:mod:`mrcontrol.engine`) and :class:`OrderedLoop` apply maps with it, so a batch member and its
    single run sum alike.

    Parameters
    ----------
    matrix : ndarray, shape (n_rows, n_columns)
        The map (python-control's ``connect_map``, ``output_map`` or their rows).
    order : ndarray of int, shape (n_columns,), optional
        Each column's rank in the summing order (the loop's own column index when the batched runner has
        laid its columns out otherwise); default the column index.
    """

    __slots__ = ("n", "steps", "gather", "fill", "dense")

    def __init__(self, matrix: ArrayLike, order: ArrayLike | None = None) -> None:
        """The map's terms, row by row, in the summing order.

        Parameters
        ----------
        matrix : ndarray, shape (n_rows, n_columns)
            The map.
        order : ndarray of int, shape (n_columns,), optional
            Each column's rank in the summing order; default the column index.
        """
        matrix = np.asarray(matrix, dtype=float)
        rank = np.arange(matrix.shape[1]) if order is None else np.asarray(order)
        per_row = []
        for row in matrix:
            cols = np.nonzero(row)[0]
            per_row.append(cols[np.argsort(rank[cols], kind="stable")])
        self.n, steps = matrix.shape[0], []
        for k in range(max(map(len, per_row), default=0)):      # step k: every row's k-th term
            rows = np.array([r for r, cols in enumerate(per_row) if len(cols) > k], dtype=int)
            src = np.array([per_row[r][k] for r in rows], dtype=int)
            gain = matrix[rows, src]
            gains = None if np.all(gain == 1.0) else (gain, gain[:, None])   # for (n,) and (n, B)
            steps.append((_run(rows), _run(src), gains))
        self.steps = tuple(steps)
        first = steps[0][0] if steps else None
        whole = isinstance(first, slice) and first == slice(0, self.n)   # every row has a source
        self.gather = steps[0][1] if whole and len(steps) == 1 and steps[0][2] is None else None  # a copy
        self.fill = np.empty if whole else np.zeros                # a row without a source is 0
        self.dense = None                                          # rows of K >= 2 terms each: one gather
        if len(steps) >= 2 and all(isinstance(r, slice) and r == slice(0, self.n) for r, _, _ in steps):
            src = np.concatenate([np.arange(s.start, s.stop) if isinstance(s, slice) else s for _, s, _ in steps])
            gain = np.concatenate([np.ones(self.n) if g is None else g[0] for _, _, g in steps])
            self.dense = (src, None if np.all(gain == 1.0) else (gain, gain[:, None]), len(steps))

    def __call__(self, Z: np.ndarray) -> np.ndarray:
        """The map applied to ``Z``, shape (n_columns,) or (n_columns, B): shape (n_rows,) or (n_rows, B)."""
        if self.gather is not None:
            return Z[self.gather].copy() if isinstance(self.gather, slice) else Z[self.gather]
        two = Z.ndim - 1
        if self.dense is not None:                  # the terms, k-major: each row's k-th at k n + row
            src, gains, K = self.dense
            terms, n = (Z[src] if gains is None else Z[src] * gains[two]), self.n
            out = terms[:n] + terms[n:2 * n]
            for k in range(2, K):
                out += terms[k * n:(k + 1) * n]
            return out
        out = self.fill((self.n,) + Z.shape[1:])
        for k, (rows, src, gains) in enumerate(self.steps):
            if not k:
                if gains is None:
                    out[rows] = Z[src]
                elif isinstance(rows, slice):
                    np.multiply(Z[src], gains[two], out=out[rows])
                else:
                    out[rows] = Z[src] * gains[two]
            elif gains is None:
                out[rows] += Z[src]
            else:
                out[rows] += Z[src] * gains[two]
        return out


def _run(idx):
    # consecutive indices as a slice (a view to read and write), else the index array
    if idx.size and np.array_equal(idx, np.arange(idx[0], idx[0] + idx.size)):
        return slice(int(idx[0]), int(idx[0]) + idx.size)
    return idx


def _slices(counts):
    edges = np.concatenate([[0], np.cumsum(counts)]).astype(int)
    return [slice(int(a), int(b)) for a, b in zip(edges[:-1], edges[1:])]


class OrderedLoop(control.InterconnectedSystem):
    """python-control's ``InterconnectedSystem``, its signals found in one pass in feedthrough order.

    It is an ``InterconnectedSystem`` in every other respect: ``control.input_output_response``,
    ``control.linearize``, ``control.find_operating_point`` and ``control.interconnect`` take it as they
    take any. It sums each input and loop output over its sources in a fixed order (:class:`FixedSum`),
    as the batched runner does, so a run of it and the batched runner's member have the same bits. Its
    signals equal python-control's own sweep to the last bit (``tests/test_scheduling.py``) wherever each
    input and output reads one source (with any gain) or sums two with gains ±1; a sum of three or more,
    or of two with other gains, may differ in the last bits (python-control's matrix product sums in
    another order, with fused multiply-adds), and a non-finite signal reaches only what is wired to it
    (in the product, 0 × inf is NaN in every input). A loop whose blocks cannot be ordered (a cycle
    through blocks that declare no feedthrough) falls back to python-control's sweep. Make one with
    :func:`ordered`.
    """

    _mr_last: tuple[Any, Any] | None      #: the last (t, x, u) and its signals

    def _schedule(self) -> tuple[Any, ...]:
        sched = self.__dict__.get("_mr_schedule")
        if sched is None:
            ins = _slices([s.ninputs for s in self.syslist])
            outs = _slices([s.noutputs for s in self.syslist])
            states = _slices([s.nstates for s in self.syslist])
            try:
                order = feedthrough_order([direct_inputs(s) for s in self.syslist], ins, outs,
                                          np.asarray(self.connect_map), [s.name for s in self.syslist])
            except AlgebraicLoopError:
                order = None
            cm, im = np.asarray(self.connect_map), np.asarray(self.input_map)
            inputs = im.shape[1] > 0               # without external inputs there is nothing to add
            sched = () if order is None else tuple(
                (self.syslist[j], states[j], outs[j], FixedSum(cm[ins[j]]), im[ins[j]] if inputs else None)
                for j in order)
            self._mr_maps = (FixedSum(cm), im if inputs else None, FixedSum(self.output_map))
            self._mr_schedule, self._mr_last = sched, None
        return sched

    def _update_params(self, params: Mapping[str, Any] | None) -> None:
        self._mr_last = None
        super()._update_params(params)

    def _compute_static_io(self, t: float, x: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        sched = self._schedule()
        if not sched:
            return super()._compute_static_io(t, x, u)
        key = (t, x.dtype.str, x.tobytes(), u.dtype.str, u.tobytes())
        last = self.__dict__.get("_mr_last")
        if last is not None and last[0] == key:
            return last[1]
        n_in, n_out = self.connect_map.shape
        ylist = np.zeros(n_out + n_in)
        y = ylist[:n_out]
        for sys, xs, ys, cm, im in sched:            # its direct inputs are final when it runs
            ylist[ys] = sys._out(t, x[xs], cm(y) if im is None else cm(y) + np.dot(im, u)).reshape(-1)
        cm, im, _ = self._mr_maps                    # the final inputs, summed as the batched runner sums
        ulist = cm(y) if im is None else cm(y) + np.dot(im, u)
        ylist[n_out:] = ulist
        self._mr_last = (key, (ulist, ylist))
        return ulist, ylist

    def _out(self, t: float, x: ArrayLike, u: ArrayLike) -> np.ndarray:
        # the loop outputs from [outputs; inputs], summed as the batched runner sums (python-control's
        # own: output_map @ ylist); a loop it cannot order keeps python-control's
        if not self._schedule():
            return super()._out(t, x, u)
        _, ylist = self._compute_static_io(t, np.array(x, ndmin=1), np.array(u, ndmin=1))
        return self._mr_maps[2](ylist)


def ordered(loop: control.InterconnectedSystem) -> OrderedLoop:
    """An :class:`OrderedLoop` copy of an interconnection (the loop itself if it is one).

    Parameters
    ----------
    loop : control.InterconnectedSystem
        Any nonlinear interconnection, e.g. one wired by hand with ``control.interconnect``. Its blocks
        are shared with the copy, as ``control.interconnect`` shares them.

    Returns
    -------
    OrderedLoop

    Raises
    ------
    ParameterError
        If ``loop`` is not a nonlinear ``control.InterconnectedSystem`` (a linear interconnection is
        simulated through its matrices and has no sweep to order).

    Examples
    --------
    >>> import mrcontrol as mr
    >>> type(ordered(mr.build_loop())).__name__
    'OrderedLoop'
    """
    if isinstance(loop, OrderedLoop):
        return loop
    if not isinstance(loop, control.InterconnectedSystem) or isinstance(loop, LinearICSystem):
        raise ParameterError(f"loop = {type(loop).__name__}: expected a nonlinear control.InterconnectedSystem "
                             "(from control.interconnect of NonlinearIOSystem blocks)")
    new = copy.copy(loop)
    new.__class__ = OrderedLoop
    return new
