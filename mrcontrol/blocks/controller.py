"""The sampled TDC / TDC+TSM controller with anti-windup (eqs. 2-15, 2-28 to 2-33), as math and as a block.

At each sample k (period L) with measurement y_k:

* error ``e = p_d - y`` and its rate ``ė = v_d - (y_k - y_{k-1}) / L`` (eq. 2-32, reading 7);
* acceleration estimate ``p̈_{t-L}``: ``delayed`` (default, reading 6)
  ``(y_{k-1} - 2 y_{k-2} + y_{k-3}) / L²``, or ``central`` ``(y_k - 2 y_{k-1} + y_{k-2}) / L²``;
* integral ``I_k = I_{k-1} + L (e_k + K_aw (u*_{k-1} - u_{k-1}))`` (:func:`integral_update`: rectangle
  rule; the anti-windup term of eq. 2-30 uses the last period's saturated and unsaturated commands, which
  are the ones known; readings 11, 20);
* sliding variable ``x = ė + K_d e + K_p I`` (:func:`sliding_variable`, eqs. 2-20, 2-30);
* command ``u = u_prev + Ḡ (TDC term + TSM term)`` (eq. 2-28/2-29): the TDC term
  ``p̈_d - p̈_{t-L} + K_d ė + K_p e`` (:func:`tdc_term`, with p̈_d, reading 4), the TSM term
  ``K_tsm |x|^γ sat(λ x)`` (:func:`tsm_term`; sat is ``clip(·, -1, 1)``, reading 9), and ``u_prev`` the
  previous **saturated** command u* with TDC anti-windup (reading 12) and the previous unsaturated one
  without (:func:`previous_command`).

The ``tdc`` law is the same with the TSM term off (eq. 2-15). The state rows are a
:class:`ControllerState`, the desired motion a :class:`Reference` and the gains a :class:`ControlGains`.

The rate and acceleration estimates can instead come from filtered differentiators (eq. 3-18,
:func:`~mrcontrol.blocks.lowpass.filtered_derivative`) or from an external estimator (the Kalman block of
:mod:`mrcontrol.blocks.kalman`); see :data:`ESTIMATION_MODES`, which follows the filter placements of
:data:`~mrcontrol.placements.PLACEMENT_ESTIMATES`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np

from .. import _validate as _v
from ..errors import ParameterError
from ..placements import PLACEMENT_ESTIMATES
from .kernel import Kernel, io_block, section_from_params, section_params, vector_labels
from .lowpass import filtered_derivative

if TYPE_CHECKING:
    import control
    from numpy.typing import ArrayLike

__all__ = [
    "Controller",
    "ControlGains",
    "ControllerState",
    "Reference",
    "ControlStep",
    "Estimates",
    "CONTROLLER_NAME",
    "CONTROLLER_STATES",
    "CONTROLLER_STATE_NAMES",
    "CONTROLLER_INPUTS",
    "ESTIMATE_INPUTS",
    "control_gains",
    "previous_command",
    "integral_update",
    "sliding_variable",
    "tdc_term",
    "tsm_term",
    "controller_law",
    "controller_estimates",
    "controller_initial_state",
    "controller_kernel",
    "controller_block",
    "ESTIMATION_MODES",
    "CONTROLLER_PARAMS",
]

LAWS = ("tdc", "tdc-tsm")
ACCELERATION_ESTIMATES = ("delayed", "central")


class ControllerState(NamedTuple):
    """The controller's per-axis state rows, in the order they are stored (each (n_axes, *batch)).

    See :func:`controller_initial_state` for the values at rest.
    """

    y1: Any           #: measurement y_{k-1}, m
    y2: Any           #: measurement y_{k-2}, m
    y3: Any           #: measurement y_{k-3}, m
    u1: Any           #: previous command u_{k-1} as sent on (filtered with a command filter), T/m
    us1: Any          #: previous saturated command u*_{k-1}, T/m
    integral: Any     #: I_{k-1} of the TSM manifold (reading 20), m·s
    zv: Any           #: velocity-differentiator filter state (eq. 3-18), m
    za: Any           #: acceleration-differentiator filter state (eq. 3-18), m/s
    a1: Any           #: previous acceleration estimate, m/s²


class Reference(NamedTuple):
    """The desired motion at sample k, from the trajectory (each (n_axes, *batch))."""

    p_d: Any          #: desired position, m
    v_d: Any          #: desired velocity, m/s
    a_d: Any          #: desired acceleration, m/s² (reading 4)


class Estimates(NamedTuple):
    """What :func:`controller_estimates` returns: the error terms and the updated states."""

    e: Any            #: error p_d - y, m (reading 8)
    e_dot: Any        #: its rate v_d - v̂, m/s (eq. 2-32, reading 7)
    acc: Any          #: the p̈_{t-L} the TDC term uses, m/s² (readings 6, 23)
    integral: Any     #: I_k, m·s (reading 20)
    zv: Any           #: new velocity-differentiator state, m
    za: Any           #: new acceleration-differentiator state, m/s
    a_now: Any        #: current acceleration estimate, stored as the next ``a1``, m/s²


class ControlStep(NamedTuple):
    """What :func:`controller_law` returns: the command and the states the update stores."""

    u: Any            #: command u_k before saturation, T/m
    integral: Any     #: I_k, m·s
    zv: Any           #: new velocity-differentiator state, m
    za: Any           #: new acceleration-differentiator state, m/s
    a_now: Any        #: current acceleration estimate, m/s²


#: Names of the controller's per-axis states, in the order they are stored: delayed measurements,
#: previous command and saturated command, the integral, the states of the velocity and acceleration
#: differentiator filters, and the previous acceleration estimate (the fields of :class:`ControllerState`).
CONTROLLER_STATES = ControllerState._fields
#: The same names by field: ``CONTROLLER_STATE_NAMES.us1 == "us1"``.
CONTROLLER_STATE_NAMES = ControllerState(*CONTROLLER_STATES)
#: The controller's block name in the loop.
CONTROLLER_NAME = "ctrl"

#: Base names of the controller's inputs in every mode, in order.
CONTROLLER_INPUTS = ("y",) + Reference._fields + ("u_sat", "u_cmd")
#: Base names of the extra inputs of the ``external`` mode.
ESTIMATE_INPUTS = ("v_hat", "a_hat")

#: Where the rate and acceleration estimates come from (the values of
#: :data:`~mrcontrol.placements.PLACEMENT_ESTIMATES`, in order):
#: ``difference`` backward differences (eqs. 2-32, 2-33); ``velocity`` / ``acceleration`` a filtered
#: differentiator (eq. 3-18) for that estimate; ``external`` the inputs ``v_hat``, ``a_hat`` (and the
#: position estimate on ``y``) from an estimator block.
ESTIMATION_MODES = tuple(dict.fromkeys(PLACEMENT_ESTIMATES.values()))


@dataclass(frozen=True)
class Controller:
    """Controller settings (defaults: Fig. 3-5b, the thesis's chosen set).

    Parameters
    ----------
    law : {"tdc", "tdc-tsm"}
        Plain TDC (eq. 2-15) or TDC with the TSM term (eq. 2-28). Default "tdc-tsm".
    Gbar : float
        Ḡ, the known part of the TDC gain, (T/m)/(m/s²) (> 0). Default 0.001.
    Kd, Kp : float
        Desired dynamics s² + K_d s + K_p (eq. 2-9), 1/s and 1/s² (>= 0). Defaults 20, 100.
    Ktsm : float
        TSM gain (>= 0). Default 120.
    gamma : float
        TSM exponent γ, in (0, 1). Default 0.6.
    lam : float
        Slope λ of the boundary-layer saturation sat(λx) (> 0). Default 50.
    Kaw : float
        TSM (integral) anti-windup gain K_aw, in (m·s⁻¹)/(T/m) per the written law (>= 0). Default 0.
    tdc_antiwindup : bool
        Use the previous saturated command in the TDC term (reading 12). Default False.
    acceleration_estimate : {"delayed", "central"}
        Finite-difference form of p̈_{t-L} (reading 6). Default "delayed".

    Every gain may also be a list with one value per axis (one law per axis, per-axis gains).
    """

    #: The fields that may be given per axis.
    PER_AXIS = ("Gbar", "Kd", "Kp", "Ktsm", "gamma", "lam", "Kaw")

    law: str = "tdc-tsm"
    Gbar: float = 0.001
    Kd: float = 20.0
    Kp: float = 100.0
    Ktsm: float = 120.0
    gamma: float = 0.6
    lam: float = 50.0
    Kaw: float = 0.0
    tdc_antiwindup: bool = False
    acceleration_estimate: str = "delayed"

    def __post_init__(self) -> None:
        _v.choice("controller.law", self.law, LAWS)
        rv = _v.real_or_vector
        object.__setattr__(self, "Gbar", rv("controller.Gbar", self.Gbar, gt=0))
        for name in ("Kd", "Kp", "Ktsm", "Kaw"):
            object.__setattr__(self, name, rv(f"controller.{name}", getattr(self, name), ge=0))
        object.__setattr__(self, "gamma", rv("controller.gamma", self.gamma, gt=0, lt=1))
        object.__setattr__(self, "lam", rv("controller.lam", self.lam, gt=0))
        _v.boolean("controller.tdc_antiwindup", self.tdc_antiwindup)
        _v.choice("controller.acceleration_estimate", self.acceleration_estimate, ACCELERATION_ESTIMATES)


#: The controller's fields that are parameters of its block (``controller.Gbar``, …); the form of the
#: acceleration estimate is structure.
CONTROLLER_PARAMS = ("law", "Gbar", "Kd", "Kp", "Ktsm", "gamma", "lam", "Kaw", "tdc_antiwindup")


class ControlGains(NamedTuple):
    """The controller's numbers for :func:`controller_law`; each a float or a batch array."""

    Gbar: Any         #: Ḡ, (T/m)/(m/s²)
    Kd: Any           #: K_d, 1/s
    Kp: Any           #: K_p, 1/s²
    Ktsm: Any         #: K_tsm; 0 for the plain TDC law
    gamma: Any        #: γ, in (0, 1)
    lam: Any          #: λ, s/m
    Kaw: Any          #: K_aw, m per T/m (reading 11)
    tdc_antiwindup: Any     #: 1.0 uses the previous saturated command, 0.0 the unsaturated one
    central: bool           #: structural: the central acceleration estimate


def _gain(v):
    # A per-axis gain (a tuple of floats, from Controller) becomes a column (n_axes, 1) that broadcasts
    # against (n_axes, B).
    return np.asarray(v)[:, None] if isinstance(v, tuple) else v


def control_gains(c: Controller) -> ControlGains:
    """The :class:`ControlGains` of a :class:`Controller` (the one place settings become numbers).

    Parameters
    ----------
    c : Controller
        The settings; per-axis gains become columns of shape (n_axes, 1).

    Returns
    -------
    ControlGains
        K_tsm is 0 for the plain ``tdc`` law (eq. 2-15).

    Examples
    --------
    >>> g = control_gains(Controller(law="tdc"))
    >>> g.Gbar, g.Ktsm, g.tdc_antiwindup, g.central
    (0.001, 0.0, 0.0, False)
    """
    return ControlGains(
        Gbar=_gain(c.Gbar), Kd=_gain(c.Kd), Kp=_gain(c.Kp),
        Ktsm=_gain(c.Ktsm) if c.law == "tdc-tsm" else 0.0,
        gamma=_gain(c.gamma), lam=_gain(c.lam), Kaw=_gain(c.Kaw),
        tdc_antiwindup=1.0 if c.tdc_antiwindup else 0.0,
        central=c.acceleration_estimate == "central",
    )


def previous_command(u1: float | np.ndarray, us1: float | np.ndarray, g: ControlGains) -> float | np.ndarray:
    """The previous command the TDC term builds on: u*_{k-1} with TDC anti-windup, else u_{k-1}.

    Eq. 2-29 with reading 12 (eq. 2-15 without anti-windup).

    Parameters
    ----------
    u1 : array_like, shape (n_axes, *batch)
        Previous command u_{k-1} as sent on, T/m.
    us1 : array_like, shape (n_axes, *batch)
        Previous saturated command u*_{k-1}, T/m.
    g : ControlGains
        ``g.tdc_antiwindup`` is 1.0 (saturated) or 0.0 (unsaturated), or a batch array of them.

    Returns
    -------
    ndarray
        u_prev, T/m.

    Examples
    --------
    >>> g = control_gains(Controller(tdc_antiwindup=True))
    >>> float(previous_command(0.01, 0.008, g))
    0.008
    """
    aw = g.tdc_antiwindup
    # one of them exactly (also when the other is not finite); isinstance: a compiled kernel's too
    if isinstance(aw, float) and (aw == 0.0 or aw == 1.0):
        return us1 if aw else u1
    return aw * us1 + (1.0 - aw) * u1


def integral_update(integral: float | np.ndarray, e: float | np.ndarray, u1: float | np.ndarray,
                    us1: float | np.ndarray, g: ControlGains, dt: float) -> float | np.ndarray:
    """The integral of the TSM manifold with its anti-windup term (eq. 2-30, readings 11, 20).

    ``I_k = I_{k-1} + L (e_k + K_aw (u*_{k-1} - u_{k-1}))``: the rectangle rule with the last period's
    saturated and unsaturated commands, the ones known at sample k.

    Parameters
    ----------
    integral : array_like, shape (n_axes, *batch)
        I_{k-1}, m·s.
    e : array_like, shape (n_axes, *batch)
        Error e_k, m.
    u1, us1 : array_like, shape (n_axes, *batch)
        Previous command and saturated command, T/m.
    g : ControlGains
        Uses ``g.Kaw``, m per T/m.
    dt : float
        Period L, s.

    Returns
    -------
    ndarray
        I_k, m·s.

    Examples
    --------
    >>> g = control_gains(Controller(Kaw=2.0))
    >>> round(float(integral_update(6.76e-5, 2e-4, 0.01, 0.008, g, 0.002)), 12)
    6e-05
    """
    if isinstance(g.Kaw, float) and g.Kaw == 0.0:      # no anti-windup term, exactly (Kaw is a float or an array)
        return integral + dt * e
    return integral + dt * (e + g.Kaw * (us1 - u1))


def sliding_variable(e: float | np.ndarray, e_dot: float | np.ndarray, integral: float | np.ndarray,
                     g: ControlGains) -> float | np.ndarray:
    """The TSM manifold ``x = ė + K_d e + K_p I`` (eqs. 2-20, 2-30).

    Parameters
    ----------
    e : array_like, shape (n_axes, *batch)
        Error, m.
    e_dot : array_like, shape (n_axes, *batch)
        Error rate, m/s.
    integral : array_like, shape (n_axes, *batch)
        I_k, m·s.
    g : ControlGains
        Uses ``g.Kd`` (1/s) and ``g.Kp`` (1/s²).

    Returns
    -------
    ndarray
        x, m/s.

    Examples
    --------
    >>> round(float(sliding_variable(2e-4, 0.03, 6e-5, control_gains(Controller()))), 12)
    0.04
    """
    return e_dot + g.Kd * e + g.Kp * integral


def tsm_term(x: float | np.ndarray, g: ControlGains) -> float | np.ndarray:
    """The TSM term ``K_tsm |x|^γ sat(λ x)``, m/s², with ``sat = clip(·, -1, 1)`` (eq. 2-28, reading 9).

    Parameters
    ----------
    x : array_like, shape (n_axes, *batch)
        Sliding variable, m/s (:func:`sliding_variable`).
    g : ControlGains
        Uses ``g.Ktsm`` (0 for the plain TDC law), ``g.gamma`` and ``g.lam``.

    Returns
    -------
    ndarray
        The TSM term, m/s².

    Examples
    --------
    >>> round(float(tsm_term(0.04, control_gains(Controller(gamma=0.5)))), 9)
    24.0
    """
    return g.Ktsm * np.abs(x) ** g.gamma * np.minimum(np.maximum(g.lam * x, -1.0), 1.0)   # np.clip's values


def tdc_term(a_d: float | np.ndarray, acc: float | np.ndarray, e: float | np.ndarray, e_dot: float | np.ndarray,
             g: ControlGains) -> float | np.ndarray:
    """The TDC term ``p̈_d - p̈_{t-L} + K_d ė + K_p e``, m/s² (eq. 2-15 with p̈_d, reading 4).

    Parameters
    ----------
    a_d : array_like, shape (n_axes, *batch)
        Desired acceleration, m/s².
    acc : array_like, shape (n_axes, *batch)
        Acceleration estimate p̈_{t-L}, m/s² (readings 6, 23).
    e : array_like, shape (n_axes, *batch)
        Error, m.
    e_dot : array_like, shape (n_axes, *batch)
        Error rate, m/s.
    g : ControlGains
        Uses ``g.Kd`` and ``g.Kp``.

    Returns
    -------
    ndarray
        The bracket of eq. 2-15 without Ḡ, m/s².

    Examples
    --------
    >>> round(float(tdc_term(0.38, 5.0, 2e-4, 0.03, control_gains(Controller()))), 9)
    -4.0
    """
    return a_d - acc + g.Kd * e_dot + g.Kp * e


def controller_law(y: float | np.ndarray, reference: Reference, state: ControllerState, g: ControlGains, dt: float,
                   mode: str = "difference", time_constant: float | np.ndarray | None = None,
                   v_hat: float | np.ndarray | None = None, a_hat: float | np.ndarray | None = None) -> ControlStep:
    """One sample of the control law: ``u = u_prev + Ḡ (TDC term + TSM term)`` (eqs. 2-28, 2-29).

    Parameters
    ----------
    y : array_like, shape (n_axes, *batch)
        Measured (or estimated) position y_k, m.
    reference : Reference
        Desired position (m), velocity (m/s) and acceleration (m/s²), each (n_axes, *batch).
    state : ControllerState
        The controller's state at k (the rows of :data:`CONTROLLER_STATES`).
    g : ControlGains
        The gains, floats or batch arrays.
    dt : float
        Period L, s.
    mode : str
        One of :data:`ESTIMATION_MODES`.
    time_constant : float or array_like
        T_c of the filtered differentiator (s), for the ``velocity`` and ``acceleration`` modes.
    v_hat : array_like, optional
        External velocity estimate (m/s), for the ``external`` mode.
    a_hat : array_like, optional
        External acceleration estimate (m/s²), for the ``external`` mode.

    Returns
    -------
    ControlStep
        The command u_k (T/m, before saturation) and the updated integral, filter states and
        acceleration estimate, for the state update.

    Examples
    --------
    >>> x0 = ControllerState(*controller_initial_state([0.0]).reshape(len(CONTROLLER_STATES), 1))
    >>> step = controller_law(0.0, Reference(0.0, 0.0, 0.5), x0, control_gains(Controller()), 0.002)
    >>> round(float(step.u[0]), 12)
    0.0005
    """
    est = controller_estimates(y, reference, state, g, dt, mode, time_constant, v_hat, a_hat)
    u = _command(est.e, est.e_dot, est.acc, est.integral, reference.a_d, state, g)
    return ControlStep(u, est.integral, est.zv, est.za, est.a_now)


def _command(e, e_dot, acc, integral, a_d, state, g):
    # u = u_prev + Ḡ (TDC term + TSM term), eqs. 2-28, 2-29
    x = sliding_variable(e, e_dot, integral, g)
    bracket = tdc_term(a_d, acc, e, e_dot, g) + tsm_term(x, g)
    return previous_command(state.u1, state.us1, g) + g.Gbar * bracket


# The estimates of each mode are functions of their own, all with the same arguments, so that a kernel
# picks its mode's once when it is made (a compiled kernel then types only its mode's; numba's subset).

def _rate_difference(y, state, dt, time_constant, v_hat):
    # v̂ by the backward difference, and the velocity filter's state unchanged (reading 6)
    return (y - state.y1) / dt, state.zv


def _rate_filtered(y, state, dt, time_constant, v_hat):
    # v̂ by the filtered differentiator and its new state (reading 22)
    return filtered_derivative(y, state.zv, time_constant, dt)


def _rate_external(y, state, dt, time_constant, v_hat):
    # the estimator's v̂
    return v_hat, state.zv


def _acceleration_difference(y, state, dt, time_constant, a_hat):
    # the current acceleration by the central difference, the acceleration filter's state unchanged (reading 7)
    return (y - 2.0 * state.y1 + state.y2) / dt**2, state.za


def _acceleration_filtered(y, state, dt, time_constant, a_hat):
    # the current acceleration by the filtered differentiator of the rate, and its new state (reading 22)
    return filtered_derivative((y - state.y1) / dt, state.za, time_constant, dt)


def _acceleration_external(y, state, dt, time_constant, a_hat):
    # the estimator's acceleration
    return a_hat, state.za


def _delayed_difference(state, dt):
    # p̈_{t-L} by the backward difference one period back (reading 23)
    return (state.y1 - 2.0 * state.y2 + state.y3) / dt**2


def _delayed_stored(state, dt):
    # p̈_{t-L} stored at the last sample (reading 23)
    return state.a1


#: Per estimation mode: the rate, the current acceleration and the delayed acceleration estimates.
_ESTIMATORS = {
    "difference": (_rate_difference, _acceleration_difference, _delayed_difference),
    "velocity": (_rate_filtered, _acceleration_difference, _delayed_difference),
    "acceleration": (_rate_difference, _acceleration_filtered, _delayed_stored),
    "external": (_rate_external, _acceleration_external, _delayed_stored),
}


def _rate(y, state, dt, mode, time_constant, v_hat):
    # v̂ and the velocity filter's new state (readings 6, 22)
    return _ESTIMATORS[mode][0](y, state, dt, time_constant, v_hat)


def _acceleration_now(y, state, dt, mode, time_constant, a_hat):
    # the current acceleration estimate and the acceleration filter's new state (readings 7, 22)
    return _ESTIMATORS[mode][1](y, state, dt, time_constant, a_hat)


def _delayed_acceleration(state, dt, mode):
    # p̈_{t-L} of the delayed estimate: the stored one, or the backward difference one period back (reading 23)
    return _ESTIMATORS[mode][2](state, dt)


def controller_estimates(y: float | np.ndarray, reference: Reference, state: ControllerState, g: ControlGains,
                         dt: float, mode: str = "difference", time_constant: float | np.ndarray | None = None,
                         v_hat: float | np.ndarray | None = None, a_hat: float | np.ndarray | None = None) -> Estimates:
    """The error, its rate, the acceleration estimate and the updated integral and filter states.

    The part of :func:`controller_law` that the state update needs: eqs. 2-32, 2-33 (or eq. 3-18, or an
    estimator's values) and the integral of eq. 2-30 (readings 6, 7, 20, 22, 23).

    Parameters
    ----------
    y : array_like, shape (n_axes, *batch)
        Measured (or estimated) position y_k, m.
    reference : Reference
        The desired motion; the estimates use ``p_d`` and ``v_d``.
    state : ControllerState
        The controller's state at k.
    g : ControlGains
        The gains; the estimates use ``g.Kaw`` and ``g.central``.
    dt : float
        Period L, s.
    mode : str
        One of :data:`ESTIMATION_MODES`.
    time_constant : float or array_like
        T_c (s) for the ``velocity`` and ``acceleration`` modes.
    v_hat : array_like, optional
        External velocity estimate (m/s), ``external`` mode.
    a_hat : array_like, optional
        External acceleration estimate (m/s²), ``external`` mode.

    Raises
    ------
    ParameterError
        For a mode that is not one of :data:`ESTIMATION_MODES`.

    Returns
    -------
    Estimates
        ``acc`` is the p̈_{t-L} the TDC term uses, ``a_now`` the current acceleration estimate that is
        stored as the next ``a1``.

    Examples
    --------
    >>> x0 = ControllerState(*controller_initial_state([0.0]).reshape(len(CONTROLLER_STATES), 1))
    >>> y = np.array([1e-4])
    >>> est = controller_estimates(y, Reference(0.0, 0.0, 0.0), x0, control_gains(Controller()), 0.002)
    >>> round(float(est.e[0]), 12), round(float(est.e_dot[0]), 12), round(float(est.a_now[0]), 9)
    (-0.0001, -0.05, 25.0)
    """
    _v.choice("controller estimation mode", mode, ESTIMATION_MODES)     # else it would act as "difference"
    e = reference.p_d - y
    v_est, zv = _rate(y, state, dt, mode, time_constant, v_hat)
    a_now, za = _acceleration_now(y, state, dt, mode, time_constant, a_hat)
    acc = a_now if g.central else _delayed_acceleration(state, dt, mode)
    e_dot = reference.v_d - v_est
    integral = integral_update(state.integral, e, state.u1, state.us1, g, dt)
    return Estimates(e, e_dot, acc, integral, zv, za, a_now)


def controller_initial_state(p0: ArrayLike) -> np.ndarray:
    """Initial controller state for a loop that starts at rest at ``p0``.

    Delayed measurements and the velocity-filter state equal ``p0``; previous commands, the integral,
    the acceleration-filter state and the previous acceleration are 0.

    Parameters
    ----------
    p0 : array_like, shape (n_axes,)
        Start position, m.

    Returns
    -------
    ndarray, shape (len(CONTROLLER_STATES) * n_axes,)
        The flat state vector, ordered as :data:`CONTROLLER_STATES` (each block of n_axes values).

    Examples
    --------
    >>> controller_initial_state([0.001]).tolist()
    [0.001, 0.001, 0.001, 0.0, 0.0, 0.0, 0.001, 0.0, 0.0]
    """
    p0 = np.asarray(p0, dtype=float)
    z = np.zeros_like(p0)
    return np.concatenate(ControllerState(y1=p0, y2=p0, y3=p0, u1=z, us1=z, integral=z, zv=p0, za=z, a1=z))


def _split(x, u, n_inputs, n_axes):
    # the state rows as a ControllerState (each (n_axes, B), field by field as ControllerState(*rows) would
    # make it) and the inputs as (n_inputs, n_axes, B): views
    r = x.reshape(len(CONTROLLER_STATES), n_axes, -1)
    return ControllerState(r[0], r[1], r[2], r[3], r[4], r[5], r[6], r[7], r[8]), u.reshape(n_inputs, n_axes, -1)


def _time_constant(mode, time_constant):
    # T_c of the filtered differentiator, checked; None when the mode has none.
    if mode not in ("velocity", "acceleration"):
        return None
    if time_constant is None:
        raise ParameterError(f"controller estimation mode {mode!r}: needs the filter's time_constant (s)")
    if np.any(np.asarray(time_constant, dtype=float) <= 0):
        raise ParameterError(f"filter.time_constant = {time_constant!r}: must be > 0")
    return time_constant


def controller_kernel(controller: Controller, n_axes: int, dt: float, mode: str = "difference",
                      time_constant: float | None = None) -> Kernel:
    """Kernel of :func:`controller_block`.

    Its parameters are the controller's gains and switches (``controller.Gbar``, ``controller.Kd``, …,
    ``controller.law``, ``controller.tdc_antiwindup``; :data:`CONTROLLER_PARAMS`) and, in the
    ``velocity`` and ``acceleration`` modes, ``filter.time_constant``. The acceleration estimate's form
    is structure.

    Parameters
    ----------
    controller : Controller
        The settings (the parameters' defaults).
    n_axes : int
        Number of modelled axes.
    dt : float
        Period L, s.
    mode : str
        Estimation mode, one of :data:`ESTIMATION_MODES`.
    time_constant : float, optional
        T_c (s) of the ``velocity`` and ``acceleration`` modes (> 0).

    Returns
    -------
    Kernel
        ``p`` is ``(ControlGains, T_c)``.

    Examples
    --------
    >>> k = controller_kernel(Controller(), 1, 0.002)
    >>> k.inputs, k.outputs, k.params["controller.Gbar"]
    (('y[0]', 'p_d[0]', 'v_d[0]', 'a_d[0]', 'u_sat[0]', 'u_cmd[0]'), ('u[0]',), 0.001)
    """
    n = n_axes
    _v.choice("controller estimation mode", mode, ESTIMATION_MODES)
    tc = _time_constant(mode, time_constant)
    params = section_params("controller", controller, CONTROLLER_PARAMS)
    if tc is not None:
        params["filter.time_constant"] = tc
    structure = {"acceleration_estimate": controller.acceleration_estimate}

    def prepare(values):
        c = section_from_params(Controller, "controller", values, CONTROLLER_PARAMS, **structure)
        return control_gains(c), _time_constant(mode, values.get("filter.time_constant"))

    names = CONTROLLER_INPUTS + (ESTIMATE_INPUTS if mode == "external" else ())
    n_in = len(names)
    at = {s: i for i, s in enumerate(names)}
    i_y, i_pd, i_vd, i_ad, i_us, i_uc = (at[s] for s in ("y", "p_d", "v_d", "a_d", "u_sat", "u_cmd"))
    i_vh, i_ah = at.get("v_hat"), at.get("a_hat")

    # without estimator inputs, the rows handed to the estimates that ignore them are y's (any rows will do)
    i_vh, i_ah = (i_y, i_y) if i_vh is None else (i_vh, i_ah)
    rate, acceleration_now, delayed = _ESTIMATORS[mode]
    filtered_rate = mode == "velocity"
    p0 = (control_gains(controller), tc)

    def output(t, x, u, p=p0):
        # controller_law's command, computing only what the command needs (no stored estimates)
        (g, tc), (state, us) = p, _split(x, u, n_in, n)
        y = us[i_y]
        e = us[i_pd] - y
        acc = acceleration_now(y, state, dt, tc, us[i_ah])[0] if g.central else delayed(state, dt)
        e_dot = us[i_vd] - rate(y, state, dt, tc, us[i_vh])[0]
        integral = integral_update(state.integral, e, state.u1, state.us1, g, dt)
        return _command(e, e_dot, acc, integral, us[i_ad], state, g)

    def update(t, x, u, p=p0):
        # controller_estimates' states, computing only what the update stores (no command, no rate)
        (g, tc), (state, us) = p, _split(x, u, n_in, n)
        y = us[i_y]
        integral = integral_update(state.integral, us[i_pd] - y, state.u1, state.us1, g, dt)
        zv = rate(y, state, dt, tc, us[i_vh])[1] if filtered_rate else state.zv
        a_now, za = acceleration_now(y, state, dt, tc, us[i_ah])   # y's shape
        return np.concatenate((y, state.y1, state.y2, us[i_uc], us[i_us], integral, zv, za, a_now))

    return Kernel(inputs=tuple(lab for s in names for lab in vector_labels(s, n)),
                  outputs=tuple(vector_labels("u", n)),
                  states=tuple(lab for s in CONTROLLER_STATES for lab in vector_labels(s, n)),
                  output=output, update=update, direct=("y",) + Reference._fields + ESTIMATE_INPUTS,
                  params=params, prepare=prepare)


def controller_block(controller: Controller, n_axes: int, dt: float, *, name: str = CONTROLLER_NAME,
                     mode: str = "difference", time_constant: float | None = None) -> control.NonlinearIOSystem:
    """The controller as a discrete-time IO block.

    Parameters
    ----------
    controller : Controller
        The settings.
    n_axes : int
        Number of modelled axes.
    dt : float
        Period L, s.
    name : str
        System name.
    mode : str
        Estimation mode, one of :data:`ESTIMATION_MODES`. Default ``"difference"``.
    time_constant : float, optional
        T_c (s) of the filtered differentiator of the ``velocity`` and ``acceleration`` modes.

    Returns
    -------
    control.NonlinearIOSystem

    Notes
    -----
    States
        ``y1[i], y2[i], y3[i]`` delayed measurements (m); ``u1[i]``, ``us1[i]`` previous command and
        saturated command (T/m); ``integral[i]`` (m·s); ``zv[i]``, ``za[i]`` differentiator filter states;
        ``a1[i]`` previous acceleration estimate (m/s²). See :func:`controller_initial_state`.
    Inputs
        ``y[i]`` measured position (m); ``p_d[i]``, ``v_d[i]``, ``a_d[i]`` (m, m/s, m/s²);
        ``u_sat[i]`` the saturated command fed back from the actuator (T/m); ``u_cmd[i]`` the command as
        sent on before saturation (``ctrl.u`` itself, or the command filter's output); in the ``external``
        mode also ``v_hat[i]``, ``a_hat[i]``.
    Outputs
        ``u[i]`` command, T/m. It depends directly on ``y``, the trajectory and the estimates, not on
        ``u_sat`` or ``u_cmd``.
    Equations
        2-15, 2-20, 2-28 to 2-33, 3-18 (readings 4, 6, 7, 9, 11, 12).

    Examples
    --------
    >>> blk = controller_block(Controller(), 1, 0.002)
    >>> u = blk.output(0.0, controller_initial_state([0.0]), [0.0, 0.0, 0.0, 0.5, 0.0, 0.0])
    >>> blk.output_labels, round(float(u[0]), 12)
    (['u[0]'], 0.0005)
    """
    return io_block(controller_kernel(controller, n_axes, dt, mode, time_constant), name=name, dt=dt)
