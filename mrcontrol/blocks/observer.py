"""The input-aware disturbance observer ``obs``: a Kalman filter that knows the command.

Per axis the model is ``p̈ = b̄ u* + d``: u* is the saturated command the actuator applies (an input of
the block), b̄ the input gain and d the lumped disturbance (weight, drag, flow and any external force)
as a random walk. With the command held over each period L the model is exact for constant d:

    x = [p, v, d],   x_{k+1} = F x_k + B b̄ u*_k + w_k,   F = [[1, L, L²/2], [0, 1, L], [0, 0, 1]],
    B = [L²/2, L, 0],   y_k = p_k + n_k,

with the process noise of a continuous white rate of change of d of spectral density q
(:func:`~mrcontrol.blocks.kalman.kalman_noise`, the same Q as the Kalman block's white jerk) and the
measurement variance R of the sensor. At sample k the block predicts with the command of the last period
u*_{k-1} (kept in its state), updates with y_k, and outputs ``p_hat``, ``v_hat`` and
``a_hat = b̄ u*_{k-1} + d̂``: the acceleration over the last period, the ``p̈_{t-L}`` of the TDC law, which
reads it in its ``external`` mode (with the ``central`` acceleration estimate, the value of sample k; with
``delayed``, the one of sample k-1). The law does not change.

**Input gain.** ``filter.input_gain`` is b̄ in (m/s²)/(T/m). Its default (None) is ``1/Ḡ``, the input gain
the TDC law itself assumes (Ḡ is its known part of ``m/(V M)``), so the observer knows nothing the
controller does not. A value of one's own, for example the bead's ``V M / m``, is a model assumption.

**Prior.** ``filter.prior = "model"`` starts d̂ at the bead's acceleration at rest with no command, from
its apparent weight, the drag of the flow at t = 0 and the disturbance then (eq. 3-1): a model
assumption. The default ``"none"`` starts d̂ at 0, which is model-free like the TDC.

All state (x̂, P and u*_{k-1}) lives in the block's state vector.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from .. import _validate as _v
from ..errors import ParameterError
from .filter_section import PRIORS
from .kalman import estimator_kernel, kalman_settings, kalman_step, kalman_update
from .kernel import io_block, section_params
from .sensor import SENSOR_PARAMS

if TYPE_CHECKING:
    import control
    from numpy.typing import ArrayLike

    from .filter_section import Filter
    from .kernel import Kernel
    from .sensor import Sensor

__all__ = ["OBSERVER_NAME", "OBSERVER_STATES", "OBSERVER_COVARIANCE", "OBSERVER_OUTPUTS", "PRIORS",
           "observer_input_gain", "observer_step", "observer_kernel", "observer_block", "observer_initial_state"]

#: The observer's block name in the loop.
OBSERVER_NAME = "obs"
#: Its estimate states per axis: x̂ = [p, v, d], then the last period's command u*_{k-1}.
OBSERVER_STATES = ("p_obs", "v_obs", "d_obs", "u_prev")
#: Its covariance states per axis: ``Qjk`` is row j, column k of P.
OBSERVER_COVARIANCE = tuple(f"Q{i}{j}" for i in range(3) for j in range(3))
#: Its outputs per axis: the estimates the law reads, and the disturbance estimate.
OBSERVER_OUTPUTS = ("p_hat", "v_hat", "a_hat", "d_hat")


def observer_input_gain(input_gain: float | None, Gbar: float | Sequence[float]) -> float | np.ndarray:
    """b̄ in (m/s²)/(T/m): ``input_gain`` when given, else ``1/Ḡ`` (per axis for per-axis Ḡ).

    Parameters
    ----------
    input_gain : float or None
        ``filter.input_gain`` (> 0), or None.
    Gbar : float or tuple of float
        ``controller.Gbar``, (T/m)/(m/s²).

    Returns
    -------
    float or ndarray, shape (n_axes, 1)

    Raises
    ------
    ParameterError
        If ``input_gain`` is not a number > 0, or it is None and 1/Ḡ overflows.

    Examples
    --------
    >>> observer_input_gain(None, 0.001), observer_input_gain(243.75, 0.001)
    (1000.0, 243.75)
    """
    if input_gain is not None:
        return _v.real("filter.input_gain", input_gain, gt=0)
    with np.errstate(divide="ignore", over="ignore"):
        b = 1.0 / np.asarray(Gbar, dtype=float)
    if not np.all(np.isfinite(b)):       # a Ḡ below 1/1.798e308: its b̄ is infinite and every d̂ NaN
        g = list(Gbar) if isinstance(Gbar, tuple) else Gbar
        raise ParameterError(f"controller.Gbar = {g!r}: the observer's b̄ = 1/Gbar overflows; give "
                             "filter.input_gain, or a Gbar of at least 5.563e-309")
    return b[:, None] if np.ndim(b) else float(b)        # per axis: a tuple, or a list through params


def observer_step(x: np.ndarray, P: np.ndarray, y: float | np.ndarray, u_prev: float | np.ndarray, F: ArrayLike,
                  Q: ArrayLike, R: float | np.ndarray, b: float | np.ndarray,
                  dt: float) -> tuple[np.ndarray, np.ndarray]:
    """One predict (with the command) and update: the Kalman equations of
    :func:`~mrcontrol.blocks.kalman.kalman_step` with the input term ``B b̄ u*``.

    Parameters
    ----------
    x : ndarray, shape (3, *batch)
        Posterior [p, v, d] at k-1 (m, m/s, m/s²).
    P : ndarray, shape (3, 3, *batch)
        Its covariance.
    y : ndarray, shape batch
        Measurement at k, m.
    u_prev : ndarray, shape batch
        The command applied over the last period, u*_{k-1}, T/m.
    F, Q : ndarray
        Transition (3, 3) and process noise (3, 3) or (3, 3, *batch).
    R : float or ndarray
        Measurement variance, m².
    b : float or ndarray
        Input gain b̄, (m/s²)/(T/m).
    dt : float
        Period L, s.

    Returns
    -------
    x, P : ndarray
        Posterior at k.

    Examples
    --------
    >>> from mrcontrol.blocks.kalman import kalman_design
    >>> kf = kalman_design(0.002, 1e-12, 1.0)
    >>> x = np.array([0.0, 0.0, -8.0])            # d = -8 m/s², held by b̄ u* = 8
    >>> x1, _ = observer_step(x, kf.P * 0, 0.0, 8.0 / 250.0, kf.F, kf.Q * 0, 1e-12, 250.0, 0.002)
    >>> np.round(x1, 12).tolist()
    [0.0, 0.0, -8.0]
    """
    return kalman_step(x, P, y, F, Q, R, _drive(b, u_prev, dt))


def _drive(b, u_prev, dt):
    # the prediction's input term B b̄ u* of observer_step
    bu = b * u_prev
    return np.stack((0.5 * dt * dt * bu, dt * bu, np.zeros_like(bu)))


def observer_kernel(n_axes: int, dt: float, filt: Filter, sensor: Sensor | None = None,
                    Gbar: float | Sequence[float] | None = None) -> Kernel:
    """Kernel of :func:`observer_block`.

    Its parameters are ``filter.process_noise`` (q), ``filter.measurement_variance`` (R; with a
    ``sensor``, also ``sensor.noise`` and ``sensor.amplitude``, from which R comes when it is None) and
    ``filter.input_gain`` (b̄; with ``Gbar``, also ``controller.Gbar``, from which b̄ comes when it is None).

    Parameters
    ----------
    n_axes : int
        Number of modelled axes.
    dt : float
        Period L, s.
    filt : Filter
        The settings (the parameters' defaults).
    sensor : Sensor, optional
        The sensor whose noise sets R when ``filt.measurement_variance`` is None.
    Gbar : float or tuple, optional
        The controller's Ḡ, which sets b̄ when ``filt.input_gain`` is None.

    Returns
    -------
    Kernel
        Inputs ``y[i]`` and ``u_sat[i]`` (only ``y`` feeds through); ``p`` is ``(Q, R, b̄, L)``.

    Examples
    --------
    >>> from mrcontrol.blocks.filter_section import Filter
    >>> k = observer_kernel(1, 0.002, Filter(measurement_variance=1e-8), Gbar=0.001)
    >>> k.inputs, k.outputs
    (('y[0]', 'u_sat[0]'), ('p_hat[0]', 'v_hat[0]', 'a_hat[0]', 'd_hat[0]'))
    >>> sorted(k.params)
    ['controller.Gbar', 'filter.input_gain', 'filter.measurement_variance', 'filter.process_noise']
    """
    if filt.input_gain is None and Gbar is None:
        raise ParameterError("filter.input_gain = None: the observer needs the controller's Gbar to take 1/Gbar")
    if filt.measurement_variance is None and sensor is None:
        raise ParameterError("filter.measurement_variance = None: the observer needs the sensor whose noise sets R")
    params: dict[str, Any] = {"filter.measurement_variance": filt.measurement_variance,
                              "filter.process_noise": filt.process_noise, "filter.input_gain": filt.input_gain}
    if sensor is not None:
        params.update(section_params("sensor", sensor, SENSOR_PARAMS))
    if Gbar is not None:
        params["controller.Gbar"] = Gbar

    def prepare(values):
        f, Q, R = kalman_settings(values, dt, sensor, ("measurement_variance", "process_noise", "input_gain"))
        return Q, R, observer_input_gain(f.input_gain, values.get("controller.Gbar", Gbar)), dt

    return estimator_kernel(n_axes, dt, _observer_estimator_step, _observer_estimates, inputs=("y", "u_sat"),
                            outputs=OBSERVER_OUTPUTS,
                            states=OBSERVER_STATES[:3], memory=OBSERVER_STATES[3:], covariance=OBSERVER_COVARIANCE,
                            direct=("y",), params=params, prepare=prepare)


def _observer_estimator_step(x, P, y, u_prev, model, Q, p):
    # the observer kernel's step: observer_step's numbers (p is (Q, R, b̄, L))
    return kalman_update(x, P, y, model, Q, p[1], _drive(p[2], u_prev, p[3]))


def _observer_estimates(x, u_prev, p):
    # the observer kernel's outputs: p̂, v̂, the acceleration b̄ u* + d̂, and d̂, each (n_axes, B)
    b_u = np.broadcast_to(p[2] * u_prev, x[2].shape)
    return np.concatenate((x[0], x[1], b_u + x[2], x[2]))


def observer_block(n_axes: int, dt: float, filt: Filter, *, sensor: Sensor | None = None,
                   Gbar: float | Sequence[float] | None = None,
                   name: str = OBSERVER_NAME) -> control.NonlinearIOSystem:
    """The disturbance observer as a discrete-time block: ``y[i]``, ``u_sat[i]`` → ``p_hat[i]``,
    ``v_hat[i]``, ``a_hat[i]``, ``d_hat[i]``.

    Parameters
    ----------
    n_axes : int
        Number of modelled axes.
    dt : float
        Period L, s.
    filt : Filter
        ``process_noise`` q (the spectral density of the white rate of change of d, in the units of the
        Kalman block's white jerk), ``measurement_variance`` R (m²), ``input_gain`` b̄ ((m/s²)/(T/m)).
    sensor : Sensor, optional
        Sets R when ``filt.measurement_variance`` is None.
    Gbar : float or tuple, optional
        The controller's Ḡ; b̄ = 1/Ḡ when ``filt.input_gain`` is None.
    name : str
        System name.

    Returns
    -------
    control.NonlinearIOSystem
        Discrete-time; the output is the posterior after the measurement at k (direct feedthrough from
        ``y`` only: ``u_sat`` enters the state update).

    Notes
    -----
    States
        ``p_obs[i]``, ``v_obs[i]``, ``d_obs[i]`` (posterior at k-1), ``u_prev[i]`` (u*_{k-1}), then the
        covariance ``Qjk[i]``; see :func:`observer_initial_state`.

    Examples
    --------
    >>> from mrcontrol.blocks.filter_section import Filter
    >>> blk = observer_block(1, 0.002, Filter(measurement_variance=1e-8, input_gain=250.0))
    >>> blk.input_labels, blk.output_labels[2], blk.nstates
    (['y[0]', 'u_sat[0]'], 'a_hat[0]', 13)
    """
    return io_block(observer_kernel(n_axes, dt, filt, sensor, Gbar), name=name, dt=dt)


def observer_initial_state(p0: ArrayLike, P0: ArrayLike, d0: ArrayLike = 0.0) -> np.ndarray:
    """Flat initial state of :func:`observer_block`: x̂ = [p0, 0, d0], u*_{-1} = 0, then P0.

    Parameters
    ----------
    p0 : array_like, shape (n_axes,)
        Start position, m.
    P0 : array_like, shape (3, 3)
        Initial covariance of [p, v, d] (m², (m/s)², (m/s²)²).
    d0 : float or array_like, shape (n_axes,)
        Initial disturbance estimate, m/s²: 0 without a prior.

    Returns
    -------
    ndarray, shape (13 n_axes,)

    Examples
    --------
    >>> observer_initial_state([0.0], np.eye(3), -8.5)[:4].tolist()
    [0.0, 0.0, -8.5, 0.0]
    """
    p0 = np.asarray(p0, dtype=float)
    n = p0.size
    d0 = np.broadcast_to(np.asarray(d0, dtype=float), (n,))
    return np.concatenate([p0, np.zeros(n), d0, np.zeros(n), np.repeat(np.reshape(P0, 9), n)])
