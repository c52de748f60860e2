"""Many simulations at once: scenarios and closed diagrams run as members of one batch.

The generic engine, which steps the kernels of an interconnected diagram over a batch of members, is
:mod:`mrcontrol.engine` (:func:`plan`, :func:`run_kernels`, :func:`loop_response`; their arguments are
read by :mod:`mrcontrol.members`). This module is its front end:

* :func:`batch_response` runs any closed diagram of kernel-backed blocks (a user's too), from initial
  states, with per-member parameters: the batched ``control.input_output_response``.
* :func:`simulate_batch` runs structurally equal scenarios (:func:`structure_key`); each member equals
  :func:`mrcontrol.simulate`.
* :class:`BatchResult` is what both return.

``Plan``, ``plan``, ``run_kernels``, ``loop_response`` and ``check_params`` are importable from here
as before; they live in :mod:`mrcontrol.engine` and :mod:`mrcontrol.members`.
"""

from __future__ import annotations

import itertools
from collections.abc import Iterable, Mapping, Sequence
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np

from . import _io
from ._format import num
from .closed_loop import build_loop, initial_state, scenario_params
from .control_blocks import member_by_member_reason
from .engine import Plan, loop_response, plan, recorded, run_kernels, run_plan
from .errors import ParameterError
from .limits import MAX_MEMBERS
from .members import (
    check_bytes,
    check_initial,
    check_inputs,
    check_members,
    check_params,
    check_record,
    check_times,
    member_params,
    short_repr,
)
from .scenario import Scenario
from .single_run import scenario_metrics

if TYPE_CHECKING:
    import control
    import pandas
    from numpy.typing import ArrayLike

__all__ = ["Plan", "plan", "run_kernels", "BatchResult", "batch_response", "loop_response", "simulate_batch",
           "check_params", "check_scenarios", "structure_key"]

class BatchResult(NamedTuple):
    """What :func:`simulate_batch` and :func:`batch_response` return."""

    time: np.ndarray      #: sample times, s, shape (n_t,)
    signals: dict         #: output base name → array (n_axes, B, n_t); a shared source's is a read-only view
    metrics: dict         #: metric name → array (B,), as ``metrics.json`` per member (empty for batch_response)
    scenarios: list | None       #: the members' scenarios (None for batch_response)
    params: list | None = None   #: each member's parameter values (None: the loop's own for every member)
    #: block name → why its functions ran one member at a time (a python-control ``nlsys`` whose functions
    #: do not broadcast over a trailing member axis: :func:`~mrcontrol.control_blocks.nlsys_kernel`)
    member_by_member: dict = {}
    #: the engine that ran: "numpy", "compiled", or why the compiled engine fell back to numpy
    engine: str = "numpy"

    @property
    def n_members(self) -> int:
        """B, the number of members."""
        return next(iter(self.signals.values())).shape[1]

    def varying(self) -> dict[str, list[Any]]:
        """The parameters whose values differ between members: name → list of B values."""
        if not self.params:
            return {}
        names = list(dict.fromkeys(k for m in self.params for k in m))
        cols = {k: [m.get(k) for m in self.params] for k in names}
        return {k: v for k, v in cols.items() if any(repr(x) != repr(v[0]) for x in v[1:])}

    def summary(self) -> dict[str, np.ndarray]:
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

    def to_records(self) -> list[dict[str, Any]]:
        """One dict per member: its varying parameters, then its metrics (:func:`simulate_batch`) or, for a
        result without metrics (:func:`batch_response`), its :meth:`summary`."""
        vary = self.varying()
        cols = self.metrics or self.summary()
        return [{**{k: v[i] for k, v in vary.items()}, **{k: _scalar(m[i]) for k, m in cols.items()}}
                for i in range(self.n_members)]

    def to_pandas(self, signals: bool = False) -> pandas.DataFrame:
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

    def __repr__(self) -> str:
        t = self.time
        span = f"{num(t[0])}–{num(t[-1])} s"            # both runners refuse an empty time list
        vary = ", ".join(self.varying()) or "none"
        slow = f"; member by member: {', '.join(self.member_by_member)}" if self.member_by_member else ""
        slow += f"; engine {self.engine}" if self.engine != "numpy" else ""
        return (f"<BatchResult {self.n_members} members × {len(t)} samples ({span}); signals "
                f"{', '.join(self.signals)}; {len(self.metrics)} metrics; varying: {vary}{slow}>")

    def _repr_html_(self) -> str | None:
        # Jupyter's rich display: pandas's table where pandas is installed, else the text repr.
        try:
            return self.to_pandas()._repr_html_()
        except ImportError:
            return None


def _slow_blocks(plan_: Plan) -> dict[str, str]:
    """Block name → why it runs one member at a time, for the blocks of ``plan_`` that do.

    Parameters
    ----------
    plan_ : Plan
        A loop's plan (after a run: a run's first step can find that a block's functions do not
        broadcast after all).

    Returns
    -------
    dict of str to str
    """
    return {r.name: why for r in plan_.blocks if (why := member_by_member_reason(r.kernel)) is not None}


def _scalar(v):
    v = np.asarray(v)
    return v.item() if v.ndim == 0 else v.tolist()



def batch_response(loop: control.InterconnectedSystem, timepts: ArrayLike, initial_state: ArrayLike,
                   params: Mapping[str, Any] | Sequence[Mapping[str, Any]] | None = None,
                   record: Sequence[str] | None = None, inputs: ArrayLike | None = None, *,
                   U: ArrayLike | None = None, engine: str | None = None) -> BatchResult:
    """The batched ``control.input_output_response`` of a diagram, one column per member.

    Each member equals ``control.input_output_response(loop, timepts, u, x0, params=member_params)``
    (``tests/test_batch_response.py``, ``tests/test_control_blocks.py``), many times faster.

    Parameters
    ----------
    loop : control.InterconnectedSystem
        A discrete-time diagram: :func:`~mrcontrol.build_loop`, one changed with
        :func:`~mrcontrol.compose.insert_block` or :func:`~mrcontrol.compose.replace_block`, or one wired by
        hand with ``control.interconnect`` of kernel-backed blocks (:func:`~mrcontrol.blocks.io_block`)
        and python-control's own (:mod:`mrcontrol.control_blocks`; a continuous one through
        :func:`~mrcontrol.sampled`).
    timepts : array_like, shape (n_t,)
        Sample times, s, spaced by ``loop.dt``.
    initial_state : array_like, shape (n_states,) or (n_states, B)
        One initial state for every member, or one column per member.
    params : dict or list of dict, optional
        Per-member parameter values: a dict whose list values give one value per member (other values
        are shared), or a list of B dicts. Names must be in ``loop.params``.
    record : sequence of str, optional
        Base names of loop outputs to keep (default all).
    inputs, U : array_like, optional
        The loop's external inputs (``U`` is python-control's other name for them), as
        ``control.input_output_response`` takes them and shared by every member: a number, a list per
        input, an array (n_inputs, n_t); or one series per member, (n_inputs, B, n_t). Default: zeros.
    engine : {"numpy", "compiled"}, optional
        "compiled" compiles the schedule and the kernels with numba (``pip install 'mrcontrol[compiled]'``,
        :mod:`mrcontrol.compiled`); a block numba does not compile makes the run fall back to numpy, and
        :attr:`BatchResult.engine` says which block and why. Default: :func:`~mrcontrol.engine.default_engine`
        (``$MRCONTROL_ENGINE``, else "numpy").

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
    if inputs is not None and U is not None:
        raise ParameterError("inputs and U are the same argument (U is python-control's other name); give one")
    plan_ = plan(loop)
    x0 = check_initial(initial_state, plan_, (1, 2))
    record = None if record is None else check_record(record, empty=False)
    t = check_times(plan_, timepts)
    given = U if inputs is None else inputs
    u = check_inputs(0.0 if given is None else given, plan_.input_labels, len(t))
    cols = x0.shape[1] if x0.ndim == 2 else 0
    if u.shape[1] > 1 and cols and cols != u.shape[1]:
        raise ParameterError(f"inputs: {u.shape[1]} members, but initial_state has {cols} columns")
    members, B = member_params(params, cols or (u.shape[1] if u.shape[1] > 1 else 0), plan_.params)
    x0 = np.broadcast_to(x0[:, None] if x0.ndim == 1 else x0, (plan_.n_states, B))
    run = run_plan(plan_, np.ascontiguousarray(x0), t, *recorded(plan_, record), members, u, engine)
    return BatchResult(t, run.signals, {}, None, members, _slow_blocks(plan_), run.engine)


def structure_key(sc: Scenario) -> tuple[Any, ...]:
    """What scenarios must share to run in one batch: everything but parameter values.

    Parameters
    ----------
    sc : Scenario
        A scenario.

    Returns
    -------
    tuple
        Its axes, sample time, duration, sub-steps, trajectory, flow function, acceleration estimate,
        actuator limit mode, filter placement and vessel axis (point and unit vector as lists); two
        scenarios batch together when their keys are equal.

    Examples
    --------
    >>> from mrcontrol import Scenario
    >>> a = Scenario()
    >>> structure_key(a) == structure_key(a.updated({"controller.Gbar": 0.002}))
    True
    """
    point, unit = sc.geometry
    return (sc.axes, sc.simulation.sample_time, sc.simulation.duration, sc.simulation.substeps,
            sc.trajectory, sc.flow.function, sc.controller.acceleration_estimate, sc.actuator.limit,
            sc.filter.placement, point.tolist(), unit.tolist())


def _check_batch(scenarios):
    if not scenarios:
        raise ParameterError("scenarios = []: need at least one scenario")
    first = structure_key(scenarios[0])
    sim = scenarios[0].simulation
    check_bytes(len(scenarios), sim.n_steps + 1, 3 * scenarios[0].n_axes)   # p, p_d, u_sat at least
    for i, sc in enumerate(scenarios[1:], 1):
        if structure_key(sc) != first:
            raise ParameterError(
                f"scenarios[{i}]: differs from scenarios[0] in structure (axes, sample time, duration, "
                "sub-steps, trajectory, flow function, acceleration estimate, actuator limit mode, "
                "filter placement or vessel axis); batch only members that differ in parameter values")


def check_scenarios(scenarios: Scenario | Iterable[Scenario]) -> list[Scenario]:
    """The members of a batch of scenarios as a list, or refused.

    Parameters
    ----------
    scenarios : Scenario or sequence of Scenario
        One scenario, or a non-empty sequence of structurally equal ones (:func:`structure_key`), at most
        :data:`~mrcontrol.limits.MAX_MEMBERS`.

    Returns
    -------
    list of Scenario

    Raises
    ------
    ParameterError
        For anything but Scenarios, none, too many, structures that differ, or arrays past
        :data:`~mrcontrol.limits.MAX_BATCH_BYTES`.
    """
    if isinstance(scenarios, Scenario):
        return [scenarios]
    if isinstance(scenarios, (str, bytes, Mapping)) or not hasattr(scenarios, "__iter__"):
        raise ParameterError(f"scenarios = {short_repr(scenarios)}: must be a Scenario or a list of them")
    members = list(itertools.islice(scenarios, MAX_MEMBERS + 1))   # empty: refused with the structure checks
    check_members(len(members), "scenarios")
    for i, s in enumerate(members):
        if not isinstance(s, Scenario):
            raise ParameterError(f"scenarios[{i}] = {s!r}: must be a Scenario (read a TOML file with "
                                 "mrcontrol.load_scenario first)")
    _check_batch(members)
    return members




def simulate_batch(scenarios: Scenario | Iterable[Scenario],
                   record: Iterable[str] = ("p", "p_d", "u_sat"), engine: str | None = None) -> BatchResult:
    """Simulate structurally equal scenarios at once; each member equals :func:`mrcontrol.simulate`.

    The loop is built once, from the first scenario; each member's parameter values are its scenario's
    (:func:`~mrcontrol.closed_loop.scenario_params` of ``loop.params``), and its initial state is its own.

    Parameters
    ----------
    scenarios : sequence of Scenario
        They may differ in parameter values (gains, bead, blood, flow, u_max, disturbance, seed, filter
        settings), not in structure.
    record : sequence of str
        Loop outputs to keep (``p``, ``p_d`` and ``u_sat`` are always kept for the metrics).
    engine : {"numpy", "compiled"}, optional
        As :func:`batch_response`; :attr:`BatchResult.engine` says which ran.

    Returns
    -------
    BatchResult

    Raises
    ------
    ParameterError
        If ``scenarios`` holds anything but Scenarios, or ``record`` is not a list of output names.
    """
    scenarios = check_scenarios(scenarios)
    record = check_record(record)
    sc0 = scenarios[0]
    loop = build_loop(sc0)
    plan_ = plan(loop)
    members = [scenario_params(s, plan_.params) for s in scenarios]
    x0 = np.stack([initial_state(s, loop) for s in scenarios], axis=1)
    keep = list(dict.fromkeys(list(record) + ["p", "p_d", "u_sat"]))
    t = sc0.simulation.times
    run = run_plan(plan_, x0, t, *recorded(plan_, keep), members, None, engine)
    sig, n_finite = run.signals, run.finite
    cut = n_finite < len(t)               # simulate cuts a run at its first non-finite output (keeping one sample)
    p = sig["p"] if not cut.any() else np.where(np.arange(len(t)) < np.maximum(n_finite, 1)[:, None], sig["p"], np.nan)
    with np.errstate(all="ignore"):
        metrics = scenario_metrics(scenarios, t, sig["p_d"], p, sig["u_sat"])
    metrics["diverged"], metrics["wall_contact"] = metrics["diverged"] | cut, metrics["wall_contact"] | cut
    return BatchResult(t, sig, metrics, scenarios, members, {}, run.engine)

