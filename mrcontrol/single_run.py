"""One run of the Fig. 3-1 loop, and the signals and metrics of its response.

:func:`simulate` builds the loop of a scenario (:mod:`mrcontrol.closed_loop`) and runs it with one of two
engines that give the same bits: the batched kernels with one member (:func:`mrcontrol.engine.loop_response`,
the default) or :func:`control.input_output_response`. :func:`signal` reads one vector output of a
response; and :func:`scenario_metrics` scores a run, or the members of a batch (:mod:`mrcontrol.batch`),
against the scenario's segments, actuator limit and vessel. For many runs at once use
:func:`mrcontrol.batch.simulate_batch`, which steps the same kernels. :func:`response_data` lives in
:mod:`mrcontrol.engine` and is importable from here as before.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, NamedTuple

import control
import numpy as np

from ._format import num
from .closed_loop import build_loop, initial_state
from .engine import default_engine, loop_response, response_data, time_response
from .errors import ParameterError, UnknownKeyError
from .metrics import compute_metrics
from .scenario import Scenario
from .vessel import wall_clearance

if TYPE_CHECKING:
    from numpy.typing import ArrayLike

__all__ = ["ENGINES", "SimulationResult", "finite_part", "response_data", "run_summary", "signal",
           "scenario_metrics", "simulate"]


class SimulationResult(NamedTuple):
    """What :func:`simulate` returns; unpacks as ``response, metrics, scenario``."""

    response: control.TimeResponseData  #: python-control's response; outputs named as :data:`LOOP_OUTPUTS`
    metrics: dict                       #: see :func:`mrcontrol.metrics.compute_metrics`
    scenario: Scenario

    def __repr__(self) -> str:
        return f"<SimulationResult {run_summary(self.metrics, self.scenario, len(self.response.time))}>"


def run_summary(metrics: dict[str, Any], scenario: Scenario, n_samples: int) -> str:
    """One line on a run: its length, axes and headline metrics, numbers to 4 significant digits.

    Parameters
    ----------
    metrics : dict
        The run's metrics (:func:`mrcontrol.metrics.compute_metrics`), scalar values.
    scenario : Scenario
        The run's scenario.
    n_samples : int
        Samples of the run (fewer than the scenario's when a diverged run was cut).

    Examples
    --------
    >>> m = {"peak_abs_error_mm": 0.28748, "max_abs_u": 0.0914, "wall_contact": False, "diverged": False}
    >>> run_summary(m, Scenario(), 2501)
    '5 s on z (2501 samples): peak |e| 0.2875 mm, max |u| 91.4 mT/m, wall contact False, diverged False'
    """
    missing = [k for k in ("peak_abs_error_mm", "max_abs_u", "wall_contact", "diverged")
               if not isinstance(metrics, dict) or k not in metrics]
    if missing or not isinstance(scenario, Scenario):
        raise ParameterError(f"run_summary: needs a run's metrics (missing {', '.join(missing) or 'none'}) and "
                             f"its Scenario (got {type(scenario).__name__})")
    return (f"{num(scenario.simulation.duration)} s on {', '.join(scenario.axes)} ({n_samples} samples): "
            f"peak |e| {num(metrics['peak_abs_error_mm'])} mm, max |u| {num(metrics['max_abs_u'] * 1e3)} mT/m, "
            f"wall contact {bool(metrics['wall_contact'])}, diverged {bool(metrics['diverged'])}")


def signal(response: control.TimeResponseData, name: str) -> np.ndarray:
    """The rows of a vector output ``name`` of a loop response, shape (n_axes, n_t).

    Parameters
    ----------
    response : control.TimeResponseData
        A response of the loop (outputs labelled ``name[i]``).
    name : str
        A base name of :data:`~mrcontrol.closed_loop.LOOP_OUTPUTS`, e.g. ``"p"``.

    Raises
    ------
    UnknownKeyError
        If the response has no output of that name.
    """
    _check_response(response, "signal")
    if not isinstance(name, str):
        raise ParameterError(f"signal(name={name!r}): must be an output's base name (str), e.g. 'p'")
    labels = list(response.output_labels)
    rows = [i for i, lab in enumerate(labels) if lab.startswith(name + "[")]
    if not rows:
        bases = sorted({lab.split("[")[0] for lab in labels})
        raise UnknownKeyError(f"signal {name!r}: not an output of the response; outputs are {', '.join(bases)}")
    return np.asarray(response.outputs)[rows]


def _check_response(response, where):
    # a response by what it has: output labels and outputs (a control.TimeResponseData, or alike)
    if not (hasattr(response, "output_labels") and hasattr(response, "outputs")):
        raise ParameterError(f"{where}(response={type(response).__name__}): must be a control.TimeResponseData, "
                             "e.g. mrcontrol.simulate(scenario).response")


def scenario_metrics(scenarios: Any, t: ArrayLike, p_d: ArrayLike, p: ArrayLike, u_sat: ArrayLike) -> dict[str, Any]:
    """:func:`~mrcontrol.metrics.compute_metrics` with the scenario's segment bounds, limit and vessel.

    Parameters
    ----------
    scenarios : Scenario or sequence of Scenario
        One scenario (arrays of shape ``(n_axes, n_t)``) or the members of a batch (arrays of shape
        ``(n_axes, B, n_t)``).
    t : array_like, shape (n_t,)
        Sample times, s.
    p_d, p : array_like
        Desired and true positions, m.
    u_sat : array_like
        Saturated command, T/m.

    Returns
    -------
    dict
        As :func:`~mrcontrol.metrics.compute_metrics`.
    """
    batch = not isinstance(scenarios, Scenario)
    scs = list(scenarios) if batch and not isinstance(scenarios, (str, bytes)) and hasattr(scenarios, "__iter__") \
        else [scenarios]
    if not scs or not all(isinstance(s, Scenario) for s in scs):
        raise ParameterError(f"scenario_metrics(scenarios={type(scenarios).__name__}): must be a Scenario or a "
                             "non-empty list of them")
    sc0 = scs[0]
    col = (lambda v: np.asarray(v, dtype=float)[:, None]) if batch else (lambda v: v[0])   # noqa: E731
    point, unit = sc0.geometry
    clearance = wall_clearance(p, p_d, col([s.vessel.radius for s in scs]), col([s.bead.radius for s in scs]),
                               point, unit)
    if batch:
        u_max = np.array([s.actuator.limit_value for s in scs])
    else:
        u_max = sc0.actuator.u_max
    return compute_metrics(t, p_d, p, u_sat, sc0.trajectory.boundaries, u_max,
                           norm_limit=sc0.actuator.limit == "norm", clearance=clearance)


#: The engines of :func:`simulate`: the batched kernels with one member, python-control itself, or the
#: batched kernels compiled by numba (:mod:`mrcontrol.compiled`, ``pip install 'mrcontrol[compiled]'``).
ENGINES = ("batched", "python-control", "compiled")


def simulate(scenario: Scenario | None = None, engine: str | None = None) -> SimulationResult:
    """Run the closed loop of a scenario and compute its metrics.

    Both engines run the loop of :func:`~mrcontrol.closed_loop.build_loop` and give the same
    ``control.TimeResponseData``, bit for bit (``tests/test_agreement.py``): the same time points,
    outputs, states and labels. ``"batched"`` steps the blocks' kernels with the batched runner
    (:func:`~mrcontrol.engine.loop_response`, one member), the faster of the two;
    ``"python-control"`` calls :func:`control.input_output_response` (which is itself one pass per
    step on this loop: :mod:`mrcontrol.scheduling`).

    A diverging run is reported through ``metrics["diverged"]``, never raised. A run whose outputs turn
    non-finite (NaN or inf) keeps its finite part, the samples before the first non-finite output, and
    its metrics are taken over that part.

    Parameters
    ----------
    scenario : Scenario, optional
        Default ``Scenario()``.
    engine : {"batched", "python-control", "compiled"}, optional
        Which engine steps the loop. "compiled" needs numba, gives the batched engine's numbers to within
        1e-12 relative, and falls back to it (with a :class:`~mrcontrol.compiled.CompiledFallbackWarning`
        naming the block) where a block does not compile. Default: "compiled" when
        ``$MRCONTROL_ENGINE`` is "compiled" (:func:`~mrcontrol.engine.default_engine`), else "batched".

    Returns
    -------
    SimulationResult
        Its ``response`` is a ``control.TimeResponseData``; ``response.plot()`` draws every loop output.

    Raises
    ------
    ParameterError
        If ``scenario`` is not a :class:`~mrcontrol.scenario.Scenario` (a file path, say), or
        ``engine`` is not one of :data:`ENGINES`.

    Examples
    --------
    >>> sc = Scenario().updated({"simulation.duration": 0.2})
    >>> fast, slow = simulate(sc), simulate(sc, engine="python-control")
    >>> bool((fast.response.outputs == slow.response.outputs).all()), fast.response.states.shape
    (True, (11, 101))
    """
    scenario = Scenario() if scenario is None else scenario
    if not isinstance(scenario, Scenario):
        raise ParameterError(f"simulate(scenario={scenario!r}): must be a Scenario (read a TOML file with "
                             "mrcontrol.load_scenario first)")
    if engine is None:
        engine = "compiled" if default_engine() == "compiled" else "batched"
    if engine not in ENGINES:
        raise ParameterError(f"simulate(engine={engine!r}): must be one of {', '.join(map(repr, ENGINES))}")
    loop = build_loop(scenario)
    t = scenario.simulation.times
    x0 = initial_state(scenario, loop)
    with np.errstate(all="ignore"):
        if engine in ("batched", "compiled"):
            resp = loop_response(loop, t, x0, engine="numpy" if engine == "batched" else "compiled")
        else:
            resp = control.input_output_response(loop, t, 0, x0)
        resp, finite = finite_part(resp)
        metrics = scenario_metrics(scenario, resp.time, signal(resp, "p_d"), signal(resp, "p"),
                                   signal(resp, "u_sat"))
    if not finite:
        metrics["diverged"] = metrics["wall_contact"] = True
    resp.plot_inputs = False              # the closed loop has no inputs: resp.plot() draws the outputs
    return SimulationResult(resp, metrics, scenario)


def finite_part(resp: control.TimeResponseData) -> tuple[control.TimeResponseData, bool]:
    """The samples of a response before its first non-finite output (at least one), and whether that
    is all of them.

    Parameters
    ----------
    resp : control.TimeResponseData
        A loop response (no inputs).

    Returns
    -------
    (control.TimeResponseData, bool)
        ``resp`` itself and True when every output is finite.
    """
    _check_response(resp, "finite_part")
    y = np.asarray(resp.outputs).reshape(len(resp.output_labels), -1)
    ok = np.all(np.isfinite(y), axis=0)
    if ok.all():
        return resp, True
    n = max(int(np.argmin(ok)), 1)
    x, u = np.asarray(resp.states)[..., :n], np.asarray(resp.inputs)[..., :n]
    cut = time_response(resp.time[:n], y[:, :n], x, u, resp.params, resp.issiso,
                         resp.output_labels, resp.input_labels, resp.state_labels, resp.sysname)
    return cut, False
