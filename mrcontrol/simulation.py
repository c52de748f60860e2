"""One run of the Fig. 3-1 loop through python-control, and the signals and metrics of its response.

:func:`simulate` builds the loop of a scenario (:mod:`mrcontrol.diagram`) and runs it with
:func:`control.input_output_response`; :func:`signal` reads one vector output of a response; and
:func:`scenario_metrics` scores a run, or the members of a batch (:mod:`mrcontrol.batch`), against the
scenario's segments, actuator limit and vessel. For many runs at once use
:func:`mrcontrol.batch.simulate_batch`, which steps the same kernels.
"""

from typing import NamedTuple

import control
import numpy as np

from ._format import num
from .diagram import build_loop, initial_state, loop_outputs
from .errors import ParameterError, UnknownKeyError
from .metrics import compute_metrics
from .scenario import Scenario
from .vessel import wall_clearance

__all__ = ["SimulationResult", "run_summary", "signal", "scenario_metrics", "simulate"]


class SimulationResult(NamedTuple):
    """What :func:`simulate` returns; unpacks as ``response, metrics, scenario``."""

    response: control.TimeResponseData  #: python-control's response; outputs named as :data:`LOOP_OUTPUTS`
    metrics: dict                       #: see :func:`mrcontrol.metrics.compute_metrics`
    scenario: Scenario

    def __repr__(self):
        return f"<SimulationResult {run_summary(self.metrics, self.scenario, len(self.response.time))}>"


def run_summary(metrics, scenario, n_samples):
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
    return (f"{num(scenario.simulation.duration)} s on {', '.join(scenario.axes)} ({n_samples} samples): "
            f"peak |e| {num(metrics['peak_abs_error_mm'])} mm, max |u| {num(metrics['max_abs_u'] * 1e3)} mT/m, "
            f"wall contact {bool(metrics['wall_contact'])}, diverged {bool(metrics['diverged'])}")


def signal(response, name):
    """The rows of a vector output ``name`` of a loop response, shape (n_axes, n_t).

    Parameters
    ----------
    response : control.TimeResponseData
        A response of the loop (outputs labelled ``name[i]``).
    name : str
        A base name of :data:`~mrcontrol.diagram.LOOP_OUTPUTS`, e.g. ``"p"``.

    Raises
    ------
    UnknownKeyError
        If the response has no output of that name.
    """
    labels = list(response.output_labels)
    rows = [i for i, lab in enumerate(labels) if lab.startswith(name + "[")]
    if not rows:
        bases = sorted({lab.split("[")[0] for lab in labels})
        raise UnknownKeyError(f"signal {name!r}: not an output of the response; outputs are {', '.join(bases)}")
    return np.asarray(response.outputs)[rows]


def scenario_metrics(scenarios, t, p_d, p, u_sat):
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
    scs = list(scenarios) if batch else [scenarios]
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


def simulate(scenario=None):
    """Run the closed loop with :func:`control.input_output_response` and compute its metrics.

    A diverging run is reported through ``metrics["diverged"]``, never raised. A run whose signals
    turn non-finite (NaN or inf) cannot go on through python-control: its response holds the finite
    part, the samples before the blow-up, and its metrics are taken over that part.

    Parameters
    ----------
    scenario : Scenario, optional
        Default ``Scenario()``.

    Returns
    -------
    SimulationResult
        Its ``response`` is a ``control.TimeResponseData``; ``response.plot()`` draws every loop output.

    Raises
    ------
    ParameterError
        If ``scenario`` is not a :class:`~mrcontrol.scenario.Scenario` (a file path, say).
    """
    scenario = Scenario() if scenario is None else scenario
    if not isinstance(scenario, Scenario):
        raise ParameterError(f"simulate(scenario={scenario!r}): must be a Scenario (read a TOML file with "
                             "mrcontrol.load_scenario first)")
    loop = build_loop(scenario)
    t = scenario.simulation.times
    x0 = initial_state(scenario, loop)
    with np.errstate(all="ignore"):
        resp, finite = _response(scenario, loop, t, x0)
        metrics = scenario_metrics(scenario, resp.time, signal(resp, "p_d"), signal(resp, "p"),
                                   signal(resp, "u_sat"))
    if not finite:
        metrics["diverged"] = metrics["wall_contact"] = True
    resp.plot_inputs = False              # the closed loop has no inputs: resp.plot() draws the outputs
    return SimulationResult(resp, metrics, scenario)


def _response(scenario, loop, t, x0):
    # python-control's response, and whether it covers the whole run. A NaN or inf signal makes
    # python-control's feedthrough iteration fail ("algebraic loop detected": NaN never equals
    # itself), so a run that blows up is found with the batched runner and re-run up to that sample.
    try:
        return control.input_output_response(loop, t, 0, x0), True
    except RuntimeError:
        pass
    from .batch import simulate_batch
    signals = simulate_batch([scenario], record=loop_outputs(scenario)).signals
    rows = np.concatenate([signals[s][:, 0] for s in loop_outputs(scenario)])
    n = int(np.argmin(np.all(np.isfinite(rows), axis=0))) if not np.isfinite(rows).all() else len(t) - 1
    while n > 1:               # python-control needs two samples at least
        try:
            return control.input_output_response(loop, t[:n], 0, x0), False
        except RuntimeError:   # a block output that is not a loop output went first
            n -= 1
    return control.TimeResponseData(t[:1], rows[:, :1], issiso=False, output_labels=loop.output_labels,
                                    sysname=loop.name), False
