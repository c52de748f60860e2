"""The sampled TDC / TDC+TSM controller with anti-windup (eqs. 2-15, 2-28 to 2-33), as math and as a block.

At each sample k (period L) with measurement y_k:

* error ``e = p_d - y`` and its rate ``ė = v_d - (y_k - y_{k-1}) / L`` (eq. 2-32, errata 7);
* acceleration estimate ``p̈_{t-L}``: ``delayed`` (default, errata 6)
  ``(y_{k-1} - 2 y_{k-2} + y_{k-3}) / L²``, or ``central`` ``(y_k - 2 y_{k-1} + y_{k-2}) / L²``;
* integral ``I_k = I_{k-1} + L (e_k + K_aw (u*_{k-1} - u_{k-1}))`` (rectangle rule; the anti-windup term
  of eq. 2-30 uses the last period's saturated and unsaturated commands, which are the ones known);
* sliding variable ``x = ė + K_d e + K_p I`` (eqs. 2-20, 2-30);
* command ``u = u_prev + Ḡ (p̈_d - p̈_{t-L} + K_d ė + K_p e + K_tsm |x|^γ sat(λ x))`` (eq. 2-28/2-29 with
  p̈_d, errata 4; sat is ``clip(·, -1, 1)``, errata 9), where ``u_prev`` is the previous **saturated**
  command u* with TDC anti-windup (errata 12) and the previous unsaturated one without.

The ``tdc`` law is the same with the TSM term off (eq. 2-15).
"""

from dataclasses import dataclass
from typing import NamedTuple

import control
import numpy as np

from . import _validate as _v

__all__ = [
    "Controller",
    "ControlGains",
    "CONTROLLER_STATES",
    "control_gains",
    "controller_law",
    "controller_initial_state",
    "controller_block",
]

LAWS = ("tdc", "tdc-tsm")
ACCELERATION_ESTIMATES = ("delayed", "central")

#: Names of the controller's per-axis states, in the order they are stored.
CONTROLLER_STATES = ("y1", "y2", "y3", "u1", "us1", "integral")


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
        Use the previous saturated command in the TDC term (errata 12). Default False.
    acceleration_estimate : {"delayed", "central"}
        Finite-difference form of p̈_{t-L} (errata 6). Default "delayed".
    """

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
        object.__setattr__(self, "Gbar", _v.real("controller.Gbar", self.Gbar, gt=0))
        for name in ("Kd", "Kp", "Ktsm", "Kaw"):
            object.__setattr__(self, name, _v.real(f"controller.{name}", getattr(self, name), ge=0))
        object.__setattr__(self, "gamma", _v.real("controller.gamma", self.gamma, gt=0, lt=1))
        object.__setattr__(self, "lam", _v.real("controller.lam", self.lam, gt=0))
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


def control_gains(c):
    """The :class:`ControlGains` of a :class:`Controller` (the one place settings become numbers)."""
    return ControlGains(
        Gbar=c.Gbar, Kd=c.Kd, Kp=c.Kp,
        Ktsm=c.Ktsm if c.law == "tdc-tsm" else 0.0,
        gamma=c.gamma, lam=c.lam, Kaw=c.Kaw,
        tdc_antiwindup=1.0 if c.tdc_antiwindup else 0.0,
        central=c.acceleration_estimate == "central",
    )


def controller_law(y, p_d, v_d, a_d, y1, y2, y3, u1, us1, integral, g, dt):
    """One sample of the control law.

    Parameters
    ----------
    y : array_like, shape (n_axes, *batch)
        Measured position y_k, m.
    p_d, v_d, a_d : array_like, shape (n_axes, *batch)
        Desired position (m), velocity (m/s) and acceleration (m/s²).
    y1, y2, y3 : array_like, shape (n_axes, *batch)
        Measurements y_{k-1}, y_{k-2}, y_{k-3}, m.
    u1, us1 : array_like, shape (n_axes, *batch)
        Previous unsaturated command u_{k-1} and saturated command u*_{k-1}, T/m.
    integral : array_like, shape (n_axes, *batch)
        I_{k-1}, m·s.
    g : ControlGains
    dt : float
        Period L, s.

    Returns
    -------
    u : ndarray
        Command u_k, T/m (before saturation).
    integral : ndarray
        I_k.
    """
    e = p_d - y
    e_dot = v_d - (y - y1) / dt
    if g.central:
        acc = (y - 2.0 * y1 + y2) / dt**2
    else:
        acc = (y1 - 2.0 * y2 + y3) / dt**2
    integral = integral + dt * (e + g.Kaw * (us1 - u1))
    x = e_dot + g.Kd * e + g.Kp * integral
    tsm = g.Ktsm * np.abs(x) ** g.gamma * np.clip(g.lam * x, -1.0, 1.0)
    u_prev = g.tdc_antiwindup * us1 + (1.0 - g.tdc_antiwindup) * u1
    u = u_prev + g.Gbar * (a_d - acc + g.Kd * e_dot + g.Kp * e + tsm)
    return u, integral


def controller_initial_state(p0):
    """Initial controller state for a loop that starts at rest at ``p0`` (shape (n_axes,)).

    Delayed measurements equal ``p0``, previous commands and the integral are 0. Returns the flat
    state vector, ordered as :data:`CONTROLLER_STATES` (each block of n_axes values).
    """
    p0 = np.asarray(p0, dtype=float)
    z = np.zeros_like(p0)
    return np.concatenate([p0, p0, p0, z, z, z])


def controller_block(controller, n_axes, dt, *, name="ctrl"):
    """The controller as a discrete-time IO block.

    Parameters
    ----------
    controller : Controller
    n_axes : int
    dt : float
        Period L, s.
    name : str

    Returns
    -------
    control.NonlinearIOSystem

    Notes
    -----
    States
        ``y1[i], y2[i], y3[i]`` delayed measurements (m); ``u1[i]``, ``us1[i]`` previous unsaturated and
        saturated commands (T/m); ``integral[i]`` (m·s). See :func:`controller_initial_state`.
    Inputs
        ``y[i]`` measured position (m); ``p_d[i]``, ``v_d[i]``, ``a_d[i]`` (m, m/s, m/s²);
        ``u_sat[i]`` the saturated command fed back from the actuator (T/m).
    Outputs
        ``u[i]`` command, T/m. It depends on ``y`` and the trajectory directly, not on ``u_sat``.
    Equations
        2-15, 2-20, 2-28 to 2-33 (errata 4, 6, 7, 9, 11, 12).
    """
    n = n_axes
    g = control_gains(controller)
    inputs = [f"{s}[{i}]" for s in ("y", "p_d", "v_d", "a_d", "u_sat") for i in range(n)]
    states = [f"{s}[{i}]" for s in CONTROLLER_STATES for i in range(n)]

    def law(x, u):
        x = np.asarray(x, dtype=float).reshape(len(CONTROLLER_STATES), n)
        y, p_d, v_d, a_d, u_sat = np.asarray(u, dtype=float).reshape(5, n)
        cmd, integral = controller_law(y, p_d, v_d, a_d, *x, g, dt)
        return x, y, u_sat, cmd, integral

    def updfcn(t, x, u, params):
        xs, y, u_sat, cmd, integral = law(x, u)
        return np.concatenate([y, xs[0], xs[1], cmd, u_sat, integral])

    def outfcn(t, x, u, params):
        return law(x, u)[3]

    return control.NonlinearIOSystem(updfcn, outfcn, inputs=inputs, outputs=[f"u[{i}]" for i in range(n)],
                                     states=states, dt=dt, name=name)
