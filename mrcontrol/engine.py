"""The batched runner: step the kernels of an interconnected diagram over a batch of members.

:func:`control.input_output_response` steps an ``InterconnectedSystem`` one Python call per block and
iteration, hundreds of microseconds per sample. The batched runner reads the same interconnection —
its subsystems, its connection, input and output maps and its ``params`` — orders the blocks by direct
feedthrough once (rejecting a real algebraic loop), and then calls every block's own kernel
(:mod:`mrcontrol.blocks`) on arrays whose last axis is the member. There is no second copy of any
block's math: the python-control blocks are adapters around the same kernels.

Each member may have its own parameter values. They resolve as python-control resolves them: a block's
own ``params``, then the loop's ``params``, then the member's values (:mod:`mrcontrol.members`). Each
block prepares every distinct set of values once (:meth:`~mrcontrol.blocks.Kernel.prepared`) and the
members are stacked (:func:`~mrcontrol.blocks.kernel.stack_members`).

* :func:`plan` reads a loop into a :class:`Plan`; :func:`run_kernels` steps it for many members, the
  recorded outputs kept by :class:`~mrcontrol.records.Records`.
* :func:`loop_response` is ``control.input_output_response`` by the runner with one member, its
  ``control.TimeResponseData`` made by :func:`response_data` (:func:`mrcontrol.simulate` runs it).

The scenario front end (:func:`~mrcontrol.batch.simulate_batch`, :func:`~mrcontrol.batch.batch_response`,
:class:`~mrcontrol.batch.BatchResult`) is :mod:`mrcontrol.batch`.
"""

from __future__ import annotations

import operator
import os
import warnings
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any, Literal, NamedTuple, overload

import control
import numpy as np

from .blocks.kernel import Kernel, check_result, stack_members
from .compiled import CompiledFallbackWarning, NotCompiled, run_compiled
from .control_blocks import lti_kernel, nlsys_kernel
from .errors import ParameterError
from .members import check_bytes, check_initial, check_inputs, check_record, check_times, member_params, short_repr
from .records import Records, signal_gather, signal_reader
from .scheduling import feedthrough_order, output_owners, signal_layout
from .wiring import check_interconnection

if TYPE_CHECKING:
    from numpy.typing import ArrayLike

__all__ = ["ENGINE_ENV", "EXTERNAL", "KERNEL_ENGINES", "default_engine", "Plan", "Run", "plan", "program",
           "recorded", "run_plan", "run_kernels", "loop_response", "response_data", "time_response"]

class _Block(NamedTuple):
    name: str
    kernel: Kernel
    inp: slice      # rows of the subsystem inputs in the interconnection's input list
    out: slice      # rows of its outputs in the output list
    state: slice    # rows of its states in the state vector
    gather: object  # (source rows, gains) when each input has one source, else None (a FixedSum)
    params: dict    # its parameters' values in this loop: the block's, then the loop's params


class Plan(NamedTuple):
    """The execution plan of a diagram: blocks in feedthrough order and the maps to route signals."""

    blocks: tuple        #: _Block records in the order their outputs are computed
    connect_map: object  #: connect_map (subsystem inputs x [subsystem outputs; loop inputs])
    output_map: object   #: output_map (loop outputs x [subsystem outputs; loop inputs; subsystem inputs])
    n_outputs: int       #: the rows of the runner's signal array: subsystem outputs, then loop inputs
    n_inputs: int
    n_states: int
    output_labels: tuple
    params: dict = {}    #: every parameter of the loop with its value (``loop.params`` resolved)
    dt: object = None
    #: the loop's own index of each column of ``connect_map`` (the runner lays its signal rows out in
    #: another order; a sum over several sources keeps the loop's order); None: the loop's order
    columns: object = None
    #: the loop's external inputs, the outputs of its block :data:`EXTERNAL` (rows after the subsystems')
    input_labels: tuple = ()


def _no_kernel(sys):
    return ParameterError(
        f"block {sys.name!r} ({type(sys).__name__}) has no kernel, so the batched runner cannot step it: "
        "build it from its output and update functions with mrcontrol.Kernel and mrcontrol.io_block (see "
        "examples/coil_lag.py), or run the loop with control.input_output_response")


def plan(loop: control.InterconnectedSystem, kernels: Mapping[str, Kernel] | None = None) -> Plan:
    """Read a ``control.InterconnectedSystem`` into a :class:`Plan`.

    Parameters
    ----------
    loop : control.InterconnectedSystem
        A diagram whose subsystems are kernel-backed blocks or python-control's own
        (:mod:`mrcontrol.control_blocks`). Its external inputs, if any, become a source block
        (:data:`EXTERNAL`) whose outputs the run's ``inputs`` give.
    kernels : dict, optional
        Subsystem name → :class:`~mrcontrol.blocks.Kernel` to run instead of the attached one.
        Default: each subsystem's own ``sys.kernel``.

    Raises
    ------
    AlgebraicLoopError
        If direct-feedthrough blocks form a cycle.
    ParameterError
        If a subsystem has no kernel.
    """
    check_interconnection(loop)
    if kernels is not None and not isinstance(kernels, Mapping):
        raise ParameterError(f"kernels = {kernels!r}: must be a dict of subsystem name → mrcontrol.Kernel")
    kernels = dict(kernels or {})
    recs, resolved = [], {}
    i_in = i_out = i_x = 0
    for sys in loop.syslist:
        k = _kernel(sys, kernels)
        inp = slice(i_in, i_in + sys.ninputs)
        values = {**k.params, **getattr(sys, "params", {}), **loop.params}       # python-control's order
        own = {n: values[n] for n in k.params}
        resolved.update(own)
        recs.append(_Block(sys.name, k, inp, slice(i_out, i_out + sys.noutputs),
                           slice(i_x, i_x + sys.nstates), None, own))
        i_in, i_out, i_x = i_in + sys.ninputs, i_out + sys.noutputs, i_x + sys.nstates
    cm, om = np.asarray(loop.connect_map), np.asarray(loop.output_map)      # python-control's float maps
    if loop.ninputs:                  # the loop's inputs: the rows after the subsystems' outputs
        n_u = loop.ninputs
        recs.append(_Block(EXTERNAL, Kernel(inputs=(), outputs=tuple(loop.input_labels), states=(),
                                            output=_external, direct=()),
                           slice(i_in, i_in), slice(i_out, i_out + n_u), slice(i_x, i_x), None, {}))
        cm = np.hstack([cm, np.asarray(loop.input_map)])
        om = np.hstack([om[:, :i_out], np.zeros((om.shape[0], n_u)), om[:, i_out:]])
        i_out += n_u
    recs = [r._replace(gather=signal_gather(cm[r.inp])) for r in recs]
    order = feedthrough_order([r.kernel.direct_inputs() for r in recs], [r.inp for r in recs],
                              [r.out for r in recs], cm, [r.name for r in recs])
    return Plan(tuple(recs[j] for j in order), cm, om, i_out, i_in, i_x,
                tuple(loop.output_labels), {**resolved, **loop.params}, loop.dt,
                input_labels=tuple(loop.input_labels))


#: The name of the source block that gives a loop's external inputs in its :class:`Plan`.
EXTERNAL = "(external inputs)"


def _external(t, x, u, p):
    # the external inputs' block: the runner writes the run's inputs into its rows (never called)
    raise ParameterError("the external inputs' block has no output function: the runner gives its rows")


def _kernel(sys, kernels):
    # the kernel the runner steps for subsystem ``sys``: given, attached, or python-control's own block's
    k = kernels.get(sys.name, getattr(sys, "kernel", None))
    if k is None and isinstance(sys, control.StateSpace):
        k = lti_kernel(sys)                       # python-control's LTI blocks: matrix products
    elif k is None and type(sys) is control.NonlinearIOSystem:
        k = nlsys_kernel(sys)                     # a user's nlsys: its own functions
    if k is None:
        raise _no_kernel(sys)
    if not isinstance(k, Kernel) or k.output is None:
        raise ParameterError(f"kernel of {sys.name!r} = {k!r}: must be a mrcontrol.Kernel with an output "
                             "function")
    if (len(k.inputs), len(k.outputs), len(k.states)) != (sys.ninputs, sys.noutputs, sys.nstates):
        raise ParameterError(f"kernel of {sys.name!r} does not match the subsystem's signal counts")
    if sys.name == EXTERNAL:
        raise ParameterError(f"subsystem name {sys.name!r} is the runner's own for the loop's inputs; rename it")
    return k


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



@overload
def run_kernels(plan_: Plan, x0: ArrayLike, times: ArrayLike, record: Sequence[str] | None = ...,
                params: Sequence[Mapping[str, Any]] | None = ...,
                finite: Literal[False] = ..., inputs: ArrayLike | None = ...,
                engine: str | None = ...) -> dict[str, np.ndarray]: ...
@overload
def run_kernels(plan_: Plan, x0: ArrayLike, times: ArrayLike, record: Sequence[str] | None = ...,
                params: Sequence[Mapping[str, Any]] | None = ..., *,
                finite: Literal[True], inputs: ArrayLike | None = ...,
                engine: str | None = ...) -> tuple[dict[str, np.ndarray], np.ndarray]: ...
@overload
def run_kernels(plan_: Plan, x0: ArrayLike, times: ArrayLike, record: Sequence[str] | None = ...,
                params: Sequence[Mapping[str, Any]] | None = ...,
                finite: bool = ..., inputs: ArrayLike | None = ..., engine: str | None = ...
                ) -> dict[str, np.ndarray] | tuple[dict[str, np.ndarray], np.ndarray]: ...
def run_kernels(plan_: Plan, x0: ArrayLike, times: ArrayLike, record: Sequence[str] | None = None,
                params: Sequence[Mapping[str, Any]] | None = None, finite: bool = False,
                inputs: ArrayLike | None = None,
                engine: str | None = None) -> dict[str, np.ndarray] | tuple[dict[str, np.ndarray], np.ndarray]:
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
    inputs : array_like, optional
        The loop's external inputs, as :func:`~mrcontrol.members.check_inputs` reads them: shared, or
        (n_inputs, B, n_t) one series per member. Default: zeros.
    engine : {"numpy", "compiled"}, optional
        The engine (:func:`run_plan`): "compiled" needs numba and falls back to numpy for a block
        numba does not compile.

    Returns
    -------
    dict
        Output base name → array (n_axes, B, n_t), like :func:`mrcontrol.single_run.signal` per member.
        A signal of a source that every member shares (the desired path ``p_d``, say: no inputs, no
        states, the same parameter values) is recorded once and given as a read-only broadcast view.
        With ``finite``, the pair ``(dict, ndarray of shape (B,))``.
    """
    if not isinstance(plan_, Plan):
        raise ParameterError(f"run_kernels(plan_={type(plan_).__name__}): expected a Plan (mrcontrol.plan(loop))")
    x0 = check_initial(x0, plan_, (2,), finite=False)
    times = check_times(plan_, times, discrete=False)
    if params is not None and (isinstance(params, (str, bytes, Mapping)) or not hasattr(params, "__len__")
                               or not all(isinstance(m, Mapping) for m in params)):
        raise ParameterError(f"params = {short_repr(params)}: must be a list of dicts, one per member")
    u = None if inputs is None else check_inputs(inputs, plan_.input_labels, len(times))
    run = run_plan(plan_, x0, times, *recorded(plan_, record), params, u, engine)
    return (run.signals, run.finite) if finite else run.signals


def recorded(plan_: Plan, record: Sequence[str] | None) -> tuple[list[str], list[int], list[int]]:
    """The recorded signals: their base names, their rows of the output map in order, each one's row count.

    Parameters
    ----------
    plan_ : Plan
    record : sequence of str or None
        Base names of loop outputs to keep (None: all, sorted).

    Raises
    ------
    ParameterError
        For an empty ``record`` or a name that is not a loop output.
    """
    bases = [lab.split("[")[0] for lab in plan_.output_labels]
    keep = sorted(set(bases)) if record is None else check_record(record, empty=False)
    rows = {b: [i for i, lab in enumerate(bases) if lab == b] for b in keep}
    for b, r in rows.items():
        if not r:
            raise ParameterError(f"record: {b!r} is not an output of the loop")
    return keep, [i for b in keep for i in rows[b]], [len(rows[b]) for b in keep]


class Run(NamedTuple):
    """What :func:`run_plan` returns."""

    signals: dict             #: recorded base name → (rows, B, n_t)
    finite: np.ndarray        #: per member, the samples before its first non-finite loop output
    states: np.ndarray | None  #: (n_states, B, n_t) before each update, when asked for
    engine: str               #: "numpy", "compiled", or why the compiled engine fell back to numpy


def run_plan(plan_: Plan, x0: np.ndarray, times: np.ndarray, names: Sequence[str], sel: Sequence[int],
             groups: Sequence[int], params: Sequence[Mapping[str, Any]] | None = None,
             inputs: np.ndarray | None = None, engine: str | None = None, states: bool = False) -> Run:
    """Step a plan with the numpy engine, or compiled (:mod:`mrcontrol.compiled`) where asked and able.

    Parameters
    ----------
    plan_ : Plan
    x0 : ndarray, shape (n_states, B)
    times : ndarray, shape (n_t,)
    names : sequence of str
        The recorded signals' base names, one per group.
    sel : sequence of int
        The loop outputs recorded (rows of the output map), in order.
    groups : sequence of int
        Each recorded signal's row count.
    params : list of dict, optional
        One dict of parameter values per member.
    inputs : ndarray, shape (n_inputs, B or 1, n_t), optional
        The loop's external inputs (default zeros).
    engine : {"numpy", "compiled"}, optional
        "compiled" falls back to numpy, saying why in :attr:`Run.engine`, for a block numba does not compile.
        Default: :func:`default_engine`.
    states : bool
        Also keep the states.

    Returns
    -------
    Run
    """
    engine = default_engine() if engine is None else engine
    if engine not in KERNEL_ENGINES:
        raise ParameterError(f"engine = {engine!r}: must be one of {', '.join(map(repr, KERNEL_ENGINES))}")
    used = "numpy"
    if engine == "compiled":
        try:
            blocks, tables = program(plan_, sel, params, times, x0.shape[1], inputs)
            signals, finite, xs = run_compiled(plan_, blocks, tables, x0, times, sel, groups, states)
            return Run(dict(zip(names, signals)), finite, xs, "compiled")
        except NotCompiled as exc:
            used = f"numpy (the compiled engine fell back: {exc})"
            warnings.warn(f"mrcontrol: ran {used}", CompiledFallbackWarning, stacklevel=3)
    take, xs = _step(plan_, x0, times, sel, params, states=states, groups=groups, inputs=inputs)
    return Run({b: take(g) for g, b in enumerate(names)}, take.__self__.finite, xs, used)


#: The engines :func:`run_plan` steps a plan with: numpy (the default) or compiled by numba.
KERNEL_ENGINES = ("numpy", "compiled")
#: The environment variable that chooses the engine of every run not given ``engine=`` (the studies', the
#: CLI's ``--engine``, and a worker process's, which inherits it).
ENGINE_ENV = "MRCONTROL_ENGINE"


def default_engine() -> str:
    """The engine of a run not given ``engine=``: ``$MRCONTROL_ENGINE``, else "numpy".

    Returns
    -------
    str
        One of :data:`KERNEL_ENGINES`.

    Raises
    ------
    ParameterError
        If ``MRCONTROL_ENGINE`` is set to something else (an empty value means unset).

    Examples
    --------
    >>> import os
    >>> os.environ.pop(ENGINE_ENV, None) and None
    >>> default_engine()
    'numpy'
    """
    value = os.environ.get(ENGINE_ENV, "") or "numpy"
    if value not in KERNEL_ENGINES:
        raise ParameterError(f"{ENGINE_ENV} = {short_repr(value)}: must be one of "
                             f"{', '.join(map(repr, KERNEL_ENGINES))} (or unset: numpy)")
    return value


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


def _program(plan_, sel, params, times, B):
    """The blocks that run, with their prepared parameters and input readers; whether each block of the
    plan is a source every member shares (its output, tried at the first time, has one column); and the
    tabulated outputs (rows, (n, n_t)) of the shared sources whose kernels have a ``timeline``."""
    live = _live(plan_, sel)
    blocks, shared, tables = [], [], []
    for rec, on in zip(plan_.blocks, live):
        if rec.kernel.output is _external:            # the loop's inputs: the run gives their rows
            shared.append(False)
            continue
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
            blocks.append((rec, p, signal_reader(rec.gather, plan_.connect_map[rec.inp], plan_.columns)))
    return blocks, shared, _merged(tables)


def program(plan_: Plan, sel: Sequence[int], params: Sequence[Mapping[str, Any]] | None, times: np.ndarray,
            B: int, inputs: np.ndarray | None = None) -> tuple[list[tuple[Any, Any]], list[tuple[slice, np.ndarray]]]:
    """What a run of ``plan_`` steps: the blocks that run, in feedthrough order, each with its prepared
    parameters; and the rows given by tables (the shared sources' tabulated outputs, the loop's inputs).

    Parameters
    ----------
    plan_ : Plan
    sel : sequence of int
        The loop outputs recorded (rows of the output map).
    params : list of dict, optional
        One dict of parameter values per member.
    times : ndarray, shape (n_t,)
    B : int
        Members.
    inputs : ndarray, shape (n_inputs, B or 1, n_t), optional
        The loop's external inputs (default zeros).

    Returns
    -------
    (list of (block record, p), list of (rows, table of shape (n_t, rows, 1 or B)))
    """
    blocks, _, tables = _program(plan_, sel, params, times, B)
    return [(rec, p) for rec, p, _ in blocks], tables + _external_rows(plan_, inputs, len(times), B)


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
        blocks.append(rec._replace(out=out, gather=signal_gather(cm[rec.inp])))
    om = plan_.output_map
    om = np.concatenate([om[:, :plan_.n_outputs][:, perm], om[:, plan_.n_outputs:]], axis=1)
    columns = perm if plan_.columns is None else np.asarray(plan_.columns)[perm]
    return plan_._replace(blocks=tuple(blocks), connect_map=cm, output_map=om, columns=columns)


def _step(plan_, x0, times, sel, params, states=False, groups=None, inputs=None):
    """Step the loop; returns ``take`` (recorded signal g as (rows, B, n_t), ``groups`` its row counts, one
    signal by default; see :class:`~mrcontrol.records.Records`)
    and, with ``states``, the states (n_states, B, n_t) at each sample time, before its update (as
    ``control.input_output_response`` records them).

    Each block's output rows are written into one signal array ``Y`` in feedthrough order; its inputs are
    views of ``Y`` where the connection map allows (an output without direct feedthrough gets zeros).
    States are held per block and replaced, not copied, at each update. Blocks whose outputs nothing
    reads (and that have no states) do not run. ``inputs`` (n_inputs, B or 1, n_t) are the loop's
    external inputs (default zeros), written into the rows of the block :data:`EXTERNAL` at each time.
    """
    x0 = np.array(x0, dtype=float)
    plan_ = _laid_out(plan_)
    B, n_t = x0.shape[1], len(times)
    if params is not None and len(params) != B:
        raise ParameterError(f"params: {len(params)} members, but x0 has {B} columns")
    check_bytes(B, n_t, len(sel) + (plan_.n_states if states else 0))
    blocks, shared, tables = _program(plan_, sel, params, times, B)
    tables += _external_rows(plan_, inputs, n_t, B)
    rec_ = Records(plan_, sel, shared, B, n_t, [len(sel)] if groups is None else groups)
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


def _external_rows(plan_, inputs, n_t, B):
    # the loop's inputs as a table (rows, (n_t, n_inputs, B or 1)) for the runner to write at each time
    ext = [rec.out for rec in plan_.blocks if rec.kernel.output is _external]
    if not ext:
        return []
    n_u = ext[0].stop - ext[0].start
    u = np.zeros((n_u, 1, n_t)) if inputs is None else np.asarray(inputs, dtype=float)
    if u.shape[0] != n_u or u.shape[1] not in (1, B) or u.shape[2] != n_t:
        raise ParameterError(f"inputs of shape {u.shape}: expected ({n_u}, {B} or 1, {n_t}), the loop's inputs "
                             "for each member at each time")
    return [(ext[0], np.ascontiguousarray(u.transpose(2, 0, 1)))]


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


def loop_response(loop: control.InterconnectedSystem, timepts: ArrayLike, initial_state: ArrayLike,
                  params: Mapping[str, Any] | None = None, inputs: ArrayLike | None = None,
                  engine: str | None = None) -> control.TimeResponseData:
    """``control.input_output_response(loop, timepts, inputs, initial_state, params=params)``, by the batched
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
    inputs : array_like, optional
        The loop's external inputs, as ``control.input_output_response`` takes them. Default: zeros.
    engine : {"numpy", "compiled"}, optional
        As :func:`run_plan` (the compiled engine to within 1e-12 relative, not bit for bit).

    Returns
    -------
    control.TimeResponseData
        Outputs and states with the loop's labels; ``.plot()`` draws them.

    Raises
    ------
    UnknownKeyError, ParameterError
        As :func:`~mrcontrol.batch.batch_response`.
    """
    plan_ = plan(loop)
    x0 = check_initial(initial_state, plan_, (1,))
    members, _ = member_params(params, 1, plan_.params)
    t = check_times(plan_, timepts)
    n_y = len(plan_.output_labels)
    u = check_inputs(0.0 if inputs is None else inputs, plan_.input_labels, len(t))
    if u.shape[1] != 1:
        raise ParameterError(f"inputs of shape {u.shape}: one run takes ({u.shape[0]}, {len(t)}); "
                             "mrcontrol.batch_response takes one series per member")
    run = run_plan(plan_, x0[:, None], t, ["y"], list(range(n_y)), [n_y], members, u, engine, states=True)
    xs: Any = run.states
    return response_data(loop, t, np.array(run.signals["y"][:, 0]), xs[:, 0], u[:, 0], params=params)



def response_data(loop: control.InputOutputSystem, time: np.ndarray, outputs: np.ndarray, states: np.ndarray,
                  inputs: np.ndarray | None = None,
                  params: Mapping[str, Any] | None = None) -> control.TimeResponseData:
    """A ``control.TimeResponseData`` of ``loop`` made as ``control.input_output_response`` makes it.

    Parameters
    ----------
    loop : control.InputOutputSystem
        The system whose labels and name the response carries.
    time : ndarray, shape (n_t,)
    outputs : ndarray, shape (n_outputs, n_t)
    states : ndarray, shape (n_states, n_t)
    inputs : ndarray, shape (n_inputs, n_t), optional
        Default: zeros (a closed loop has no inputs).
    params : dict, optional
        The parameters the run was given.
    """
    if not isinstance(loop, control.InputOutputSystem):
        raise ParameterError(f"response_data(loop={type(loop).__name__}): must be a control.InputOutputSystem")
    inputs = np.zeros((loop.ninputs, len(time))) if inputs is None else inputs
    return time_response(time, outputs, states, inputs, params, loop.issiso(), loop.output_labels,
                         loop.input_labels, loop.state_labels, loop.name)


def time_response(time: np.ndarray, y: np.ndarray, x: np.ndarray, u: np.ndarray, params: Mapping[str, Any] | None,
                  issiso: bool, output_labels: Sequence[str], input_labels: Sequence[str],
                  state_labels: Sequence[str], name: str) -> control.TimeResponseData:
    """A ``control.TimeResponseData`` with the fields ``control.input_output_response`` gives it.

    Parameters
    ----------
    time : ndarray, shape (n_t,)
        Sample times, s.
    y, x, u : ndarray
        Outputs (n_outputs, n_t), states (n_states, n_t) and inputs (n_inputs, n_t).
    params : dict or None
        The parameters the run was given.
    issiso : bool
        Whether the system has one input and one output.
    output_labels, input_labels, state_labels : sequence of str
        The system's signal labels.
    name : str
        The system's name (the response's ``sysname`` and title).
    """
    return control.TimeResponseData(
        time, y, x, u, params=params, issiso=issiso, output_labels=output_labels, input_labels=input_labels,
        state_labels=state_labels, sysname=name, title="Input/output response for " + name, transpose=False,
        return_x=False, squeeze=None, success=True, message=None)
