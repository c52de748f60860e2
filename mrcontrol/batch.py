"""Many simulations at once: step the kernels of an interconnected diagram over a batch of members.

:func:`control.input_output_response` steps an ``InterconnectedSystem`` one Python call per block and
iteration, hundreds of microseconds per sample. The batched runner reads the same interconnection —
its subsystems, its connection, input and output maps and its ``params`` — orders the blocks by direct
feedthrough once (rejecting a real algebraic loop), and then calls every block's own kernel
(:mod:`mrcontrol.blocks`) on arrays whose last axis is the member. There is no second copy of any
block's math: the python-control blocks are adapters around the same kernels.

Each member may have its own parameter values. They resolve as python-control resolves them: a block's
own ``params``, then the loop's ``params``, then the member's values. Each block prepares every distinct
set of values once (:meth:`~mrcontrol.blocks.Kernel.prepared`) and the members are stacked
(:func:`~mrcontrol.blocks.kernel.stack_members`).

* :func:`batch_response` runs any closed diagram of kernel-backed blocks (a user's too), from initial
  states, with per-member parameters: the batched ``control.input_output_response``.
* :func:`simulate_batch` runs structurally equal scenarios; each member equals :func:`mrcontrol.simulate`.
"""

import difflib
import itertools
import operator
from collections.abc import Mapping
from typing import NamedTuple

import numpy as np

from . import _io
from ._format import num
from .blocks.kernel import Kernel, check_result, stack_members
from .errors import ParameterError, UnknownKeyError
from .diagram import build_loop, initial_state, scenario_params
from .drawing import _check as _check_loop
from .limits import MAX_BATCH_BYTES, MAX_MEMBERS, MAX_STEPS
from .scheduling import _FixedSum, feedthrough_order, output_owners, signal_layout
from .simulation import scenario_metrics
from .scenario import Scenario

__all__ = ["Plan", "plan", "run_kernels", "BatchResult", "batch_response", "loop_response", "simulate_batch",
           "check_params"]


class _Block(NamedTuple):
    name: str
    kernel: object
    inp: slice      # rows of the subsystem inputs in the interconnection's input list
    out: slice      # rows of its outputs in the output list
    state: slice    # rows of its states in the state vector
    gather: object  # (source rows, gains) when each input has one source, else None (a _FixedSum)
    params: dict    # its parameters' values in this loop: the block's, then the loop's params


class Plan(NamedTuple):
    """The execution plan of a diagram: blocks in feedthrough order and the maps to route signals."""

    blocks: tuple        #: _Block records in the order their outputs are computed
    connect_map: object  #: the interconnection's connect_map (subsystem inputs x subsystem outputs)
    output_map: object   #: the interconnection's output_map (loop outputs x [outputs; inputs])
    n_outputs: int
    n_inputs: int
    n_states: int
    output_labels: tuple
    params: dict = {}    #: every parameter of the loop with its value (``loop.params`` resolved)
    dt: object = None
    #: the loop's own index of each column of ``connect_map`` (the runner lays its signal rows out in
    #: another order; a sum over several sources keeps the loop's order); None: the loop's order
    columns: object = None


def _no_kernel(sys):
    return ParameterError(
        f"block {sys.name!r} ({type(sys).__name__}) has no kernel, so the batched runner cannot step it: "
        "build it from its output and update functions with mrcontrol.Kernel and mrcontrol.io_block (see "
        "examples/coil_lag.py), or run the loop with control.input_output_response")


def plan(loop, kernels=None):
    """Read a ``control.InterconnectedSystem`` into a :class:`Plan`.

    Parameters
    ----------
    loop : control.InterconnectedSystem
        A diagram without external inputs whose subsystems are kernel-backed blocks.
    kernels : dict, optional
        Subsystem name → :class:`~mrcontrol.blocks.Kernel` to run instead of the attached one.
        Default: each subsystem's own ``sys.kernel``.

    Raises
    ------
    AlgebraicLoopError
        If direct-feedthrough blocks form a cycle.
    ParameterError
        If a subsystem has no kernel, or the diagram has external inputs.
    """
    _check_loop(loop)
    if loop.ninputs:
        raise ParameterError(f"loop has {loop.ninputs} external input(s); the batched runner takes closed diagrams")
    if kernels is not None and not isinstance(kernels, Mapping):
        raise ParameterError(f"kernels = {kernels!r}: must be a dict of subsystem name → mrcontrol.Kernel")
    kernels = dict(kernels or {})
    cm = np.asarray(loop.connect_map)                 # python-control's maps are float arrays
    recs, resolved = [], {}
    i_in = i_out = i_x = 0
    for sys in loop.syslist:
        k = kernels.get(sys.name, getattr(sys, "kernel", None))
        if k is None:
            raise _no_kernel(sys)
        if not isinstance(k, Kernel) or k.output is None:
            raise ParameterError(f"kernel of {sys.name!r} = {k!r}: must be a mrcontrol.Kernel with an output "
                                 "function")
        if (len(k.inputs), len(k.outputs), len(k.states)) != (sys.ninputs, sys.noutputs, sys.nstates):
            raise ParameterError(f"kernel of {sys.name!r} does not match the subsystem's signal counts")
        inp = slice(i_in, i_in + sys.ninputs)
        values = {**k.params, **getattr(sys, "params", {}), **loop.params}       # python-control's order
        own = {n: values[n] for n in k.params}
        resolved.update(own)
        recs.append(_Block(sys.name, k, inp, slice(i_out, i_out + sys.noutputs),
                           slice(i_x, i_x + sys.nstates), _gather(cm[inp]), own))
        i_in, i_out, i_x = i_in + sys.ninputs, i_out + sys.noutputs, i_x + sys.nstates
    order = feedthrough_order([r.kernel.direct_inputs() for r in recs], [r.inp for r in recs],
                              [r.out for r in recs], cm, [r.name for r in recs])
    return Plan(tuple(recs[j] for j in order), cm, np.asarray(loop.output_map), i_out, i_in, i_x,
                tuple(loop.output_labels), {**resolved, **loop.params}, loop.dt)


def _gather(rows):
    """How to read signals through ``rows`` of a map: a slice, an index array (with gains), or None
    (each row's fixed-order sum over its sources, :class:`~mrcontrol.scheduling._FixedSum`) when a row
    sums several sources or has none."""
    if not rows.size or not np.all(np.count_nonzero(rows, axis=1) == 1):
        return None
    src = np.argmax(rows != 0, axis=1)
    gain = rows[np.arange(len(src)), src]
    if np.all(gain == 1.0):
        if np.array_equal(src, np.arange(src[0], src[0] + len(src))):
            return slice(int(src[0]), int(src[0]) + len(src))
        return src
    return (src, gain[:, None])


def _reader(gather, matrix, order=None):
    """A function ``Z -> rows`` reading signals as :func:`_gather` says (a view for a slice). A sum
    adds its sources in ``order`` (:class:`~mrcontrol.scheduling._FixedSum`: not a matrix product,
    whose last bits follow the batch's width), as :class:`~mrcontrol.scheduling.OrderedLoop` does."""
    if not matrix.shape[0]:                  # a source: no inputs
        return lambda Z, empty=np.zeros((0, 1)): empty
    if gather is None:
        return _FixedSum(matrix, order)
    if isinstance(gather, tuple):
        src, gain = gather
        return lambda Z: Z[src] * gain
    return lambda Z: Z[gather]


def _zeros(n, B):
    # a reader of inputs no loop output reads: zeros (never read by the output map's sums)
    zeros = np.zeros((n, B))
    zeros.setflags(write=False)
    return lambda Z: zeros


def check_params(known, params, where="params"):
    """Refuse parameter names a loop does not have (python-control would ignore them silently).

    Parameters
    ----------
    known : mapping or iterable of str
        The loop's parameter names (``loop.params``).
    params : mapping
        The names given.
    where : str
        The argument's name, for the message.

    Raises
    ------
    UnknownKeyError
        Naming the first unknown parameter, the closest known names and where the list is.

    Examples
    --------
    >>> check_params({"controller.Gbar": 0.001}, {"controller.Gbr": 0.002})  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    mrcontrol.errors.UnknownKeyError: params: unknown parameter 'controller.Gbr' (did you mean 'controller.Gbar'?)...
    """
    if isinstance(known, (str, bytes)) or not hasattr(known, "__iter__"):
        raise ParameterError(f"check_params(known={known!r}): must be the loop's parameter names (loop.params)")
    if not isinstance(params, Mapping):
        raise ParameterError(f"{where} = {params!r}: must be a dict of parameter name → value")
    known = list(known)
    names = set(known)
    for name in params:
        if name not in names:
            close = difflib.get_close_matches(str(name), known, n=2)
            hint = f" (did you mean {' or '.join(map(repr, close))}?)" if close else ""
            raise UnknownKeyError(f"{where}: unknown parameter {name!r}{hint}; the loop's parameters are in "
                                  "loop.params")


def _check_members(B, where):
    # the member count, refused past MAX_MEMBERS before anything per member is made
    if B > MAX_MEMBERS:
        raise ParameterError(f"{where}: {B} members; at most {MAX_MEMBERS} in one batch "
                             "(mrcontrol.limits.MAX_MEMBERS): run them in batches")


def _members(params, n_members, known):
    """One dict of values per member from ``params``: a dict (a sequence value is per member, any other
    value shared) or a list of dicts. ``n_members`` is the initial states' columns (0: not fixed).
    Returns (list or None, B)."""
    if params is None:
        return None, n_members or 1
    if isinstance(params, Mapping):
        check_params(known, params)
        per = {k: v for k, v in params.items() if isinstance(v, (list, tuple)) or (isinstance(v, np.ndarray) and v.ndim)}
        for k, v in per.items():
            if not len(v):
                raise ParameterError(f"params[{k!r}] = {v!r}: an empty per-member list; give one value per "
                                     "member, or a single value for all")
            _check_members(len(v), f"params[{k!r}]")
        sizes = {len(v) for v in per.values()} | ({n_members} if n_members else set())
        if len(sizes) > 1:
            raise ParameterError(f"params: per-member lists of different lengths, {sorted(sizes)} (with the "
                                 "initial states' columns); give one value per member, or a single value")
        B = sizes.pop() if sizes else 1
        per = {k: list(v) for k, v in per.items()}
        return [{k: (per[k][i] if k in per else v) for k, v in params.items()} for i in range(B)], B
    if isinstance(params, (str, bytes)) or not hasattr(params, "__iter__"):
        raise ParameterError(f"params = {params!r}: must be a dict or a list of dicts, one per member")
    members = list(itertools.islice(params, MAX_MEMBERS + 1))     # a generator: no more than the limit read
    _check_members(len(members), "params")
    for i, m in enumerate(members):
        if not isinstance(m, Mapping):
            raise ParameterError(f"params[{i}] = {m!r}: must be a dict of parameter values")
        check_params(known, m, f"params[{i}]")
    if not members:
        raise ParameterError("params: 0 members (an empty list); give one dict per member, or a dict")
    if n_members and len(members) != n_members:
        raise ParameterError(f"params: {len(members)} members, but the initial states have {n_members} columns")
    return members, len(members)


def _prepared(rec, members):
    """The block's ``p`` for the batch (each distinct set of values prepared once, members stacked; or
    the kernel's ``prepare_batch``), and whether every member has the same values."""
    if members is None or not rec.params:
        return rec.kernel.prepared(rec.params), True
    names = tuple(rec.params)
    every = operator.itemgetter(*names) if len(names) > 1 else (lambda m: (m[names[0]],))
    rows, keys = [], {}
    for m in members:
        try:
            values = every(m)                  # the member gives every value (scenario_params does)
        except KeyError:
            values = tuple(m.get(n, rec.params[n]) for n in names)
        try:
            key = values if hash(values) is not None else None
        except TypeError:                      # a list value: no memo, a distinct value set
            key = object()
        rows.append((key, values))
        keys.setdefault(key, None)
    if len(keys) > 1 and rec.kernel.prepare_batch is not None:
        return rec.kernel.prepare_batch([dict(zip(names, values)) for _, values in rows]), False
    for key, values in rows:
        if keys[key] is None:
            keys[key] = rec.kernel.prepared(dict(zip(names, values)))
    return stack_members([keys[key] for key, _ in rows], f"parameters of block {rec.name!r}"), len(keys) == 1


def run_kernels(plan_, x0, times, record=None, params=None, finite=False):
    """Step a :class:`Plan` over ``times`` for every member.

    Parameters
    ----------
    plan_ : Plan
    x0 : ndarray, shape (n_states, B)
        Initial states, one column per member.
    times : ndarray, shape (n_t,)
        Sample times (s), spaced by the loop's period.
    record : sequence of str, optional
        Base names of loop outputs to keep (default all).
    params : list of dict, optional
        One dict of parameter values per member (B of them); names not given keep the loop's values.
    finite : bool
        Also return, per member, how many samples come before its first non-finite loop output (n_t
        for a member whose outputs all stay finite): where :func:`mrcontrol.simulate` cuts its run.

    Returns
    -------
    dict
        Output base name → array (n_axes, B, n_t), like :func:`mrcontrol.simulation.signal` per member.
        A signal of a source that every member shares (the desired path ``p_d``, say: no inputs, no
        states, the same parameter values) is recorded once and given as a read-only broadcast view.
        With ``finite``, the pair ``(dict, ndarray of shape (B,))``.
    """
    if not isinstance(plan_, Plan):
        raise ParameterError(f"run_kernels(plan_={type(plan_).__name__}): expected a Plan (mrcontrol.plan(loop))")
    x0 = _initial(x0, plan_, (2,), finite=False)
    times = _times(plan_, times, discrete=False)
    if params is not None and (isinstance(params, (str, bytes, Mapping)) or not hasattr(params, "__len__")
                               or not all(isinstance(m, Mapping) for m in params)):
        raise ParameterError(f"params = {_short(params)}: must be a list of dicts, one per member")
    bases = [lab.split("[")[0] for lab in plan_.output_labels]
    keep = sorted(set(bases)) if record is None else _record(record, empty=False)
    rows = {b: [i for i, lab in enumerate(bases) if lab == b] for b in keep}
    for b, r in rows.items():
        if not r:
            raise ParameterError(f"record: {b!r} is not an output of the loop")
    take, _ = _step(plan_, x0, times, [i for b in keep for i in rows[b]], params,
                    groups=[len(rows[b]) for b in keep])
    signals = {b: take(g) for g, b in enumerate(keep)}
    return (signals, take.__self__.finite) if finite else signals      # take is its _Records' method


def _as_slice(idx):
    # consecutive indices as a slice (a view when indexing), else the index array
    idx = np.asarray(idx, dtype=int)
    if idx.size and np.array_equal(idx, np.arange(idx[0], idx[0] + idx.size)):
        return slice(int(idx[0]), int(idx[0]) + idx.size)
    return idx if idx.size else slice(0, 0)


def _live(plan_, sel):
    """Whether each block of the plan must run: it has states, a recorded output or a probed input, or
    a block that runs reads one of its outputs."""
    cm, om, n_out = plan_.connect_map, plan_.output_map[sel], plan_.n_outputs
    owner = output_owners([rec.out for rec in plan_.blocks], n_out)
    probed = np.any(om[:, n_out:] != 0, axis=0)
    todo = [j for j, rec in enumerate(plan_.blocks) if rec.kernel.update is not None or probed[rec.inp].any()]
    todo += [int(owner[c]) for c in np.nonzero(np.any(om[:, :n_out] != 0, axis=0))[0]]
    live = [False] * len(plan_.blocks)
    while todo:
        j = todo.pop()
        if not live[j]:
            live[j] = True
            todo += [int(owner[c]) for c in np.nonzero(np.any(cm[plan_.blocks[j].inp] != 0, axis=0))[0]]
    return live


class _Records:
    """The recorded loop outputs, one sample at a time, kept time-major: each sample is a contiguous
    row of the signal's array (n_t, rows, B), and :meth:`take` hands the array out time-last, as the
    (rows, B, n_t) view of it (writing a sample straight into time-last order would touch a cache line
    per member and row; moving the samples there afterwards costs a second pass over memory). Rows of a
    source every member shares (no inputs, no states, the same parameter values: the desired path,
    say) are kept once, in an array (n_t, rows), and handed out as a read-only broadcast view.
    ``groups`` are the row counts of the recorded signals (in order); ``take(g)`` gives signal g."""

    def __init__(self, plan_, sel, shared, B, n_t, groups):
        omap, n_out = plan_.output_map[sel], plan_.n_outputs
        self.B, self.n_t = B, n_t
        self.matrix = None if not np.any(omap[:, n_out:]) else omap
        src = None
        if self.matrix is None:
            g = _gather(omap[:, :n_out])
            src = (np.arange(n_out)[g] if g is not None and not isinstance(g, tuple) else None)
        if src is None:                        # gains, sums or probes: every row in full, summed in order
            cols = np.arange(n_out) if plan_.columns is None else np.asarray(plan_.columns)
            order = np.concatenate([cols, n_out + np.arange(omap.shape[1] - n_out)])
            self.matrix = _FixedSum(omap, order)
            src, shared = np.arange(len(sel)), np.zeros(len(sel), dtype=bool)
            by_input = sorted(plan_.blocks, key=lambda rec: rec.inp.start)     # the input list's order
            probed = np.any(omap[:, n_out:] != 0, axis=0)                   # the inputs an output reads
            self.inputs = [_reader(rec.gather, plan_.connect_map[rec.inp], plan_.columns)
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

    def record(self, k, Y):
        if not np.isfinite(np.add.reduce(Y[self.watch], axis=None)):
            bad = ~np.all(np.isfinite(Y[self.watch]), axis=0) & (self.finite > k)
            self.finite[bad] = k
        if self.matrix is not None:
            Y = self.matrix(np.concatenate([Y] + [read(Y) for read in self.inputs]))
        for out, rows in self.writes:
            out[k] = Y[rows]
        if self.once.shape[1]:
            self.once[k] = Y[self.one, 0]

    def take(self, g):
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


def _timeline(rec, times, p):
    # a source's outputs at every time, (n_outputs, n_t) real numbers, or refused naming the block
    y = rec.kernel.timeline(times, p)
    table = np.asarray(y) if y is not None else np.asarray(None)
    want = (len(rec.kernel.outputs), len(times))
    if table.dtype.kind not in "buif" or table.shape != want:
        raise ParameterError(f"block {rec.name!r}: timeline returned {type(y).__name__} of shape "
                             f"{np.shape(table)}; expected real numbers of shape {want}: one row per output, "
                             "one column per time")
    return table.astype(float, copy=False)


def _checking(function, block, what, rows, B):
    # ``function`` whose result is checked (the first step's calls: the shapes do not change after)
    def call(t, x, u, p):
        return check_result(function(t, x, u, p), block, what, rows, B)
    return call


def _check_bytes(B, n_t, rows):
    # the runner's arrays for B members, n_t samples and ``rows`` recorded rows, refused past the limit
    need = 8 * B * n_t * max(rows, 1)
    if need > MAX_BATCH_BYTES:
        raise ParameterError(f"batch of {B} members × {n_t} samples × {rows} recorded rows: needs about "
                             f"{need / 2**30:.4g} GiB (limit {MAX_BATCH_BYTES / 2**30:.4g} GiB, "
                             "mrcontrol.limits.MAX_BATCH_BYTES); run fewer members at once, record fewer "
                             "signals or a shorter time")


def _program(plan_, sel, params, times, B):
    """The blocks that run, with their prepared parameters and input readers; whether each block of the
    plan is a source every member shares (its output, tried at the first time, has one column); and the
    tabulated outputs (rows, (n, n_t)) of the shared sources whose kernels have a ``timeline``."""
    live = _live(plan_, sel)
    blocks, shared, tables = [], [], []
    for rec, on in zip(plan_.blocks, live):
        p, same = _prepared(rec, params)
        source = same and not rec.kernel.inputs and not rec.kernel.states
        if source and on:
            with np.errstate(all="ignore"):
                y = rec.kernel.output(float(times[0]), None, None, p)
            source = check_result(y, rec.name, "output", len(rec.kernel.outputs), B).shape[1] == 1
        shared.append(bool(source))
        if on and source and rec.kernel.timeline is not None:
            with np.errstate(all="ignore"):
                tables.append((rec.out, _timeline(rec, times, p)))
        elif on:
            blocks.append((rec, p, _reader(rec.gather, plan_.connect_map[rec.inp], plan_.columns)))
    return blocks, shared, _merged(tables)


def _merged(tables):
    # tables of adjacent output rows as one (one assignment a step instead of one per source)
    out = []
    for rows, table in sorted(tables, key=lambda rt: rt[0].start):
        if out and out[-1][0].stop == rows.start:
            prev_rows, prev = out.pop()
            rows, table = slice(prev_rows.start, rows.stop), np.concatenate([prev, table])
        out.append((rows, table))
    return [(rows, np.ascontiguousarray(table.T)[:, :, None]) for rows, table in out]   # (n_t, rows, 1)


def _laid_out(plan_):
    """The plan with the rows of its signal array in :func:`~mrcontrol.scheduling.signal_layout`'s
    order, so that more blocks read their inputs as views (the loop's outputs, states and labels are
    unchanged: only the runner's own array is reordered)."""
    def sources(gather):
        if isinstance(gather, slice):
            return list(range(gather.start, gather.stop))
        return gather.tolist() if isinstance(gather, np.ndarray) else None

    order = signal_layout([rec.out for rec in plan_.blocks], [sources(rec.gather) for rec in plan_.blocks])
    perm = np.concatenate([np.arange(plan_.blocks[j].out.start, plan_.blocks[j].out.stop) for j in order]
                          + [np.zeros(0, dtype=int)])
    if np.array_equal(perm, np.arange(plan_.n_outputs)):
        return plan_
    start = np.empty(plan_.n_outputs, dtype=int)
    start[perm] = np.arange(plan_.n_outputs)
    cm = plan_.connect_map[:, perm]
    blocks = []
    for rec in plan_.blocks:
        out = slice(int(start[rec.out.start]), int(start[rec.out.start]) + rec.out.stop - rec.out.start) \
            if rec.out.stop > rec.out.start else slice(0, 0)
        blocks.append(rec._replace(out=out, gather=_gather(cm[rec.inp])))
    om = plan_.output_map
    om = np.concatenate([om[:, :plan_.n_outputs][:, perm], om[:, plan_.n_outputs:]], axis=1)
    columns = perm if plan_.columns is None else np.asarray(plan_.columns)[perm]
    return plan_._replace(blocks=tuple(blocks), connect_map=cm, output_map=om, columns=columns)


def _step(plan_, x0, times, sel, params, states=False, groups=None):
    """Step the loop; returns ``take`` (recorded signal g as (rows, B, n_t), ``groups`` its row counts, one
    signal by default; see :class:`_Records`)
    and, with ``states``, the states (n_states, B, n_t) at each sample time, before its update (as
    ``control.input_output_response`` records them).

    Each block's output rows are written into one signal array ``Y`` in feedthrough order; its inputs are
    views of ``Y`` where the connection map allows (an output without direct feedthrough gets zeros).
    States are held per block and replaced, not copied, at each update. Blocks whose outputs nothing
    reads (and that have no states) do not run.
    """
    x0 = np.array(x0, dtype=float)
    plan_ = _laid_out(plan_)
    B, n_t = x0.shape[1], len(times)
    if params is not None and len(params) != B:
        raise ParameterError(f"params: {len(params)} members, but x0 has {B} columns")
    _check_bytes(B, n_t, len(sel) + (plan_.n_states if states else 0))
    blocks, shared, tables = _program(plan_, sel, params, times, B)
    rec_ = _Records(plan_, sel, shared, B, n_t, [len(sel)] if groups is None else groups)
    outputs = [(rec.kernel.output, j, rec.out, _output_reader(rec, read, B), p)
               for j, (rec, p, read) in enumerate(blocks)]
    updates = [(rec.kernel.update, j, rec.state, read, p) for j, (rec, p, read) in enumerate(blocks)
               if rec.kernel.update is not None]
    names = [rec.name for rec, _, _ in blocks]
    outs = [(_checking(f, names[j], "output", rows.stop - rows.start, B), j, rows, read, p)
            for f, j, rows, read, p in outputs]
    upds = [(_checking(f, names[j], "update", rows.stop - rows.start, B), j, rows, read, p)
            for f, j, rows, read, p in updates]
    xs = np.empty((plan_.n_states, B, n_t)) if states else None
    Y = np.zeros((plan_.n_outputs, B))
    x = [x0[rec.state] for rec, _, _ in blocks]
    with np.errstate(all="ignore"):
        for k, t in enumerate(times.tolist()):
            if states:
                for _, j, rows, _, _ in updates:
                    xs[rows, :, k] = x[j]
            for rows, table in tables:                       # shared sources, tabulated
                Y[rows] = table[k]
            for output, j, rows, read, p in outs:
                Y[rows] = output(t, x[j], read(Y), p)
            rec_.record(k, Y)
            for update, j, rows, read, p in upds:            # each reads its own state only
                x[j] = _state(update(t, x[j], read(Y), p), rows, B, Y)
            outs, upds = outputs, updates                    # the first step checked the results' shapes
    return rec_.take, xs


def _output_reader(rec, read, B):
    # The inputs a block's output is given: none of them reach the output of a block without direct
    # feedthrough (the plant's), so it gets zeros rather than a gather of rows it does not read.
    if rec.kernel.direct_inputs() or not rec.kernel.inputs:
        return read
    zeros = np.zeros((len(rec.kernel.inputs), B))
    zeros.setflags(write=False)
    return lambda Z: zeros


def _state(x, rows, B, Y):
    # A kernel's next state as an (n, B) array (a kernel may return (n, 1) for members that agree), and
    # never a view of the signal array Y (a delay's next state is its input, which Y's next values
    # would overwrite).
    if type(x) is np.ndarray and x.shape == (rows.stop - rows.start, B) and x.dtype == np.float64:
        return x if x.base is None or not np.may_share_memory(x, Y) else x.copy()
    x = np.broadcast_to(np.asarray(x, dtype=float), (rows.stop - rows.start, B))
    return x if not np.may_share_memory(x, Y) else x.copy()


def loop_response(loop, timepts, initial_state, params=None):
    """``control.input_output_response(loop, timepts, 0, initial_state, params=params)``, by the batched
    runner with one member: the same ``control.TimeResponseData``, bit for bit, and faster (0.28 s
    against 0.47 s for the 5 s thesis run, ``benchmarks/bench_single_run.py``).

    Parameters
    ----------
    loop : control.InterconnectedSystem
        A closed discrete-time diagram of kernel-backed blocks.
    timepts : array_like, shape (n_t,)
        Sample times, s, spaced by ``loop.dt``.
    initial_state : array_like, shape (n_states,)
    params : dict, optional
        Parameter values (names in ``loop.params``).

    Returns
    -------
    control.TimeResponseData
        Outputs and states with the loop's labels; ``.plot()`` draws them.

    Raises
    ------
    UnknownKeyError, ParameterError
        As :func:`batch_response`.
    """
    from .simulation import response_data
    plan_ = plan(loop)
    x0 = _initial(initial_state, plan_, (1,))
    members, _ = _members(params, 1, plan_.params)
    t = _times(plan_, timepts)
    n_y = len(plan_.output_labels)
    take, x = _step(plan_, x0[:, None], t, list(range(n_y)), members, states=True)
    return response_data(loop, t, np.array(take(0)[:, 0]), x[:, 0], params=params)


class BatchResult(NamedTuple):
    """What :func:`simulate_batch` and :func:`batch_response` return."""

    time: np.ndarray      #: sample times, s, shape (n_t,)
    signals: dict         #: output base name → array (n_axes, B, n_t); a shared source's is a read-only view
    metrics: dict         #: metric name → array (B,), as ``metrics.json`` per member (empty for batch_response)
    scenarios: list       #: the members' scenarios (None for batch_response)
    params: list = None   #: each member's parameter values (None: the loop's own for every member)

    @property
    def n_members(self):
        """B, the number of members."""
        return next(iter(self.signals.values())).shape[1]

    def varying(self):
        """The parameters whose values differ between members: name → list of B values."""
        if not self.params:
            return {}
        names = list(dict.fromkeys(k for m in self.params for k in m))
        cols = {k: [m.get(k) for m in self.params] for k in names}
        return {k: v for k, v in cols.items() if any(repr(x) != repr(v[0]) for x in v[1:])}

    def summary(self):
        """Of each recorded signal row, per member: its last value and its largest magnitude.

        Returns
        -------
        dict
            ``"<label> final"`` and ``"<label> peak |.|"`` → array (B,), in the signal's own unit, for each
            row label ``name[i]`` of :attr:`signals` (a member that diverged has nan or inf there).
        """
        out = {}
        for name, rows in self.signals.items():
            for i, row in enumerate(np.asarray(rows)):
                out[f"{name}[{i}] final"] = row[:, -1]
                with np.errstate(invalid="ignore"):
                    out[f"{name}[{i}] peak |.|"] = np.max(np.abs(row), axis=1)
        return out

    def to_records(self):
        """One dict per member: its varying parameters, then its metrics (:func:`simulate_batch`) or, for a
        result without metrics (:func:`batch_response`), its :meth:`summary`."""
        vary = self.varying()
        cols = self.metrics or self.summary()
        return [{**{k: v[i] for k, v in vary.items()}, **{k: _scalar(m[i]) for k, m in cols.items()}}
                for i in range(self.n_members)]

    def to_pandas(self, signals=False):
        """A ``pandas.DataFrame`` (``pip install 'mrcontrol[tables]'``).

        Parameters
        ----------
        signals : bool
            False: one row per member, as :meth:`to_records`. True: the time series, one row per member
            and sample, like ``control.TimeResponseData.to_pandas``: ``member``, ``time`` (s), then a
            column per recorded signal row (``p[0]``, …).

        Raises
        ------
        ImportError
            Without pandas, naming the extra that installs it.
        """
        pd = _io.pandas_module()
        if not signals:
            return pd.DataFrame(self.to_records())
        B, n_t = self.n_members, len(self.time)
        cols = {"member": np.repeat(np.arange(B), n_t), "time": np.tile(self.time, B)}
        for name, rows in self.signals.items():
            for i, row in enumerate(np.asarray(rows)):
                cols[f"{name}[{i}]"] = row.reshape(-1)
        return pd.DataFrame(cols)

    def __repr__(self):
        t = self.time
        span = f"{num(t[0])}–{num(t[-1])} s"            # both runners refuse an empty time list
        vary = ", ".join(self.varying()) or "none"
        return (f"<BatchResult {self.n_members} members × {len(t)} samples ({span}); signals "
                f"{', '.join(self.signals)}; {len(self.metrics)} metrics; varying: {vary}>")

    def _repr_html_(self):
        # Jupyter's rich display: pandas's table where pandas is installed, else the text repr.
        try:
            return self.to_pandas()._repr_html_()
        except ImportError:
            return None


def _scalar(v):
    v = np.asarray(v)
    return v.item() if v.ndim == 0 else v.tolist()


def _real_array(value, what):
    # value as a float array, or refused naming ``what`` (strings, complex numbers, objects)
    try:
        a = np.asarray(value)
    except (ValueError, TypeError):                   # a ragged list, say
        a = np.asarray(None)
    if a.dtype.kind not in "buif":
        raise ParameterError(f"{what} = {_short(value)}: must be an array of real numbers")
    return a.astype(float, copy=False)


def _short(value):
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _times(plan_, timepts, discrete=True):
    # the sample times as floats; ``discrete``: the loop must be discrete-time and they spaced by its dt
    t = _real_array(timepts, "timepts")
    dt = plan_.dt
    if t.ndim != 1 or t.size == 0 or not np.all(np.isfinite(t)):
        raise ParameterError(f"timepts: must be a non-empty 1-D array of finite times, got shape {t.shape}")
    if t.size > MAX_STEPS + 1:
        raise ParameterError(f"timepts: {t.size} samples; at most {MAX_STEPS + 1} (mrcontrol.limits.MAX_STEPS "
                             "periods)")
    if not discrete:                          # run_kernels: the caller's times, as they are
        return t
    if dt in (None, 0) or dt is True:
        raise ParameterError(f"loop.dt = {dt!r}: the batched runner steps discrete-time loops (dt = the "
                             "controller period); build the plant with mrcontrol.sampled_plant")
    if t.size > 1 and not np.allclose(np.diff(t), dt, rtol=1e-9, atol=0):
        raise ParameterError(f"timepts: must be spaced by the loop's period dt = {dt!r} s")
    return t


def batch_response(loop, timepts, initial_state, params=None, record=None):
    """The batched ``control.input_output_response`` of a closed diagram, one column per member.

    Each member equals ``control.input_output_response(loop, timepts, 0, x0, params=member_params)``
    (``tests/test_batch_response.py``), many times faster.

    Parameters
    ----------
    loop : control.InterconnectedSystem
        A closed discrete-time diagram of kernel-backed blocks (:func:`~mrcontrol.blocks.io_block`):
        :func:`~mrcontrol.build_loop`, one changed with :func:`~mrcontrol.compose.insert_block` or
        :func:`~mrcontrol.compose.replace_block`, or one wired by hand with ``control.interconnect``.
    timepts : array_like, shape (n_t,)
        Sample times, s, spaced by ``loop.dt``.
    initial_state : array_like, shape (n_states,) or (n_states, B)
        One initial state for every member, or one column per member.
    params : dict or list of dict, optional
        Per-member parameter values: a dict whose list values give one value per member (other values
        are shared), or a list of B dicts. Names must be in ``loop.params``.
    record : sequence of str, optional
        Base names of loop outputs to keep (default all).

    Returns
    -------
    BatchResult
        ``signals`` and ``params``; no metrics (they need a scenario: :func:`simulate_batch`).

    Raises
    ------
    UnknownKeyError
        For a parameter name the loop does not have.
    ParameterError
        For a block without a kernel, an open loop, times not spaced by ``dt``, sizes that disagree, an
        empty or non-finite initial state, an empty per-member list or ``record``, more members than
        :data:`~mrcontrol.limits.MAX_MEMBERS` or arrays past :data:`~mrcontrol.limits.MAX_BATCH_BYTES`,
        or a kernel whose ``output`` or ``update`` returns anything but real numbers of its shape
        (checked at the first step; :func:`~mrcontrol.blocks.kernel.check_result`).

    Examples
    --------
    >>> import mrcontrol as mr
    >>> sc = mr.Scenario().updated({"simulation.duration": 0.1})
    >>> loop = mr.build_loop(sc)
    >>> res = batch_response(loop, sc.simulation.times, mr.initial_state(sc, loop),
    ...                      params={"controller.Gbar": [0.0006, 0.001]}, record=["p"])
    >>> res.signals["p"].shape, res.varying()
    ((1, 2, 51), {'controller.Gbar': [0.0006, 0.001]})
    """
    plan_ = plan(loop)
    x0 = _initial(initial_state, plan_, (1, 2))
    record = None if record is None else _record(record, empty=False)
    members, B = _members(params, x0.shape[1] if x0.ndim == 2 else 0, plan_.params)
    x0 = np.broadcast_to(x0.reshape(plan_.n_states, -1), (plan_.n_states, B))
    t = _times(plan_, timepts)
    return BatchResult(t, run_kernels(plan_, x0, t, record, members), {}, None, members)


def _initial(initial_state, plan_, ndims, finite=True):
    """The initial states as a float array of ``ndims`` dimensions, (n_states,) or (n_states, B), with at
    least one member and (``finite``) finite, or refused. run_kernels, the plumbing, steps an infinite
    state as python-control would; the entry points refuse one."""
    x0, n = _real_array(initial_state, "initial_state"), plan_.n_states
    if x0.ndim not in ndims or x0.shape[0] != n:
        shapes = " or ".join(f"({n},)" if d == 1 else f"({n}, B)" for d in ndims)
        raise ParameterError(f"initial_state of shape {x0.shape}: must be {shapes}, the loop's states")
    if x0.ndim == 2 and not x0.shape[1]:
        raise ParameterError(f"initial_state of shape {x0.shape}: no members; give at least one column")
    if x0.ndim == 2:
        _check_members(x0.shape[1], "initial_state")
    if finite and not np.all(np.isfinite(x0)):
        raise ParameterError(f"initial_state: must be finite, got {_short(x0.tolist())}")
    return x0


def _structure(sc):
    point, unit = sc.geometry
    return (sc.axes, sc.simulation.sample_time, sc.simulation.duration, sc.simulation.substeps,
            sc.trajectory, sc.flow.function, sc.controller.acceleration_estimate, sc.actuator.limit,
            sc.filter.placement, point.tolist(), unit.tolist())


def _check_batch(scenarios):
    if not scenarios:
        raise ParameterError("scenarios = []: need at least one scenario")
    first = _structure(scenarios[0])
    sim = scenarios[0].simulation
    _check_bytes(len(scenarios), sim.n_steps + 1, 3 * scenarios[0].n_axes)   # p, p_d, u_sat at least
    for i, sc in enumerate(scenarios[1:], 1):
        if _structure(sc) != first:
            raise ParameterError(
                f"scenarios[{i}]: differs from scenarios[0] in structure (axes, sample time, duration, "
                "sub-steps, trajectory, flow function, acceleration estimate, actuator limit mode, "
                "filter placement or vessel axis); batch only members that differ in parameter values")


def _scenarios(scenarios):
    # One Scenario, or a non-empty sequence of them; anything else is refused by name.
    if isinstance(scenarios, Scenario):
        return [scenarios]
    if isinstance(scenarios, (str, bytes, Mapping)) or not hasattr(scenarios, "__iter__"):
        raise ParameterError(f"scenarios = {_short(scenarios)}: must be a Scenario or a list of them")
    members = list(itertools.islice(scenarios, MAX_MEMBERS + 1))   # empty: refused with the structure checks
    _check_members(len(members), "scenarios")
    for i, s in enumerate(members):
        if not isinstance(s, Scenario):
            raise ParameterError(f"scenarios[{i}] = {s!r}: must be a Scenario (read a TOML file with "
                                 "mrcontrol.load_scenario first)")
    _check_batch(members)
    return members


def _record(record, empty=True):
    # Signal base names; a single string would be split into its characters. ``empty``: whether no
    # name at all is allowed (simulate_batch always records what its metrics read).
    if isinstance(record, str):
        raise ParameterError(f"record = {record!r}: must be a list of signal names, e.g. [{record!r}]")
    if isinstance(record, (bytes, Mapping)) or not hasattr(record, "__iter__"):
        raise ParameterError(f"record = {record!r}: must be a list of signal names, e.g. ['p']")
    record = list(record)
    for r in record:
        if not isinstance(r, str):
            raise ParameterError(f"record = {record!r}: must be a list of signal names (strings)")
    if not record and not empty:
        raise ParameterError("record = []: names no signal, so nothing would be recorded; name the loop "
                             "outputs to keep, or leave record out for all of them")
    return record


def simulate_batch(scenarios, record=("p", "p_d", "u_sat")):
    """Simulate structurally equal scenarios at once; each member equals :func:`mrcontrol.simulate`.

    The loop is built once, from the first scenario; each member's parameter values are its scenario's
    (:func:`~mrcontrol.diagram.scenario_params` of ``loop.params``), and its initial state is its own.

    Parameters
    ----------
    scenarios : sequence of Scenario
        They may differ in parameter values (gains, bead, blood, flow, u_max, disturbance, seed, filter
        settings), not in structure.
    record : sequence of str
        Loop outputs to keep (``p``, ``p_d`` and ``u_sat`` are always kept for the metrics).

    Returns
    -------
    BatchResult

    Raises
    ------
    ParameterError
        If ``scenarios`` holds anything but Scenarios, or ``record`` is not a list of output names.
    """
    scenarios = _scenarios(scenarios)
    record = _record(record)
    sc0 = scenarios[0]
    loop = build_loop(sc0)
    plan_ = plan(loop)
    members = [scenario_params(s, plan_.params) for s in scenarios]
    x0 = np.stack([initial_state(s, loop) for s in scenarios], axis=1)
    keep = list(dict.fromkeys(list(record) + ["p", "p_d", "u_sat"]))
    t = sc0.simulation.times
    sig, n_finite = run_kernels(plan_, x0, t, keep, members, finite=True)
    cut = n_finite < len(t)               # simulate cuts a run at its first non-finite output (keeping one sample)
    p = sig["p"] if not cut.any() else np.where(np.arange(len(t)) < np.maximum(n_finite, 1)[:, None], sig["p"], np.nan)
    with np.errstate(all="ignore"):
        metrics = scenario_metrics(scenarios, t, sig["p_d"], p, sig["u_sat"])
    metrics["diverged"], metrics["wall_contact"] = metrics["diverged"] | cut, metrics["wall_contact"] | cut
    return BatchResult(t, sig, metrics, scenarios, members)
