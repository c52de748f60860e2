"""The desired error dynamics (eq. 2-9) and the sliding manifold (eq. 2-20) as transfer functions."""

from __future__ import annotations

from typing import Any

import control
import numpy as np

__all__ = ["desired_dynamics", "sliding_manifold"]


def desired_dynamics(Kd: float, Kp: float) -> dict[str, Any]:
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


def sliding_manifold(Kd: float, Kp: float) -> control.TransferFunction:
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
