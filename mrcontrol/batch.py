"""Many simulations at once: step the kernels of an interconnected diagram over a batch of members.

:func:`control.input_output_response` steps an ``InterconnectedSystem`` one Python call per block and
iteration, hundreds of microseconds per sample. The batched runner reads the same interconnection —
its subsystems and its connection, input and output maps — orders the blocks by direct feedthrough
once (rejecting a real algebraic loop), and then calls every block's own kernel
(:mod:`mrcontrol.blocks`) on arrays whose last axis is the member. There is no second copy of any
block's math: the python-control blocks are adapters around the same kernels.
"""

from typing import NamedTuple

import numpy as np

from .errors import AlgebraicLoopError, ParameterError
from .diagram import build_kernels, build_loop, initial_state
from .simulation import scenario_metrics
from .scenario import Scenario

__all__ = ["Plan", "plan", "run_kernels", "BatchResult", "simulate_batch"]


class _Block(NamedTuple):
    name: str
    kernel: object
    inp: slice      # rows of the subsystem inputs in the interconnection's input list
    out: slice      # rows of its outputs in the output list
    state: slice    # rows of its states in the state vector
    gather: object  # (source rows, gains) when each input has one source, else None


class Plan(NamedTuple):
    """The execution plan of a diagram: blocks in feedthrough order and the maps to route signals."""

    blocks: tuple        #: _Block records in the order their outputs are computed
    connect_map: object  #: the interconnection's connect_map (subsystem inputs x subsystem outputs)
    output_map: object   #: the interconnection's output_map (loop outputs x [outputs; inputs])
    n_outputs: int
    n_inputs: int
    n_states: int
    output_labels: tuple


def plan(loop, kernels=None):
    """Read a ``control.InterconnectedSystem`` into a :class:`Plan`.

    Parameters
    ----------
    loop : control.InterconnectedSystem
        A diagram without external inputs whose subsystems are kernel-backed blocks.
    kernels : dict, optional
        Subsystem name → :class:`~mrcontrol.blocks.Kernel` to run instead of the attached ones (for
        per-member parameters). Default: each subsystem's own ``sys.kernel``.

    Raises
    ------
    AlgebraicLoopError
        If direct-feedthrough blocks form a cycle.
    ParameterError
        If a subsystem has no kernel, or the diagram has external inputs.
    """
    if loop.ninputs:
        raise ParameterError(f"loop has {loop.ninputs} external input(s); the batched runner takes closed diagrams")
    kernels = dict(kernels or {})
    cm = np.asarray(loop.connect_map)                 # python-control's maps are float arrays
    recs = []
    i_in = i_out = i_x = 0
    for sys in loop.syslist:
        k = kernels.get(sys.name, getattr(sys, "kernel", None))
        if k is None:
            raise ParameterError(f"subsystem {sys.name!r} has no kernel; build it with mrcontrol.blocks.io_block")
        if (len(k.inputs), len(k.outputs), len(k.states)) != (sys.ninputs, sys.noutputs, sys.nstates):
            raise ParameterError(f"kernel of {sys.name!r} does not match the subsystem's signal counts")
        inp = slice(i_in, i_in + sys.ninputs)
        gather = _gather(cm[inp])
        recs.append(_Block(sys.name, k, inp, slice(i_out, i_out + sys.noutputs),
                           slice(i_x, i_x + sys.nstates), gather))
        i_in, i_out, i_x = i_in + sys.ninputs, i_out + sys.noutputs, i_x + sys.nstates

    # Order by direct feedthrough: block b depends on a if a direct input of b reads an output of a.
    owner = np.empty(i_out, dtype=int)
    for j, r in enumerate(recs):
        owner[r.out] = j
    deps = []
    for r in recs:
        rows = cm[r.inp][r.kernel.direct_inputs()]
        deps.append({int(owner[c]) for c in np.nonzero(np.any(rows != 0, axis=0))[0]})
    order, done = [], set()
    while len(order) < len(recs):
        ready = [j for j in range(len(recs)) if j not in done and deps[j] <= done]   # a self-loop never is
        if not ready:
            cycle = sorted(recs[j].name for j in range(len(recs)) if j not in done)
            raise AlgebraicLoopError(f"algebraic loop through direct-feedthrough blocks: {', '.join(cycle)}")
        for j in ready:
            order.append(j)
            done.add(j)
    return Plan(tuple(recs[j] for j in order), cm, np.asarray(loop.output_map),
                i_out, i_in, i_x, tuple(loop.output_labels))


def _gather(rows):
    """How to read signals through ``rows`` of a map: a slice, an index array (with gains), or None
    (a general matrix product) when a row sums several sources."""
    if not rows.size or not np.all(np.count_nonzero(rows, axis=1) == 1):
        return None
    src = np.argmax(rows != 0, axis=1)
    gain = rows[np.arange(len(src)), src]
    if np.all(gain == 1.0):
        if np.array_equal(src, np.arange(src[0], src[0] + len(src))):
            return slice(int(src[0]), int(src[0]) + len(src))
        return src
    return (src, gain[:, None])


def _read(gather, matrix, Z):
    if gather is None:
        return matrix @ Z
    if isinstance(gather, tuple):
        return Z[gather[0]] * gather[1]
    return Z[gather]


def _inputs(rec, Y, plan_):
    return _read(rec.gather, plan_.connect_map[rec.inp], Y)


def run_kernels(plan_, x0, times, record=None):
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

    Returns
    -------
    dict
        Output base name → array (n_axes, B, n_t), like :func:`mrcontrol.simulation.signal` per member.
    """
    x = np.array(x0, dtype=float)
    B = x.shape[1]
    labels = plan_.output_labels
    bases = [lab.split("[")[0] for lab in labels]
    keep = sorted(set(bases)) if record is None else list(record)
    rows = {b: [i for i, lab in enumerate(bases) if lab == b] for b in keep}
    for b, r in rows.items():
        if not r:
            raise ParameterError(f"record: {b!r} is not an output of the loop")
    sel = [i for b in keep for i in rows[b]]
    omap = plan_.output_map[sel]
    from_y = _gather(omap[:, :plan_.n_outputs]) if not np.any(omap[:, plan_.n_outputs:]) else None
    out = np.empty((len(sel), B, len(times)))
    Y = np.zeros((plan_.n_outputs, B))
    U = np.zeros((plan_.n_inputs, B))
    stateful = [rec for rec in plan_.blocks if rec.kernel.update is not None]
    with np.errstate(all="ignore"):
        for k, t in enumerate(times):
            for rec in plan_.blocks:
                Y[rec.out] = rec.kernel.output(t, x[rec.state], _inputs(rec, Y, plan_))
            if from_y is not None:
                out[:, :, k] = _read(from_y, None, Y)
            else:
                for rec in plan_.blocks:
                    U[rec.inp] = _inputs(rec, Y, plan_)
                out[:, :, k] = omap @ np.concatenate([Y, U])
            x_new = np.empty_like(x)
            for rec in stateful:
                x_new[rec.state] = rec.kernel.update(t, x[rec.state], _inputs(rec, Y, plan_))
            x = x_new
    result, i = {}, 0
    for b in keep:
        n = len(rows[b])
        result[b] = out[i:i + n]
        i += n
    return result


class BatchResult(NamedTuple):
    """What :func:`simulate_batch` returns."""

    time: np.ndarray      #: sample times, s, shape (n_t,)
    signals: dict         #: output base name → array (n_axes, B, n_t)
    metrics: dict         #: metric name → array (B,), as ``metrics.json`` per member
    scenarios: list


def _members(scenarios):
    # One Scenario, or a non-empty sequence of them; anything else is refused by name.
    if isinstance(scenarios, Scenario):
        return [scenarios]
    if isinstance(scenarios, (str, bytes)) or not hasattr(scenarios, "__iter__"):
        raise ParameterError(f"scenarios = {scenarios!r}: must be a Scenario or a list of them")
    members = list(scenarios)             # an empty list is refused with the structure checks
    for i, s in enumerate(members):
        if not isinstance(s, Scenario):
            raise ParameterError(f"scenarios[{i}] = {s!r}: must be a Scenario (read a TOML file with "
                                 "mrcontrol.load_scenario first)")
    return members


def _record(record):
    # Signal base names; a single string would be split into its characters.
    if isinstance(record, str) or not hasattr(record, "__iter__"):
        raise ParameterError(f"record = {record!r}: must be a list of signal names, e.g. [{record!r}]")
    record = list(record)
    for r in record:
        if not isinstance(r, str):
            raise ParameterError(f"record = {record!r}: must be a list of signal names (strings)")
    return record


def simulate_batch(scenarios, record=("p", "p_d", "u_sat")):
    """Simulate structurally equal scenarios at once; each member equals :func:`mrcontrol.simulate`.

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
    scenarios = _members(scenarios)
    record = _record(record)
    kernels = build_kernels(scenarios)
    sc0 = scenarios[0]
    loop = build_loop(sc0)
    x0 = np.stack([initial_state(s, loop) for s in scenarios], axis=1)
    keep = list(dict.fromkeys(list(record) + ["p", "p_d", "u_sat"]))
    t = sc0.simulation.times
    sig = run_kernels(plan(loop, kernels), x0, t, keep)
    with np.errstate(all="ignore"):
        metrics = scenario_metrics(scenarios, t, sig["p_d"], sig["p"], sig["u_sat"])
    return BatchResult(t, sig, metrics, scenarios)
