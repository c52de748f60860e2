"""The sampled TDC / TDC+TSM controller with anti-windup (eqs. 2-15, 2-28 to 2-33), as math and as a block.

At each sample k (period L) with measurement y_k:

* error ``e = p_d - y`` and its rate ``ė = v_d - (y_k - y_{k-1}) / L`` (eq. 2-32, reading 7);
* acceleration estimate ``p̈_{t-L}``: ``delayed`` (default, reading 6)
  ``(y_{k-1} - 2 y_{k-2} + y_{k-3}) / L²``, or ``central`` ``(y_k - 2 y_{k-1} + y_{k-2}) / L²``;
* integral ``I_k = I_{k-1} + L (e_k + K_aw (u*_{k-1} - u_{k-1}))`` (rectangle rule; the anti-windup term
  of eq. 2-30 uses the last period's saturated and unsaturated commands, which are the ones known);
* sliding variable ``x = ė + K_d e + K_p I`` (eqs. 2-20, 2-30);
* command ``u = u_prev + Ḡ (p̈_d - p̈_{t-L} + K_d ė + K_p e + K_tsm |x|^γ sat(λ x))`` (eq. 2-28/2-29 with
  p̈_d, reading 4; sat is ``clip(·, -1, 1)``, reading 9), where ``u_prev`` is the previous **saturated**
  command u* with TDC anti-windup (reading 12) and the previous unsaturated one without.

The ``tdc`` law is the same with the TSM term off (eq. 2-15).

The rate and acceleration estimates can instead come from filtered differentiators (eq. 3-18) or from an
external estimator (the Kalman block of :mod:`mrcontrol.blocks.filters`); see :data:`ESTIMATION_MODES`.
"""

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from .. import _validate as _v
from ..errors import ParameterError
from .kernel import Kernel, io_block, vector_labels

__all__ = [
    "Controller",
    "ControlGains",
    "CONTROLLER_STATES",
    "control_gains",
    "controller_law",
    "controller_estimates",
    "controller_initial_state",
    "controller_kernel",
    "controller_block",
    "ESTIMATION_MODES",
]

LAWS = ("tdc", "tdc-tsm")
ACCELERATION_ESTIMATES = ("delayed", "central")

#: Names of the controller's per-axis states, in the order they are stored: delayed measurements,
#: previous command and saturated command, the integral, the states of the velocity and acceleration
#: differentiator filters, and the previous acceleration estimate.
CONTROLLER_STATES = ("y1", "y2", "y3", "u1", "us1", "integral", "zv", "za", "a1")

#: Where the rate and acceleration estimates come from:
#: ``difference`` backward differences (eqs. 2-32, 2-33); ``velocity`` / ``acceleration`` a filtered
#: differentiator (eq. 3-18) for that estimate; ``external`` the inputs ``v_hat``, ``a_hat`` (and the
#: position estimate on ``y``) from an estimator block.
ESTIMATION_MODES = ("difference", "velocity", "acceleration", "external")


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

    def __post_init__(self):
        _v.choice("controller.law", self.law, LAWS)
        rv = _v.real_or_vector
        object.__setattr__(self, "Gbar", rv("controller.Gbar", self.Gbar, gt=0))
        for name in ("Kd", "Kp", "Ktsm", "Kaw"):
            object.__setattr__(self, name, rv(f"controller.{name}", getattr(self, name), ge=0))
        object.__setattr__(self, "gamma", rv("controller.gamma", self.gamma, gt=0, lt=1))
        object.__setattr__(self, "lam", rv("controller.lam", self.lam, gt=0))
        _v.boolean("controller.tdc_antiwindup", self.tdc_antiwindup)
        _v.choice("controller.acceleration_estimate", self.acceleration_estimate, ACCELERATION_ESTIMATES)


class ControlGains(NamedTuple):
    """The controller's numbers for :func:`controller_law`; each a float or a batch array."""

    Gbar: object
    Kd: object
    Kp: object
    Ktsm: object      #: 0 for the plain TDC law
    gamma: object
    lam: object
    Kaw: object
    tdc_antiwindup: object  #: 1.0 uses the previous saturated command, 0.0 the unsaturated one
    central: bool           #: structural: the central acceleration estimate


def _gain(v):
    # A per-axis gain becomes a column (n_axes, 1) that broadcasts against (n_axes, B).
    return np.asarray(v, dtype=float)[:, None] if isinstance(v, tuple) else v


def control_gains(c):
    """The :class:`ControlGains` of a :class:`Controller` (the one place settings become numbers)."""
    return ControlGains(
        Gbar=_gain(c.Gbar), Kd=_gain(c.Kd), Kp=_gain(c.Kp),
        Ktsm=_gain(c.Ktsm) if c.law == "tdc-tsm" else 0.0,
        gamma=_gain(c.gamma), lam=_gain(c.lam), Kaw=_gain(c.Kaw),
        tdc_antiwindup=1.0 if c.tdc_antiwindup else 0.0,
        central=c.acceleration_estimate == "central",
    )


def filtered_derivative(s, z, time_constant, dt):
    """One step of the filtered differentiator of eq. 3-18, discretised by backward Euler.

    ``z_k = α s_k + (1 - α) z_{k-1}`` with ``α = L / (T_c + L)`` is the low-pass state and
    ``(s_k - z_k) / T_c`` the derivative estimate, i.e. ``s / (T_c s + 1)``; as T_c → 0 it becomes the
    backward difference ``(s_k - s_{k-1}) / L``. Returns ``(derivative, z_k)``.
    """
    alpha = dt / (time_constant + dt)
    z = alpha * s + (1.0 - alpha) * z
    return (s - z) / time_constant, z


def controller_law(y, p_d, v_d, a_d, y1, y2, y3, u1, us1, integral, zv, za, a1, g, dt,
                   mode="difference", time_constant=None, v_hat=None, a_hat=None):
    """One sample of the control law.

    Parameters
    ----------
    y : array_like, shape (n_axes, *batch)
        Measured (or estimated) position y_k, m.
    p_d, v_d, a_d : array_like, shape (n_axes, *batch)
        Desired position (m), velocity (m/s) and acceleration (m/s²).
    y1, y2, y3 : array_like
        Measurements y_{k-1}, y_{k-2}, y_{k-3}, m.
    u1, us1 : array_like
        Previous command u_{k-1} (the one sent on, filtered when a command filter is used) and
        saturated command u*_{k-1}, T/m.
    integral : array_like
        I_{k-1}, m·s.
    zv, za, a1 : array_like
        Velocity- and acceleration-differentiator filter states, and the previous acceleration estimate.
    g : ControlGains
    dt : float
        Period L, s.
    mode : str
        One of :data:`ESTIMATION_MODES`.
    time_constant : float or array_like
        T_c of the filtered differentiator (s), for the ``velocity`` and ``acceleration`` modes.
    v_hat, a_hat : array_like
        External velocity and acceleration estimates, for the ``external`` mode.

    Returns
    -------
    u : ndarray
        Command u_k, T/m (before saturation).
    integral, zv, za, a_now : ndarray
        The updated integral, filter states and acceleration estimate, for the state update.
    """
    e, e_dot, acc, integral, zv, za, a_now = controller_estimates(
        y, p_d, v_d, y1, y2, y3, u1, us1, integral, zv, za, a1, g, dt, mode, time_constant, v_hat, a_hat)
    x = e_dot + g.Kd * e + g.Kp * integral
    tsm = g.Ktsm * np.abs(x) ** g.gamma * np.clip(g.lam * x, -1.0, 1.0)
    u_prev = g.tdc_antiwindup * us1 + (1.0 - g.tdc_antiwindup) * u1
    u = u_prev + g.Gbar * (a_d - acc + g.Kd * e_dot + g.Kp * e + tsm)
    return u, integral, zv, za, a_now


def controller_estimates(y, p_d, v_d, y1, y2, y3, u1, us1, integral, zv, za, a1, g, dt,
                         mode="difference", time_constant=None, v_hat=None, a_hat=None):
    """The error, its rate, the acceleration estimate and the updated integral and filter states.

    The part of :func:`controller_law` that the state update needs (arguments as there). Returns
    ``(e, e_dot, acc, integral, zv, za, a_now)``: ``acc`` is the p̈_{t-L} the TDC term uses, ``a_now``
    the current acceleration estimate that is stored as the next ``a1``.
    """
    e = p_d - y
    if mode == "external":
        v_est, a_now = v_hat, a_hat
    elif mode == "velocity":
        v_est, zv = filtered_derivative(y, zv, time_constant, dt)
    else:
        v_est = (y - y1) / dt
    if mode == "acceleration":
        a_now, za = filtered_derivative((y - y1) / dt, za, time_constant, dt)
    elif mode != "external":
        a_now = (y - 2.0 * y1 + y2) / dt**2
    if mode in ("acceleration", "external"):
        acc = a_now if g.central else a1
    elif g.central:
        acc = a_now
    else:
        acc = (y1 - 2.0 * y2 + y3) / dt**2
    e_dot = v_d - v_est
    integral = integral + dt * (e + g.Kaw * (us1 - u1))
    return e, e_dot, acc, integral, zv, za, a_now


def controller_initial_state(p0):
    """Initial controller state for a loop that starts at rest at ``p0`` (shape (n_axes,)).

    Delayed measurements and the velocity-filter state equal ``p0``; previous commands, the integral,
    the acceleration-filter state and the previous acceleration are 0. Returns the flat state vector,
    ordered as :data:`CONTROLLER_STATES` (each block of n_axes values).
    """
    p0 = np.asarray(p0, dtype=float)
    z = np.zeros_like(p0)
    return np.concatenate([p0, p0, p0, z, z, z, p0, z, z])


def controller_kernel(gains, n_axes, dt, mode="difference", time_constant=None):
    """Kernel of :func:`controller_block`; ``gains`` fields may be batch arrays."""
    n = n_axes
    _v.choice("controller estimation mode", mode, ESTIMATION_MODES)
    if mode in ("velocity", "acceleration"):
        if time_constant is None:
            raise ParameterError(f"controller estimation mode {mode!r}: needs the filter's time_constant (s)")
        if np.any(np.asarray(time_constant, dtype=float) <= 0):
            raise ParameterError(f"filter.time_constant = {time_constant!r}: must be > 0")
    names = ["y", "p_d", "v_d", "a_d", "u_sat", "u_cmd"] + (["v_hat", "a_hat"] if mode == "external" else [])
    n_in = len(names)
    n_x = len(CONTROLLER_STATES)

    def split(x, u):
        xs = x.reshape(n_x, n, -1)
        us = u.reshape(n_in, n, -1)
        ext = dict(v_hat=us[6], a_hat=us[7]) if mode == "external" else {}
        return xs, us, ext

    def output(t, x, u):
        xs, us, ext = split(x, u)
        return controller_law(us[0], us[1], us[2], us[3], *xs, gains, dt, mode, time_constant, **ext)[0]

    def update(t, x, u):
        # The state update needs the estimates, not the command: the TSM term is not computed again.
        xs, us, ext = split(x, u)
        _, _, _, integral, zv, za, a_now = controller_estimates(
            us[0], us[1], us[2], *xs[:3], xs[3], xs[4], xs[5], xs[6], xs[7], xs[8], gains, dt, mode,
            time_constant, **ext)
        return np.concatenate([us[0], xs[0], xs[1], us[5], us[4], integral, zv, za,
                               np.broadcast_to(a_now, us[0].shape)])

    return Kernel(inputs=tuple(lab for s in names for lab in vector_labels(s, n)),
                  outputs=tuple(vector_labels("u", n)),
                  states=tuple(lab for s in CONTROLLER_STATES for lab in vector_labels(s, n)),
                  output=output, update=update,
                  direct=("y", "p_d", "v_d", "a_d", "v_hat", "a_hat"))


def controller_block(controller, n_axes, dt, *, name="ctrl", mode="difference", time_constant=None):
    """The controller as a discrete-time IO block.

    Parameters
    ----------
    controller : Controller
    n_axes : int
    dt : float
        Period L, s.
    name : str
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
    """
    kernel = controller_kernel(control_gains(controller), n_axes, dt, mode, time_constant)
    return io_block(kernel, name=name, dt=dt)
