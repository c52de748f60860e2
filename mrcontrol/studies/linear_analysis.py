"""Linear analysis of the block diagram: desired dynamics, operating points, the sampled closed loop,
the Ḡ stability limit, loop margins and noise paths — on python-control's LTI tools.

**What linearisation does to the TSM term.** The TSM term ``K_tsm |x|^γ sat(λ x)`` behaves like
``K_tsm λ |x|^γ x`` near the sliding manifold, so for γ > 0 its derivative at x = 0 is exactly zero:
the TSM term drops out of the linear model, whose dynamics are those of the TDC law alone. Finite
differences cannot see that (the slope of ``|x|^{1+γ}`` over a step h is ``h^γ``, which vanishes only
slowly), so :func:`linearize_loop` linearises the loop with ``K_tsm = 0`` — the same diagram, with the
derivative the TSM term has at the operating point. The TSM's nonlinear effect must be judged by
simulation. The manifold's integral then feeds nothing back, and states that no other state or output
depends on (that integral, unused differentiator-filter states) are left out of the eigenvalues: their
eigenvalue 1 is not a property of the loop. :func:`linearize` is ``control.linearize`` with those states
removed; a noise path's H2 norm is taken over the states the noise reaches and that reach the output
(:func:`noise_path`), so that no such state, nor an estimator's covariance, puts a mode on the unit
circle into it.

**Margins with more than one axis.** The loop is broken at one command direction at a time, the
others closed (:func:`loop_margins`, :func:`multiaxis_margins`, :data:`MARGIN_DEFINITION`): at each
axis, and along and across the vessel, where the linear loop decouples into its modes. The crossovers
are found on the frequency response (:func:`frequency_margins`), not by ``control.margin``. The
nonlinear check of the Ḡ limit displaces the bead along and across the vessel
(:func:`perturbation_directions`), so that it excites every mode.
"""

from dataclasses import replace
from typing import NamedTuple

import control
import scipy.linalg
import numpy as np

from ..blocks.filters import KALMAN_COVARIANCE, KALMAN_NAME
from ..blocks.controller import CONTROLLER_NAME
from ..blocks.observer import OBSERVER_COVARIANCE, OBSERVER_NAME, observer_input_gain
from ..blocks.kernel import subsystem_labels
from ..blocks.plant import PLANT_NAME, PLANT_STATES
from ..batch import plan, run_kernels
from ..errors import MrcontrolError
from ..blocks.filters import kalman_step, measurement_variance
from ..diagram import _connections, _kalman, build_blocks, build_loop, initial_state, scenario_params
from ..blocks.physics import drag_force
from ..blocks.plant import plant_constants
from ..blocks.trajectory import Trajectory

__all__ = [
    "AnalysisError", "desired_dynamics", "sliding_manifold", "hover_scenario", "trim_command",
    "operating_point", "run_from_operating_point", "linearize_loop", "LinearLoop", "spectral_radius", "gbar_critical",
    "gbar_critical_nonlinear", "perturbation_directions", "open_loop", "MARGIN_DEFINITION", "margin_directions",
    "loop_margins", "multiaxis_margins", "frequency_margins", "noise_input_loop", "noise_path", "linearize",
    "UPDATE_TOLERANCE",
]

#: The finite-difference step of ``control.linearize`` (its default 1e-6 is one-sided and the same for
#: every state: in metres it is large, and ρ at Ḡ = 0.003 came out 0.982743 against 0.982872 from a
#: central difference scaled per state, ``tests/studies/test_linear_analysis_independent.py``). 1e-9
#: agrees with that reference to 2e-7.
LINEARIZE_EPS = 1e-9


class AnalysisError(MrcontrolError, ValueError):
    """The analysis cannot be done for this scenario (no operating point, an unstable loop, …)."""


# --- desired dynamics -----------------------------------------------------------------------------

def desired_dynamics(Kd, Kp):
    """The desired error dynamics s² + K_d s + K_p (eq. 2-9) as a transfer function and its numbers.

    Parameters
    ----------
    Kd : float
        Derivative gain K_d (1/s).
    Kp : float
        Proportional gain K_p (1/s²).

    Returns
    -------
    dict
        ``tf`` = 1 / (s² + K_d s + K_p) (from the TDE error ε to e, eq. 2-18), ``poles``,
        ``natural_frequency`` ω_n = √K_p (rad/s), ``damping_ratio`` ζ = K_d / (2 √K_p) and
        ``settling_time`` (2 %, s, from the step response).

    Examples
    --------
    >>> d = desired_dynamics(20.0, 100.0)          # the thesis's K_d, K_p: a double pole at -10
    >>> d["natural_frequency"], d["damping_ratio"], d["poles"].real.tolist()
    (10.0, 1.0, [-10.0, -10.0])
    """
    tf = control.tf([1.0], [1.0, float(Kd), float(Kp)])
    wn = float(np.sqrt(Kp))
    zeta = float(Kd) / (2.0 * wn) if wn > 0 else float("inf")
    info = control.step_info(tf, SettlingTimeThreshold=0.02)
    return {"tf": tf, "poles": np.sort_complex(control.poles(tf)), "natural_frequency": wn,
            "damping_ratio": zeta, "settling_time": float(info["SettlingTime"])}


def sliding_manifold(Kd, Kp):
    """The sliding variable of eq. 2-20, x = ė + K_d e + K_p ∫e, as the transfer function e → x.

    ``(s² + K_d s + K_p) / s``: its zeros are the desired poles (on x = 0 the error obeys eq. 2-9) and
    the integral gives a pole at 0.

    Parameters
    ----------
    Kd : float
        Derivative gain K_d (1/s).
    Kp : float
        Proportional gain K_p (1/s²).

    Returns
    -------
    control.TransferFunction

    Examples
    --------
    >>> sliding_manifold(20.0, 100.0).num[0][0].tolist(), sliding_manifold(20.0, 100.0).den[0][0].tolist()
    ([1.0, 20.0, 100.0], [1.0, 0.0])
    """
    return control.tf([1.0, float(Kd), float(Kp)], [1.0, 0.0])


# --- operating points -----------------------------------------------------------------------------

def hover_scenario(scenario, position=None, flow_speed=None, force=None):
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
    return replace(_noise_off(scenario), trajectory=Trajectory(p, ()), vessel=vessel,
                   flow=replace(scenario.flow, mean=speed, amplitude=0.0, function=None),
                   disturbance=replace(scenario.disturbance, force=f, start=0.0))


def _noise_off(scenario):
    """The scenario without sensor noise, keeping the Kalman R that the noise spec implied."""
    f = scenario.filter
    if f.measurement_variance is None and scenario.sensor.noise != "none":
        f = replace(f, measurement_variance=measurement_variance(scenario.sensor, f))
    return replace(scenario, sensor=replace(scenario.sensor, noise="none"), filter=f)


def trim_command(scenario):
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


def _tdc_only(scenario):
    return replace(scenario, controller=replace(scenario.controller, Ktsm=0.0))


def operating_point(scenario, start=None):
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
    u_max = scenario.actuator.u_max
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
        return loop, _find(loop, np.asarray(start, dtype=float))
    try:
        return loop, _find(loop, x0)
    except AnalysisError:                 # from rest it can stall (the observer's d̂ far from its value):
        return loop, _find(loop, _at_trim(scenario, loop, x0, u))    # again from the hand-computed trim


def _at_trim(scenario, loop, x0, u):
    """``x0`` with the commands at the trim ``u`` (T/m, per axis), and the observer's d̂ at -b̄ u."""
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


def _find(loop, x0, params=None):
    """The operating point of ``loop`` (with ``params``) searched from ``x0``, or :class:`AnalysisError`.

    It is judged by the state update itself (:data:`UPDATE_TOLERANCE`, scaled per state), not by the
    root finder's flag, whose "converged" means only that its last step was small relative to the state.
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
    to rounding. The design is the diagram's own (``mrcontrol.diagram._kalman``), so the search starts
    from the filter that runs.
    """
    kf = _kalman(scenario)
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


# --- closed-loop linearisation ---------------------------------------------------------------------

class LinearLoop(NamedTuple):
    """The linearised sampled closed loop."""

    sys: control.StateSpace   #: discrete-time, dt = L (all states)
    xeq: np.ndarray           #: operating point of the full loop
    kept: list                #: labels of the states whose eigenvalues count
    eigenvalues: np.ndarray   #: discrete eigenvalues of the kept states
    spectral_radius: float
    continuous_poles: np.ndarray   #: log(z) / L


def _dead_states(A, C):
    """Indices of states nothing depends on (no other state, no output), removed repeatedly."""
    keep = list(range(A.shape[0]))
    changed = True
    while changed:
        changed = False
        for i in list(keep):
            others = [j for j in keep if j != i]
            if not np.any(A[others, i]) and not np.any(C[:, i]):
                keep.remove(i)
                changed = True
    return keep


def linearize(sys, xeq, ueq=None, t=0, params=None, eps=LINEARIZE_EPS, **kwargs):
    """``control.linearize`` of ``sys``, without the states it does not use.

    The signature is python-control's (extra keywords such as ``copy_names`` or ``name`` go to
    ``control.linearize``), except that the finite-difference step defaults to :data:`LINEARIZE_EPS`.
    States that nothing depends on — no other kept state, no output — are removed, repeatedly (a state
    read only by a removed one goes too). In the Fig. 3-1 loop those are the filtered differentiator's
    ``ctrl_zv`` and ``ctrl_za`` when no filter reads them, the sliding manifold's integral when the TSM term
    is off, and the law's last-command states that only feed them. Each has the eigenvalue 1 (it holds
    its value) or 0, so ``control.linearize`` of the loop has a spectral radius of exactly 1 that is no
    property of the loop: the loop's dynamics, and so its stability, are those of the states kept.

    Parameters
    ----------
    sys : control.NonlinearIOSystem
        The system, e.g. :func:`mrcontrol.build_loop` of a scenario (a closed loop has no inputs).
    xeq : array_like
        The state to linearise at, shape (sys.nstates,).
    ueq : array_like, optional
        The input there, shape (sys.ninputs,) (default zeros).
    t : float
        The time, s.
    params : dict, optional
        python-control's parameters of ``sys``.
    eps : float
        The finite-difference step, in each state's unit (python-control's default is 1e-6).
    **kwargs
        Passed to ``control.linearize``.

    Returns
    -------
    control.StateSpace
        The linear system on the states kept, named as in ``sys`` (whatever ``copy_names``); the inputs
        and outputs are those of ``control.linearize``.

    Examples
    --------
    The thesis's hover (Fig. 3-5b gains, Ḡ = 0.001) with the TSM term off (its derivative at the
    manifold is 0; finite differences see ``h^γ`` instead, see :func:`linearize_loop`):

    >>> import numpy as np, control
    >>> from mrcontrol import Scenario
    >>> sc = hover_scenario(Scenario().updated({"controller.Ktsm": 0.0}))
    >>> loop, xeq = operating_point(sc)
    >>> plain = control.linearize(loop, xeq, [])          # python-control: all 11 states
    >>> lin = linearize(loop, xeq, [])
    >>> plain.nstates, round(float(np.max(np.abs(plain.poles()))), 4)
    (11, 1.0)
    >>> lin.nstates, round(float(np.max(np.abs(lin.poles()))), 4)
    (6, 0.9861)
    >>> sorted(set(loop.state_labels) - set(lin.state_labels))
    ['ctrl_a1[0]', 'ctrl_integral[0]', 'ctrl_us1[0]', 'ctrl_za[0]', 'ctrl_zv[0]']

    The spectral radius of the plain linearisation, 1.0, is that of ``ctrl_integral``, ``ctrl_zv`` and
    ``ctrl_za``; 0.9861 is the loop's (:func:`linearize_loop` gives the same).
    """
    full = control.linearize(sys, xeq, ueq, t=t, params=params, eps=eps, **kwargs)
    A, B, C, D = (np.asarray(m, dtype=float) for m in (full.A, full.B, full.C, full.D))
    keep = _dead_states(A, C)
    return control.ss(A[np.ix_(keep, keep)], B[keep], C[:, keep], D, full.dt,
                      states=[sys.state_labels[i] for i in keep], inputs=full.input_labels,
                      outputs=full.output_labels, name=full.name)


def linearize_loop(scenario, start=None):
    """``control.linearize`` of the sampled closed loop at its hover operating point.

    Parameters
    ----------
    scenario : Scenario
        A hover scenario (see :func:`hover_scenario`).
    start : array_like, optional
        Where the operating-point search starts (see :func:`operating_point`).

    Returns
    -------
    LinearLoop
    """
    sc = _tdc_only(scenario)
    loop, xeq = operating_point(sc, start)
    return _linear(loop, xeq)


def _linear(loop, xeq, params=None):
    """:class:`LinearLoop` of ``loop`` at ``xeq``, with ``params`` (python-control's)."""
    lin = control.linearize(loop, xeq, [], params=params, eps=LINEARIZE_EPS)
    A, C = np.asarray(lin.A), np.asarray(lin.C)
    keep = _dead_states(A, C)
    ev = np.linalg.eigvals(A[np.ix_(keep, keep)])
    L = loop.dt
    with np.errstate(divide="ignore"):
        cpoles = np.log(ev.astype(complex)) / L
    return LinearLoop(lin, xeq, [loop.state_labels[i] for i in keep], ev, float(np.max(np.abs(ev))), cpoles)


def spectral_radius(scenario):
    """Spectral radius of the linearised sampled closed loop (< 1: locally stable).

    Parameters
    ----------
    scenario : Scenario
        A hover scenario (see :func:`hover_scenario`).

    Returns
    -------
    float
    """
    return linearize_loop(scenario).spectral_radius


def gbar_critical(scenario, lo=1e-5, hi=2e-2, tol=1e-7):
    """The smallest Ḡ above which the spectral radius of the linear loop reaches 1 (bisection).

    Returns NaN when the loop is stable over the whole bracket.

    Parameters
    ----------
    scenario : Scenario
        A hover scenario (see :func:`hover_scenario`). Its ``controller.Gbar`` is replaced; an
        observer's default b̄ = 1/Ḡ stays at the scenario's Ḡ.
    lo, hi : float
        The bisection bracket of Ḡ.
    tol : float
        Width of the bracket at which the bisection stops.

    Returns
    -------
    float
    """
    # The loop is built once; each step changes Ḡ through python-control's params. The hover state
    # does not depend on Ḡ (the error is zero there), so every search starts from the one found with
    # the scenario's own gains: far from it, at a large Ḡ, a search from rest may stall.
    sc = _observer_gain_held(_tdc_only(scenario))
    loop, start = operating_point(sc)
    trim = trim_command(sc)

    def rho(g):
        params = {"controller.Gbar": g}
        x0 = _at_trim(replace(sc, controller=replace(sc.controller, Gbar=g)), loop, start, trim)
        return _linear(loop, _find(loop, x0, params), params).spectral_radius

    if rho(lo) >= 1.0:
        raise AnalysisError(f"the loop is unstable already at Gbar = {lo:g}")
    if rho(hi) < 1.0:
        return float("nan")
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if rho(mid) < 1.0 else (lo, mid)
    return 0.5 * (lo + hi)


def _observer_gain_held(sc):
    """An observer's default b̄ = 1/Ḡ fixed at the scenario's Ḡ, so that a Ḡ limit moves the law only
    (the observer's model stays what it was designed with)."""
    f, g = sc.filter, sc.controller.Gbar
    if f.placement != "observer" or f.input_gain is not None or isinstance(g, tuple):
        return sc
    return replace(sc, filter=replace(f, input_gain=1.0 / g))


def perturbation_directions(scenario):
    """Unit displacements that excite every mode of the loop: along and across the vessel.

    With one axis, that axis. With more, the vessel frame of :func:`margin_directions` (along the
    centre line, then across it): the linear loop decouples there, so each displacement excites one
    mode. Displacing all axes equally does not: in a 45° vessel it moves the bead along the vessel only
    and misses the cross-vessel mode, which sees only the drag secant and is the less damped one.

    Parameters
    ----------
    scenario : Scenario
        The scenario (its axes and vessel).

    Returns
    -------
    ndarray, shape (n_directions, n_axes)
    """
    axes, frame = margin_directions(scenario)
    return np.array(list((frame or axes).values()))


def gbar_critical_nonlinear(scenario, gbars, duration=2.0, offset=5e-6, directions=None):
    """The Ḡ limit of the nonlinear sampled loop, from one batched run over a grid of Ḡ.

    Like the linear prediction it is the limit of the TDC law: the TSM term is off (it drops out of the
    linear model; near the manifold its |x|^γ keeps a small chattering that never decays).

    Each member starts at its hover operating point with the bead displaced by ``offset`` (m) along one
    of ``directions`` and runs ``duration`` s; it is unstable when the distance from the hover point over
    the last quarter of the run is still as large as the initial offset (the oscillation did not decay)
    or the run diverges. A Ḡ is unstable when the run along any direction is.

    Parameters
    ----------
    scenario : Scenario
        A hover scenario.
    gbars : array_like
        The Ḡ grid, increasing.
    duration, offset : float
        Run length (s) and displacement (m).
    directions : array_like, optional
        Displacement directions, shape (k, n_axes); default :func:`perturbation_directions`.

    Returns
    -------
    gbar_limit : float
        The first unstable Ḡ of the grid, interpolated halfway to the last stable one (NaN if none).
    growth : ndarray
        Largest distance over the last quarter divided by the offset, per Ḡ (the largest over the
        directions).
    """
    gbars = np.asarray(gbars, dtype=float)
    sc = _tdc_only(replace(scenario, simulation=replace(scenario.simulation, duration=duration)))
    dirs = perturbation_directions(sc) if directions is None else np.array(
        [_unit(d, sc.n_axes) for d in np.atleast_2d(np.asarray(directions, dtype=float))])
    members = [replace(sc, controller=replace(sc.controller, Gbar=float(g))) for _ in dirs for g in gbars]
    offsets = offset * np.repeat(dirs.T, gbars.size, axis=1)                      # (n_axes, B)
    out = run_from_operating_point(members, ("p",), offset=offsets)
    rel = out["p"] - np.asarray(sc.trajectory.start)[:, None, None]
    with np.errstate(all="ignore"):                   # a diverged member's inf - inf is a NaN, judged below
        dev = np.sqrt(np.sum(rel * rel, axis=0))                                  # (B, n_t)
    # not np.nanmax: it warns on a member that is NaN throughout, which is marked unstable here anyway
    q4 = np.max(np.where(np.isnan(dev), -np.inf, dev)[:, 3 * dev.shape[-1] // 4:], axis=-1)
    growth = np.where(np.all(np.isfinite(dev), axis=-1), q4 / offset, np.inf)
    growth = np.max(growth.reshape(len(dirs), gbars.size), axis=0)
    unstable = ~(growth < 1.0)
    if not unstable.any():
        return float("nan"), growth
    j = int(np.argmax(unstable))
    return (float(gbars[j]) if j == 0 else 0.5 * float(gbars[j - 1] + gbars[j])), growth


def run_from_operating_point(members, record, offset=0.0):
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
    loop, xeq = operating_point(_noise_off(members[0]))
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


# --- loop margins and noise paths ------------------------------------------------------------------

#: How the margins of a loop with more than one axis are defined (written into analysis.md).
MARGIN_DEFINITION = (
    "Each margin is that of the loop broken at one command direction, with the commands along every "
    "other direction of an orthonormal frame closed: L(z) = -du_sat/du_in for an input u_in along that "
    "direction only. 'axes' breaks the command of one axis with the other axes closed; 'vessel_frame' "
    "breaks it along the vessel and across it, where the linear loop decouples (identical gains on every "
    "axis: the drag's Jacobian has its eigenvectors along and across the flow, the weight is constant), "
    "so those are the margins of the loop's own modes. The gain margin is the smallest factor k > 1 for "
    "which k L(e^{jωL}) = -1 at some 0 < ω ≤ π/L; since Ḡ scales every command, Ḡ times the smallest "
    "gain margin of the vessel frame is the critical Ḡ. The phase margin is 180° + arg L at the gain "
    "crossover |L| = 1, in (-180°, 180°] (the smallest in magnitude if |L| crosses 1 more than once); "
    "where |L| never crosses 1 there is no gain crossover and no phase margin (null in the JSON). "
    "'smallest' is the smallest over all the breaks listed.")


def open_loop(scenario):
    """The diagram broken at the actuator input: input ``u_in[i]`` drives the plant, output ``u_sat[i]``
    is what the loop would feed back. Built with ``control.interconnect`` from the same blocks and
    signal names as :func:`~mrcontrol.diagram.build_loop`.

    Parameters
    ----------
    scenario : Scenario
        A hover scenario; the TSM term is switched off, as in :func:`linearize_loop`.

    Returns
    -------
    control.InterconnectedSystem
    """
    sc = _tdc_only(scenario)
    blocks = build_blocks(sc)
    conns = [c for c in _connections(sc.filter.placement) if c[0] != "plant.u"]
    n = sc.n_axes
    return control.interconnect(
        list(blocks.values()), connections=conns, inplist=["plant.u"], check_unused=False,
        inputs=[f"u_in[{i}]" for i in range(n)], outlist=["sat.u_sat", "plant.p"],
        outputs=[f"u_sat[{i}]" for i in range(n)] + [f"p[{i}]" for i in range(n)], name="open_loop")


def _open_loop_linear(scenario):
    """``control.linearize`` of :func:`open_loop` at the hover operating point (MIMO ``u_in → u_sat, p``)."""
    sc = _tdc_only(scenario)
    _, xeq = operating_point(sc)
    # The open loop's states are the closed loop's, in the same subsystem order.
    return control.linearize(open_loop(sc), xeq, trim_command(sc), eps=LINEARIZE_EPS)


def margin_directions(scenario):
    """The command directions the loop is broken at: each axis, and (two or more axes) the vessel frame.

    Parameters
    ----------
    scenario : Scenario
        The scenario (its axes and vessel).

    Returns
    -------
    axes, vessel_frame : dict
        Name → unit vector, shape (n_axes,): ``{"x": e_x, …}`` and ``{"along": up the vessel,
        "across": …}`` (``"across 1"``, ``"across 2"`` with three axes; empty with one axis).

    Examples
    --------
    >>> from mrcontrol import Scenario
    >>> margin_directions(Scenario())                  # one axis: that axis, no vessel frame
    ({'z': array([1.])}, {})
    """
    n = scenario.n_axes
    axes = {a: np.eye(n)[i] for i, a in enumerate(scenario.axes)}
    if n == 1:
        return axes, {}
    unit = scenario.geometry[1]
    q, _ = np.linalg.qr(np.column_stack([unit, np.eye(n)]))
    q = q[:, :n] * np.sign(q[:, 0] @ unit)                 # the first column is +unit
    names = ["across"] if n == 2 else [f"across {k}" for k in range(1, n)]
    return axes, {"along": unit, **dict(zip(names, q[:, 1:].T))}


def _broken_at(lin, direction):
    """SISO ``L(z) = -du_sat/du_in`` along ``direction``, the orthogonal command directions closed."""
    n = lin.ninputs
    q, _ = np.linalg.qr(np.column_stack([direction, np.eye(n)]))
    T = np.column_stack([direction, q[:, 1:n]])            # orthonormal, first column the direction
    A, B, C, D = (np.asarray(m, dtype=float) for m in (lin.A, lin.B, lin.C, lin.D))
    G = control.ss(A, B @ T, T.T @ C[:n], T.T @ D[:n] @ T, lin.dt)
    closed = control.feedback(G, np.diag([0.0] + [1.0] * (n - 1)), sign=1)   # u_in = u_sat off channel 0
    return -_reduced(closed, 0, 0)


def loop_margins(scenario, axis=0, direction=None):
    """Gain and phase margins of the loop broken at one command, the other axes closed.

    The loop transfer is ``L(z) = -∂u_sat/∂u_in`` (the loop closes with ``u_in = u_sat``, so with
    python-control's negative-feedback convention ``L`` is minus the open-loop transfer). See
    :data:`MARGIN_DEFINITION`.

    Parameters
    ----------
    scenario : Scenario
        A hover scenario.
    axis : int
        The axis whose command is broken (ignored when ``direction`` is given).
    direction : array_like, optional
        A unit command direction, shape (n_axes,), to break at instead (e.g. across the vessel).

    Returns
    -------
    dict
        ``L`` (discrete SISO StateSpace), ``gain_margin`` (ratio), ``phase_margin`` (deg), ``wg`` (phase
        crossover), ``wp`` (gain crossover, rad/s) — None where there is no crossover —,
        ``gain_reduction_margin``, ``S`` = 1/(1+L), ``T`` = L/(1+L), ``n_axes``.
    """
    lin = _open_loop_linear(scenario)
    n = scenario.n_axes
    d = np.eye(n)[axis] if direction is None else _unit(direction, n)
    return _margin_record(_broken_at(lin, d), n)


def _unit(direction, n):
    d = np.asarray(direction, dtype=float).reshape(-1)
    if d.size != n or not np.all(np.isfinite(d)) or not np.any(d):
        raise AnalysisError(f"direction = {d.tolist()}: must be a finite non-zero vector of {n} value(s)")
    return d / np.linalg.norm(d)


def _margin_record(Lsys, n):
    m = frequency_margins(Lsys)
    S = control.feedback(control.ss([], [], [], [[1.0]], dt=Lsys.dt), Lsys)
    T = control.feedback(Lsys, 1.0)
    return {"L": Lsys, "gain_margin": m["gain_margin"], "phase_margin": m["phase_margin_deg"],
            "wg": m["phase_crossover_rad_s"], "wp": m["gain_crossover_rad_s"],
            "gain_reduction_margin": m["gain_reduction_margin"], "S": S, "T": T, "n_axes": n}


def multiaxis_margins(scenario):
    """The margins of every break point of :func:`margin_directions`, and the smallest.

    Parameters
    ----------
    scenario : Scenario
        A hover scenario (see :func:`hover_scenario`).

    Returns
    -------
    dict
        ``definition`` (:data:`MARGIN_DEFINITION`), ``axes`` and ``vessel_frame`` (name → the dict of
        :func:`frequency_margins`, the vessel frame's with its ``direction``), ``smallest``
        (``gain_margin`` with its ``gain_margin_at`` and ``phase_crossover_rad_s``, ``phase_margin_deg``
        with its ``phase_margin_at`` and ``gain_crossover_rad_s``) and ``_systems`` (name → L).
    """
    lin = _open_loop_linear(scenario)
    axes, frame = margin_directions(scenario)
    out = {"definition": MARGIN_DEFINITION, "axes": {}, "vessel_frame": {}, "_systems": {}}
    for group, dirs in (("axes", axes), ("vessel_frame", frame)):
        for name, d in dirs.items():
            Lsys = _broken_at(lin, d)
            out[group][name] = frequency_margins(Lsys)
            if group == "vessel_frame":
                out[group][name]["direction"] = [float(v) for v in d]
            out["_systems"][f"{group}:{name}"] = Lsys
    out["smallest"] = _smallest({**{f"axis {k}": v for k, v in out["axes"].items()}, **out["vessel_frame"]})
    return out


def _smallest(records):
    """The smallest gain and phase margins over named records (None when none has one)."""
    def pick(key):
        have = {k: v for k, v in records.items() if v[key] is not None}
        return min(have, key=lambda k: have[k][key]) if have else None
    g, p = pick("gain_margin"), pick("phase_margin_deg")
    return {"gain_margin": records[g]["gain_margin"] if g else None, "gain_margin_at": g,
            "phase_crossover_rad_s": records[g]["phase_crossover_rad_s"] if g else None,
            "phase_margin_deg": records[p]["phase_margin_deg"] if p else None, "phase_margin_at": p,
            "gain_crossover_rad_s": records[p]["gain_crossover_rad_s"] if p else None}


def _roots(f, w):
    """The sign changes of ``f`` on the grid ``w``, refined with ``scipy.optimize.brentq``."""
    from scipy.optimize import brentq
    v = f(w)
    idx = np.nonzero(np.sign(v[:-1]) * np.sign(v[1:]) < 0)[0]
    return np.array([brentq(lambda x: float(f(np.array([x]))[0]), w[i], w[i + 1], xtol=1e-13 * w[i],
                            rtol=1e-14) for i in idx])


def frequency_margins(Lsys, n_grid=4000):
    """Gain and phase margins of a discrete SISO loop transfer from its frequency response.

    Every crossover is located on a logarithmic grid from 1e-3 rad/s to the Nyquist frequency π/L and
    refined with ``brentq`` on ``control.frequency_response``; ``π/L`` itself (where ``L(-1)`` is real) is a
    phase crossover when ``L(-1) < 0``. ``control.margin`` is not used: for these loops (a double
    integrator at z = 1, a dozen states) its polynomial method warns and falls back to a coarse grid
    that finds crossovers which are not there.

    Parameters
    ----------
    Lsys : control.StateSpace
        A discrete SISO loop transfer.
    n_grid : int
        Points of the logarithmic frequency grid the crossovers are bracketed on.

    Returns
    -------
    dict
        ``gain_margin`` (smallest k > 1 with k L = -1), ``phase_crossover_rad_s`` (where),
        ``gain_reduction_margin`` (largest k < 1 with k L = -1: the loop is conditionally stable),
        ``phase_margin_deg`` (180° + arg L at the gain crossover, in (-180°, 180°], the smallest in
        magnitude) and ``gain_crossover_rad_s``. Each is None when there is no such crossover.
    """
    w_n = np.pi / Lsys.dt

    def resp(w):
        return np.atleast_1d(np.squeeze(control.frequency_response(Lsys, w).complex))

    w = np.logspace(-3, np.log10(w_n), n_grid)[:-1]
    w180 = [x for x in _roots(lambda x: resp(x).imag, w) if resp(np.array([x]))[0].real < 0]
    if resp(np.array([w_n]))[0].real < 0:
        w180.append(w_n)
    gms = [(float(1.0 / abs(resp(np.array([x]))[0])), float(x)) for x in w180]
    up = min((g for g in gms if g[0] > 1.0), default=(None, None))
    down = max((g for g in gms if g[0] < 1.0), default=(None, None))
    pms = []
    for x in _roots(lambda x: np.abs(resp(x)) - 1.0, w):
        pm = 180.0 + float(np.degrees(np.angle(resp(np.array([x]))[0])))
        pms.append((pm - 360.0 if pm > 180.0 else pm, float(x)))
    pm = min(pms, key=lambda p: abs(p[0]), default=(None, None))
    return {"gain_margin": up[0], "phase_crossover_rad_s": up[1], "gain_reduction_margin": down[0],
            "phase_margin_deg": pm[0], "gain_crossover_rad_s": pm[1]}


def noise_input_loop(scenario):
    """The closed loop with the sensor noise as an input ``n[i]`` (the noise block left out), and its
    hover operating point. Outputs ``u_sat[i]``, ``e[i]``, ``p[i]``. The TSM term is off, as in
    :func:`linearize_loop`.

    Parameters
    ----------
    scenario : Scenario
        A hover scenario; its sensor noise is switched off (the noise becomes the input).

    Returns
    -------
    sys : control.InterconnectedSystem
    xeq : ndarray
        The operating point with ``n = 0``.
    """
    sc = _tdc_only(_noise_off(scenario))
    _, xeq = operating_point(sc)
    blocks = build_blocks(sc)
    conns = [c for c in _connections(sc.filter.placement) if c[0] != "sensor.n"]
    n = sc.n_axes
    sys = control.interconnect(
        [b for name, b in blocks.items() if name != "noise"], connections=conns, inplist=["sensor.n"],
        inputs=[f"n[{i}]" for i in range(n)], outlist=["sat.u_sat", "err.e", "plant.p"],
        outputs=[f"{s}[{i}]" for s in ("u_sat", "e", "p") for i in range(n)], check_unused=False,
        name="noise_path")
    return sys, xeq


def noise_path(scenario, axis=0):
    """Linear transfers from sensor noise ``n`` to the command ``u_sat`` and to the error ``e = p_d - p``.

    Each transfer is a channel to the command (error) of one axis, on the states that channel uses:
    those the noise reaches and that reach the output (:func:`_channel`). The
    rest of the loop — the other axes' filter states, an estimator's covariance, which no measurement
    moves, unused filter states with their eigenvalue 1 — is no part of the transfer and would only put
    a spurious mode on the unit circle into the H2 norm.

    Parameters
    ----------
    scenario : Scenario
        A hover scenario (see :func:`hover_scenario`). Its sensor's noise sets the variance.
    axis : int
        The axis whose noise and outputs are taken, 0 to ``n_axes - 1``.

    Returns
    -------
    dict
        ``to_u``, ``to_e``: discrete SISO StateSpace from that axis's noise to its command and error.
        ``var_u`` ((T/m)²), ``var_e`` (m²): the variance of that axis's command and error under
        independent white noise of the sensor's variance ``noise_variance`` (m²) on every axis, the
        H2 norm ``Σ_k ‖h_k‖²`` of the channel from all the noise inputs (with one axis, that of ``to_u``,
        ``to_e``; with more, the other axes' noise reaches this axis through the drag). It is inf only
        when a mode of the channel itself does not decay. The variance is
        :func:`~mrcontrol.blocks.filters.measurement_variance` of the sensor
        (uniform ±a: a²/3, gaussian: a², no noise: its floor of 1e-12 m²), the value the Kalman filter's
        R defaults to.
    """
    n = scenario.n_axes
    if isinstance(axis, bool) or not isinstance(axis, (int, np.integer)) or not 0 <= axis < n:
        raise AnalysisError(f"axis = {axis!r}: must be an integer from 0 to {n - 1} (the scenario's axes "
                            f"{', '.join(scenario.axes)})")
    sys, xeq = noise_input_loop(scenario)
    lin = control.linearize(sys, xeq, np.zeros(n), eps=LINEARIZE_EPS)
    every = list(range(n))
    var = measurement_variance(scenario.sensor)
    return {"to_u": _channel(lin, axis, [axis]), "to_e": _channel(lin, n + axis, [axis]),
            "var_u": var * _h2(_channel(lin, axis, every)), "var_e": var * _h2(_channel(lin, n + axis, every)),
            "noise_variance": var}


def _reduced(lin, out, inp):
    """The SISO channel ``inp → out`` of a linearisation, without the states nothing depends on."""
    A, B, C, D = (np.asarray(m, dtype=float) for m in (lin.A, lin.B, lin.C, lin.D))
    keep = _dead_states(A, C[[out], :])
    ix = np.ix_(keep, keep)
    return control.ss(A[ix], B[keep][:, [inp]], C[[out]][:, keep], D[[out]][:, [inp]], lin.dt)


def _channel(lin, out, inputs):
    """The channel from the inputs ``inputs`` (a list of indices) to output ``out`` of a linearisation, on
    the states it uses (:func:`_used_states`)."""
    A, B, C, D = (np.asarray(m, dtype=float) for m in (lin.A, lin.B, lin.C, lin.D))
    keep = _used_states(A, B[:, inputs], C[[out], :])
    ix = np.ix_(keep, keep)
    return control.ss(A[ix], B[keep][:, inputs], C[[out]][:, keep], D[[out]][:, inputs], lin.dt)


def _used_states(A, B, C):
    """Indices of the states that the input reaches and that reach the output, through the non-zero
    entries of ``A``, ``B`` (n × m) and ``C`` (p × n): the structurally controllable and observable part.

    A state outside it contributes nothing to the transfer, whatever its eigenvalue. The test is on
    exact zeros in the direction that matters: the covariance states of an estimator are moved by no
    state (their rows are zero), while their couplings into the gains are rounding (6e-18 in the 2-D
    observer loop), so they are dropped as unreachable even though they "reach" the output.
    """
    def closure(start, edges):
        seen = set(np.nonzero(start)[0].tolist())
        todo = list(seen)
        while todo:
            j = todo.pop()
            for i in np.nonzero(edges[:, j])[0].tolist():
                if i not in seen:
                    seen.add(i)
                    todo.append(i)
        return seen

    reached = closure(np.any(B != 0, axis=1), A != 0)              # j → i when x_i depends on x_j
    reaching = closure(np.any(C != 0, axis=0), (A != 0).T)
    return sorted(reached & reaching)


def _h2(sys, tol=1e-14):
    """Σ_k ‖h_k‖² of a discrete system with one output (its impulse responses' energy, summed over the
    inputs); inf if it does not decay."""
    A, B, C, D = (np.asarray(m, dtype=float) for m in (sys.A, sys.B, sys.C, sys.D))
    rho = float(np.max(np.abs(np.linalg.eigvals(A)))) if A.size else 0.0
    if rho >= 1.0:
        return float("inf")
    n = int(np.ceil(np.log(tol) / np.log(max(rho, 1e-3)))) + 10
    x, total = B.copy(), float(np.sum(D ** 2))
    for _ in range(n):
        total += float(np.sum((C @ x) ** 2))
        x = A @ x
    return total
