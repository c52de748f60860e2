"""The hover operating point: the scenario held still, its trim command by hand, the operating point of
the sampled closed loop (``control.find_operating_point``, judged by the state update) and runs started
from it.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import replace
from typing import TYPE_CHECKING, Any, NamedTuple

import control
import numpy as np
import scipy.linalg

from ...blocks.controller import CONTROLLER_NAME
from ...blocks.kalman import KALMAN_COVARIANCE, KALMAN_NAME, kalman_step, measurement_variance
from ...blocks.kernel import subsystem_labels
from ...blocks.observer import OBSERVER_COVARIANCE, OBSERVER_NAME, observer_input_gain
from ...blocks.physics import drag_force
from ...blocks.plant import PLANT_NAME, PLANT_STATES, plant_constants
from ...blocks.trajectory import Trajectory
from ...closed_loop import build_loop, initial_state, scenario_params
from ...engine import plan, run_kernels
from .common import AnalysisError, scenario_kalman_design

if TYPE_CHECKING:
    from numpy.typing import ArrayLike

    from ...scenario import Scenario

__all__ = ["hover_scenario", "noise_off", "trim_command", "operating_point", "at_trim", "UPDATE_TOLERANCE",
           "find_operating_state", "run_from_operating_point"]


def hover_scenario(scenario: Scenario, position: ArrayLike | None = None, flow_speed: float | None = None,
                   force: float | None = None) -> Scenario:
    """The scenario held at a fixed point: constant p_d, a constant flow and a constant force.

    Parameters
    ----------
    scenario : Scenario
    position : array_like, optional
        Hover point, m (default the trajectory's start).
    flow_speed : float, optional
        Constant flow speed down the vessel, m/s (default the profile's mean).
    force : float, optional
        Disturbance force along z, N, acting from t = 0 (default the scenario's).
    """
    speed = scenario.flow.mean if flow_speed is None else float(flow_speed)
    if not np.isfinite(speed):
        raise AnalysisError(f"flow speed = {speed!r}: an unbounded flow has no operating point")
    p = scenario.trajectory.start if position is None else tuple(np.atleast_1d(position).astype(float))
    f = scenario.disturbance.force if force is None else float(force)
    vessel = scenario.vessel
    if scenario.n_axes > 1:     # the vessel may default to the path's direction: keep it, not the hold's
        point, unit = scenario.geometry
        vessel = replace(vessel, direction=tuple(unit.tolist()), point=tuple(point.tolist()))
    return replace(noise_off(scenario), trajectory=Trajectory(p, ()), vessel=vessel,
                   flow=replace(scenario.flow, mean=speed, amplitude=0.0, function=None),
                   disturbance=replace(scenario.disturbance, force=f, start=0.0))


def noise_off(scenario: Scenario) -> Scenario:
    """The scenario without sensor noise, keeping the Kalman R that the noise spec implied.

    Parameters
    ----------
    scenario : Scenario

    Returns
    -------
    Scenario
    """
    f = scenario.filter
    if f.measurement_variance is None and scenario.sensor.noise != "none":
        f = replace(f, measurement_variance=measurement_variance(scenario.sensor, f))
    return replace(scenario, sensor=replace(scenario.sensor, noise="none"), filter=f)


def trim_command(scenario: Scenario) -> np.ndarray:
    """The command (T/m, per axis) that holds the bead still in a hover scenario, by hand:
    ``V M u = W_a ẑ + F_d(-v_f) - d`` (eq. 3-1 with p̈ = ṗ = 0).

    Parameters
    ----------
    scenario : Scenario
        A hover scenario (see :func:`hover_scenario`).

    Returns
    -------
    ndarray, shape (n_axes,)
    """
    k = plant_constants(scenario.bead, scenario.blood, scenario.up)
    v_f = scenario.flow.mean * scenario.flow_direction
    drag = drag_force(-v_f, k.radius, k.fluid_density, k.viscosity, k.drag_scale)
    d = scenario.disturbance.force * scenario.up
    return (k.weight + drag - d) / k.force_gain


def operating_point(scenario: Scenario,
                    start: ArrayLike | None = None) -> tuple[control.InterconnectedSystem, np.ndarray]:
    """``control.find_operating_point`` of the sampled closed loop of a hover scenario.

    The search starts from the loop's rest state (command 0), not from the answer, or from ``start``
    (a state of the same loop, e.g. the operating point found with other gains). A search from rest that
    stalls is tried once more from the hand-computed trim (:func:`trim_command`; the observer's d̂ at
    -b̄ u), and the answer is judged by the state update either way. Returns
    ``(loop, xeq)`` and raises :class:`AnalysisError` when there is no operating point: a trim beyond
    the actuator limit, or a search that does not converge.

    Parameters
    ----------
    scenario : Scenario
        A hover scenario (see :func:`hover_scenario`).
    start : array_like, optional
        A state of the same loop to start the search from (default the loop's rest state).
    """
    u = trim_command(scenario)
    u_max: Any = scenario.actuator.u_max          # the field is typed object (float or None)
    if u_max is not None:
        size = np.linalg.norm(u) if scenario.actuator.limit == "norm" else np.max(np.abs(u))
        if size > u_max:
            raise AnalysisError(
                f"no operating point: holding the bead needs {size * 1e3:.1f} mT/m, more than "
                f"actuator.u_max = {u_max * 1e3:.1f} mT/m (weight, drag of a {scenario.flow.mean:g} m/s flow "
                f"and the disturbance)")
    loop = build_loop(scenario)
    x0 = initial_state(scenario, loop)
    if scenario.filter.placement in _COVARIANCE:
        x0 = _steady_covariance(scenario, loop, x0)
    if start is not None:
        return loop, find_operating_state(loop, np.asarray(start, dtype=float))
    try:
        return loop, find_operating_state(loop, x0)
    except AnalysisError:                 # from rest it can stall (the observer's d̂ far from its value):
        return loop, find_operating_state(loop, at_trim(scenario, loop, x0, u))    # again from the hand-computed trim


def at_trim(scenario: Scenario, loop: control.InterconnectedSystem, x0: np.ndarray, u: np.ndarray) -> np.ndarray:
    """``x0`` with the commands at the trim ``u`` (T/m, per axis), and the observer's d̂ at -b̄ u.

    Parameters
    ----------
    scenario : Scenario
        The hover scenario of ``loop``.
    loop : control.InterconnectedSystem
        Its closed loop (:func:`~mrcontrol.closed_loop.build_loop`).
    x0 : ndarray, shape (loop.nstates,)
        A state of the loop (not changed).
    u : ndarray, shape (n_axes,)
        The trim command, T/m.

    Returns
    -------
    ndarray, shape (loop.nstates,)
    """
    x = x0.copy()
    n = scenario.n_axes
    names = [(CONTROLLER_NAME, "u1"), (CONTROLLER_NAME, "us1"), (OBSERVER_NAME, "u_prev")]
    for block, base in names:
        labels = subsystem_labels(block, base, n)
        if labels[0] in loop.state_labels:
            i = loop.state_labels.index(labels[0])
            x[i:i + n] = u
    labels = subsystem_labels(OBSERVER_NAME, "d_obs", n)
    if labels[0] in loop.state_labels:
        f, gbar = scenario.filter, scenario.controller.Gbar
        i = loop.state_labels.index(labels[0])
        x[i:i + n] = -np.reshape(observer_input_gain(f.input_gain, gbar), -1) * u
    return x


#: The tolerance of an operating point: each state's update ``x_{k+1} - x_k`` within
#: ``UPDATE_TOLERANCE * max(1, |x_k|)`` in that state's SI unit (|x_k| the smaller of the search's start
#: and end, see ``_tolerance``). It is absolute (1e-8) for the states of order one or below (positions
#: in m, commands in T/m) and relative for the larger ones (an observer's d̂ of order 40, covariance
#: entries up to 1e4 (m/s²)²), whose update cannot come closer to zero than their rounding: a state of
#: 6.1e8 is one unit in the last place, 1.2e-7, off its fixed point.
UPDATE_TOLERANCE = 1e-8


def find_operating_state(loop: control.InterconnectedSystem, x0: np.ndarray,
                         params: Mapping[str, Any] | None = None) -> np.ndarray:
    """The operating point of ``loop`` (with ``params``) searched from ``x0``, or :class:`AnalysisError`.

    It is judged by the state update itself (:data:`UPDATE_TOLERANCE`, scaled per state), not by the
    root finder's flag, whose "converged" means only that its last step was small relative to the state.

    Parameters
    ----------
    loop : control.InterconnectedSystem
        A closed loop (no inputs).
    x0 : ndarray, shape (loop.nstates,)
        Where the search starts.
    params : dict, optional
        python-control's parameters of ``loop``.

    Returns
    -------
    ndarray, shape (loop.nstates,)
    """
    best = _search(loop, x0, params)
    for _ in range(2):                    # a search that stalls near the answer is restarted from there
        if best.ratio <= 1.0 or best.ratio == float("inf"):
            break
        best = min(best, _search(loop, best.state, params, scale=x0), key=lambda r: r.ratio)
    if best.ratio > 1.0:
        raise AnalysisError(f"no operating point found for this scenario: {_unconverged(loop, best)}")
    return best.state


class _Search(NamedTuple):
    ratio: float          #: the largest |update| / its tolerance over the states (<= 1: an operating point)
    state: np.ndarray     #: where the search stopped
    message: str          #: the root finder's own message
    worst: int            #: the state of the largest ratio (-1 for a non-finite update)
    update: float         #: that state's update, in its unit


def _search(loop, x0, params=None, scale=None):
    """One ``find_operating_point`` from ``x0``, judged by the state update there (:class:`_Search`), with
    the tolerance of :func:`_tolerance` from ``scale`` (default ``x0``: the first search's start)."""
    with np.errstate(all="ignore"):
        try:
            res = control.find_operating_point(loop, x0, [], params=params, return_result=True)
            xeq = np.asarray(res.states, dtype=float)
            step = loop._rhs(0.0, xeq, np.zeros(0)) - xeq       # at the params of the search
        except RuntimeError:               # python-control cannot step a NaN state ("algebraic loop")
            return _Search(float("inf"), x0, "the search reached a non-finite state", -1, float("nan"))
    message = " ".join(res.result.message.split())
    if not np.all(np.isfinite(step)):
        return _Search(float("inf"), xeq, message, -1, float("nan"))
    ratio = np.abs(step) / _tolerance(x0 if scale is None else scale, xeq)
    i = int(np.argmax(ratio)) if ratio.size else -1
    return _Search(float(ratio[i]) if ratio.size else 0.0, xeq, message, i, float(step[i]) if ratio.size else 0.0)


def _tolerance(x0, xeq):
    """Per state, :data:`UPDATE_TOLERANCE` times max(1, the smaller of |x| where the search started and where
    it stopped): a search that wanders off to large states is not judged more leniently for it."""
    return UPDATE_TOLERANCE * np.maximum(1.0, np.minimum(np.abs(x0), np.abs(xeq)))


def _unconverged(loop, found):
    """Why ``found`` (a :class:`_Search`) is no operating point, in words."""
    if found.worst < 0:
        return f"the search stopped at a state whose update is not finite (root finder: {found.message!r})"
    i, x = found.worst, float(found.state[found.worst])
    tol = abs(found.update) / found.ratio
    return (f"where the search stopped, state {loop.state_labels[i]} = {x:.4g} still moves by "
            f"{found.update:.4g} per period, more than its tolerance {tol:.4g} (1e-8 × max(1, |x|), |x| the "
            f"smaller of its size at the start and there); the root finder's own verdict, from the size of its "
            f"last step only, was {found.message!r}")


#: The estimator placements: their block and the label of their first covariance state.
_COVARIANCE = {"kalman": (KALMAN_NAME, KALMAN_COVARIANCE[0]), "observer": (OBSERVER_NAME, OBSERVER_COVARIANCE[0])}


def _steady_covariance(scenario, loop, x0):
    """Start the search with the Kalman (or the observer's) covariance at its steady state.

    The covariance entries span 1e-9 m² to 1e2 (m/s²)², far below the root finder's tolerance at the
    small end, so the search alone would accept a covariance that has not converged (or move to a
    spurious root with a negative variance); the Riccati recursion does not depend on the measurements,
    so its fixed point is found here: the prior's from the discrete algebraic Riccati equation
    (``scipy.linalg.solve_discrete_are``), its measurement update, then the recursion iterated from there
    to rounding. The design is the diagram's own (:func:`.common.scenario_kalman_design`), so the search starts
    from the filter that runs.
    """
    kf = scenario_kalman_design(scenario)
    prior = scipy.linalg.solve_discrete_are(kf.F.T, kf.H.T, kf.Q, kf.R)
    gain = prior[:, :1] / (prior[0, 0] + kf.R[0, 0])
    P = prior - gain @ prior[:1, :]
    for _ in range(20000):
        _, P_next = kalman_step(np.zeros(3), P, 0.0, kf.F, kf.Q, kf.R[0, 0])
        if np.allclose(P_next, P, rtol=1e-13, atol=0):
            break
        P = P_next
    x0 = x0.copy()
    n = scenario.n_axes
    block, first = _COVARIANCE[scenario.filter.placement]
    start = loop.state_labels.index(subsystem_labels(block, first, 1)[0])
    x0[start:start + 9 * n] = np.repeat(P.reshape(9, 1), n, axis=1).reshape(-1)
    return x0


def run_from_operating_point(members: Sequence[Scenario], record: Sequence[str],
                             offset: ArrayLike = 0.0) -> dict[str, np.ndarray]:
    """One batched run of structurally equal hover scenarios, every member starting at the operating
    point of the first (found with the noise off) with the bead displaced by ``offset`` (m).

    Parameters
    ----------
    members : sequence of Scenario
    record : tuple of str
        Loop outputs to record.
    offset : float or array_like
        A float displaces every axis by it; an array of shape (n_axes,) or (n_axes, len(members)) is
        the displacement vector (per member).

    Returns the recorded loop outputs, as :func:`mrcontrol.batch.run_kernels`.
    """
    loop, xeq = operating_point(noise_off(members[0]))
    x0 = np.repeat(xeq[:, None], len(members), axis=1)
    rows = [loop.state_labels.index(lab) for lab in subsystem_labels(PLANT_NAME, PLANT_STATES[0], members[0].n_axes)]
    off = np.asarray(offset, dtype=float)
    if off.shape not in ((), (len(rows),), (len(rows), len(members))):
        raise AnalysisError(f"offset of shape {off.shape}: must be a float, ({len(rows)},) or "
                            f"({len(rows)}, {len(members)})")
    x0[rows] += off[:, None] if off.ndim == 1 else off
    plan_ = plan(loop)
    params = [scenario_params(m, plan_.params) for m in members]
    return run_kernels(plan_, x0, members[0].simulation.times, record=record, params=params)
