"""The Kalman estimator ``kf`` (§3.4): a constant-acceleration Kalman filter per axis.

A ``filterpy`` Kalman filter on a constant-acceleration model of each axis, ``x = [p, v, a]``,
``F = [[1, L, L²/2], [0, 1, L], [0, 0, 1]]``, ``H = [1, 0, 0]``, with the process noise of a continuous
white jerk of spectral density q (``filterpy.common.Q_continuous_white_noise``) and the measurement
variance R. filterpy designs the filter (:func:`kalman_design`); the block runs the same predict/update
equations (the Joseph form filterpy uses) on numpy arrays, vectorised over axes and batch members, with
``x̂`` and ``P`` in the block's state, so one simulation never leaks into the next.

Tuning: R is the sensor's noise variance (a²/3 for uniform ±a, σ² for Gaussian) and should stay so. q sets
the bandwidth: a larger q trusts the measurement more (less lag, more noise in v̂ and â); a smaller q
smooths more. The acceleration of the bead changes by metres per second squared within milliseconds
when the controller reacts, so q must be large enough to follow it; ``mrcontrol compare-filters`` reports
what each setting costs.

The settings are the ``[filter]`` section (:class:`~mrcontrol.blocks.filter_section.Filter`). The kernel
skeleton, :func:`estimator_kernel`, serves the disturbance observer (:mod:`~mrcontrol.blocks.observer`)
too: its model is this one with the command as a known input.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from ..errors import ParameterError
from .filter_section import Filter
from .kernel import Kernel, io_block, section_from_params, section_params, vector_labels
from .sensor import SENSOR_PARAMS, Sensor

if TYPE_CHECKING:
    import control
    from filterpy.kalman import KalmanFilter
    from numpy.typing import ArrayLike

__all__ = [
    "KALMAN_NAME",
    "KALMAN_STATES",
    "KALMAN_COVARIANCE",
    "measurement_variance",
    "kalman_design",
    "kalman_step",
    "kalman_model",
    "kalman_update",
    "kalman_initial_state",
    "kalman_noise",
    "kalman_settings",
    "estimator_kernel",
    "kalman_kernel",
    "kalman_block",
]

#: The Kalman block's name in the loop.
KALMAN_NAME = "kf"
#: The Kalman block's estimate states (and outputs), per axis: x̂ = [p, v, a].
KALMAN_STATES = ("p_hat", "v_hat", "a_hat")
#: The Kalman block's covariance states, per axis: ``Pjk`` is row j, column k of P.
KALMAN_COVARIANCE = tuple(f"P{i}{j}" for i in range(3) for j in range(3))


def measurement_variance(sensor: Sensor, filt: Filter | None = None, floor: float = 1e-12) -> float:
    """Kalman R (m²): the filter's own value, else the sensor's noise variance, else ``floor``.

    Parameters
    ----------
    sensor : Sensor
        The sensor (:class:`~mrcontrol.blocks.sensor.Sensor`): a²/3 for uniform ±a, σ² for Gaussian.
    filt : Filter, optional
        Its ``measurement_variance``, when set, wins.
    floor : float
        The smallest R, m² (for a noise-free sensor). Default 1e-12.

    Returns
    -------
    float
        R, m².

    Examples
    --------
    >>> from mrcontrol.blocks.sensor import Sensor
    >>> measurement_variance(Sensor("uniform", 3e-4)), measurement_variance(Sensor())
    (3e-08, 1e-12)
    """
    if filt is not None and filt.measurement_variance is not None:
        return filt.measurement_variance
    if sensor.noise == "uniform":
        r = sensor.amplitude**2 / 3.0
    elif sensor.noise == "gaussian":
        r = sensor.amplitude**2
    else:
        r = 0.0
    return max(r, floor)


def kalman_design(dt: float, R: float, q: float, P0: ArrayLike | None = None) -> KalmanFilter:
    """The filterpy ``KalmanFilter`` of one axis: constant-acceleration model at period ``dt``.

    Parameters
    ----------
    dt : float
        Period L, s.
    R : float
        Measurement variance, m².
    q : float
        Spectral density of the white jerk, m²/s⁵.
    P0 : array_like (3, 3), optional
        Initial covariance; default diag(R, 1e-4, 1e2).

    Returns
    -------
    filterpy.kalman.KalmanFilter

    Examples
    --------
    >>> kf = kalman_design(0.002, 3e-9, 3e5)
    >>> kf.F[0].tolist(), kf.P.diagonal().tolist()
    ([1.0, 0.002, 2e-06], [3e-09, 0.0001, 100.0])
    """
    from filterpy.kalman import KalmanFilter

    kf = KalmanFilter(dim_x=3, dim_z=1)
    kf.F = np.array([[1.0, dt, 0.5 * dt * dt], [0.0, 1.0, dt], [0.0, 0.0, 1.0]])
    kf.H = np.array([[1.0, 0.0, 0.0]])
    kf.R = np.array([[float(R)]])
    kf.Q = kalman_noise(dt, q)
    kf.P = np.diag([float(R), 1e-4, 1e2]) if P0 is None else np.array(P0, dtype=float)
    return kf


def kalman_step(x: np.ndarray, P: np.ndarray, y: float | np.ndarray, F: ArrayLike, Q: ArrayLike, R: float | np.ndarray,
                drive: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Predict and update, vectorised: the equations of filterpy's ``predict()`` then ``update(y)``.

    Parameters
    ----------
    x : ndarray, shape (3, *batch)
        Posterior state [p, v, a] at k-1.
    P : ndarray, shape (3, 3, *batch)
        Posterior covariance at k-1.
    y : ndarray, shape batch
        Measurement at k, m.
    F : ndarray, shape (3, 3)
        State transition.
    Q : ndarray, shape (3, 3) or (3, 3, *batch)
        Process-noise covariance.
    R : float or ndarray, shape batch
        Measurement variance, m².
    drive : ndarray, shape (3, *batch), optional
        A known input term added to the prediction, ``x = F x + drive`` (the observer's command).

    Returns
    -------
    x, P : ndarray
        Posterior at k. The covariance update is the Joseph form ``(I - KH) P (I - KH)ᵀ + K R Kᵀ``.

    Examples
    --------
    >>> kf = kalman_design(0.002, 1e-8, 3e5)
    >>> x, P = kalman_step(np.zeros(3), kf.P, 1e-4, kf.F, kf.Q, 1e-8)
    >>> round(float(x[0]), 10)
    5.30075e-05
    """
    x, Qe = np.asarray(x), _expand(Q, P.ndim)
    return kalman_update(x, P, y, _model(F, x.ndim, P.ndim, Qe.ndim), Qe, R, drive)


def kalman_model(F: ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The constants of :func:`kalman_update` for the estimator kernels' arrays: F, F, I and H = [1, 0, 0].

    Each with two trailing unit axes, so that they broadcast against a state of shape (3, n_axes, B) and a
    covariance of shape (3, 3, n_axes, B).

    Parameters
    ----------
    F : array_like, shape (3, 3)
        The transition (:func:`kalman_design`'s).

    Returns
    -------
    tuple of four ndarray
        F for the state and F for the covariance, shape (3, 3, 1, 1); I, (3, 3, 1, 1); H, (1, 3, 1, 1).

    Examples
    --------
    >>> F, _, eye, h = kalman_model(kalman_design(0.002, 1.0, 1.0).F)
    >>> F[:, :, 0, 0][0].tolist(), eye.shape, h.shape
    ([1.0, 0.002, 2e-06], (3, 3, 1, 1), (1, 3, 1, 1))
    """
    return _model(F, 3, 4, 4)


def _model(F, ndim_x, ndim_P, ndim_Q):
    # F shaped for a state of ndim_x axes and for a covariance of ndim_P axes; I and H for the predicted
    # covariance (a batched Q may add axes to an unbatched P)
    F = np.asarray(F, dtype=float)
    ndim = max(ndim_P, ndim_Q)
    return (_expand(F, ndim_x + 1), _expand(F, ndim_P), np.eye(3).reshape((3, 3) + (1,) * (ndim - 2)),
            np.array([1.0, 0.0, 0.0]).reshape((1, 3) + (1,) * (ndim - 2)))


def kalman_update(x: np.ndarray, P: np.ndarray, y: float | np.ndarray, model: tuple[np.ndarray, ...],
                  Q: np.ndarray, R: float | np.ndarray,
                  drive: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """:func:`kalman_step` with its constants shaped beforehand (numba's numpy subset too).

    Parameters
    ----------
    x : ndarray, shape (3, *batch)
        Posterior state at k-1.
    P : ndarray, shape (3, 3, *batch)
        Posterior covariance at k-1.
    y : ndarray, shape batch
        Measurement at k, m.
    model : tuple of four ndarray
        F shaped against ``x[:, None]``, F, I and H = [1, 0, 0] shaped against ``P``
        (:func:`kalman_model` for the kernels' shapes).
    Q : ndarray
        Process-noise covariance, shaped against ``P``.
    R : float or ndarray, shape batch
        Measurement variance, m².
    drive : ndarray, shape (3, *batch), optional
        A known input term added to the prediction.

    Returns
    -------
    x, P : ndarray
        Posterior at k, the very numbers of :func:`kalman_step`.

    Examples
    --------
    >>> kf = kalman_design(0.002, 1e-8, 3e5)
    >>> x, P = kalman_update(np.zeros((3, 1, 1)), kf.P[:, :, None, None], np.full((1, 1), 1e-4),
    ...                      kalman_model(kf.F), kf.Q[:, :, None, None], 1e-8)
    >>> round(float(x[0, 0, 0]), 10)
    5.30075e-05
    """
    F_x, F, eye, h = model
    x = _product(F_x, x[:, None])[:, 0]
    if drive is not None:
        x = x + drive
    P = _product(_product(F, P), np.swapaxes(F, 0, 1)) + Q
    S = P[0, 0] + R
    K = P[:, 0] / S
    x = x + K * (y - x[0])
    ikh = eye - K[:, None] * h
    P = _product(_product(ikh, P), np.swapaxes(ikh, 0, 1)) + K[:, None] * K[None, :] * R
    return x, P


def _product(A, B):
    # The matrix product over the first two axes, C[i, k] = (A[i, 0] B[0, k] + A[i, 1] B[1, k]) + A[i, 2] B[2, k],
    # member by member on the trailing axes: elementwise operations in a fixed order, so that a member's
    # bits do not depend on how many members share the batch (einsum's and BLAS's sums do).
    return (A[:, 0:1] * B[0:1] + A[:, 1:2] * B[1:2]) + A[:, 2:3] * B[2:3]


def _expand(Q, ndim):
    # Trailing unit axes, so that a (3, 3) Q (shared) or (3, 3, *batch) Q broadcasts against P.
    Q = np.asarray(Q)
    return Q.reshape(Q.shape + (1,) * (ndim - Q.ndim))


def kalman_initial_state(p0: ArrayLike, P0: ArrayLike) -> np.ndarray:
    """Flat initial state of :func:`kalman_block`: x̂ = [p0, 0, 0] per axis, then P0 per axis.

    Parameters
    ----------
    p0 : array_like, shape (n_axes,)
        Start position, m.
    P0 : array_like, shape (3, 3)
        Initial covariance (see :func:`kalman_design`).

    Returns
    -------
    ndarray, shape (12 n_axes,)
        Ordered as the block's states: :data:`KALMAN_STATES`, then :data:`KALMAN_COVARIANCE`.

    Examples
    --------
    >>> x0 = kalman_initial_state([0.001], np.eye(3))
    >>> x0[:3].tolist(), x0[3:].tolist()
    ([0.001, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0])
    """
    p0 = np.asarray(p0)
    n = p0.size
    # Float because the zeros are; each of the 9 entries of P0 repeated once per axis.
    return np.concatenate([p0, np.zeros(2 * n), np.repeat(np.reshape(P0, 9), n)])


def kalman_noise(dt: float, q: float) -> np.ndarray:
    """The process-noise covariance Q of one axis: white jerk of spectral density ``q`` at period ``dt``.

    Parameters
    ----------
    dt : float
        Period L, s.
    q : float
        Spectral density, m²/s⁵.

    Returns
    -------
    ndarray, shape (3, 3)
        The Q of :func:`kalman_design` (filterpy's ``Q_continuous_white_noise``).

    Examples
    --------
    >>> Q = kalman_noise(0.002, 3e5)          # q times [[L⁵/20, L⁴/8, L³/6], …, [L³/6, L²/2, L]]
    >>> round(float(Q[2, 2]), 9), round(float(Q[0, 2] / Q[2, 2]), 12)     # q L, and L²/6
    (600.0, 6.66667e-07)
    """
    from filterpy.common import Q_continuous_white_noise

    return Q_continuous_white_noise(dim=3, dt=dt, spectral_density=float(q))


def kalman_settings(values: Mapping[str, Any], dt: float, sensor: Sensor | None = None,
                    names: Sequence[str] = ("measurement_variance", "process_noise"),
                    ) -> tuple[Filter, np.ndarray, float]:
    """One member's ``[filter]`` settings, Q and R, from parameter values (a Kalman kernel's ``prepare``).

    Parameters
    ----------
    values : mapping
        Parameter values by dotted name: ``filter.<name>`` for each of ``names`` and, with a ``sensor``,
        ``sensor.noise`` and ``sensor.amplitude``.
    dt : float
        Period L, s.
    sensor : Sensor, optional
        Given when the sensor's noise sets R (its parameters are then read from ``values``).
    names : sequence of str
        The ``[filter]`` fields to read; ``measurement_variance`` and ``process_noise`` among them.

    Returns
    -------
    filt : Filter
        The section made of those fields (which validates them).
    Q : ndarray, shape (3, 3, 1)
        The process noise :func:`kalman_noise` of ``filter.process_noise``, with the member axis.
    R : float
        The measurement variance, m² (:func:`measurement_variance`).

    Examples
    --------
    >>> f, Q, R = kalman_settings({"filter.measurement_variance": None, "filter.process_noise": 3e5,
    ...                            "sensor.noise": "uniform", "sensor.amplitude": 3e-4}, 0.002, Sensor())
    >>> Q.shape, round(float(Q[2, 2, 0]), 9), round(R, 20)
    ((3, 3, 1), 600.0, 3e-08)
    """
    filt = section_from_params(Filter, "filter", values, names)
    # None without a sensor: then the filter's own R is set, and measurement_variance reads no sensor
    s: Any = sensor and section_from_params(Sensor, "sensor", values, SENSOR_PARAMS)
    return filt, kalman_noise(dt, filt.process_noise)[:, :, None], measurement_variance(s, filt)


def estimator_kernel(n_axes: int, dt: float, step: Callable[..., tuple[np.ndarray, np.ndarray]],
                     estimates: Callable[..., np.ndarray], *, inputs: tuple[str, ...], outputs: tuple[str, ...],
                     states: tuple[str, ...], covariance: tuple[str, ...], params: dict[str, Any],
                     prepare: Callable[[Mapping[str, Any]], Any], memory: tuple[str, ...] = (),
                     direct: tuple[str, ...] | None = None) -> Kernel:
    """Kernel of a constant-acceleration Kalman estimator per axis: the Kalman block's and the observer's.

    :func:`kalman_kernel` and :func:`~mrcontrol.blocks.observer.observer_kernel` differ only in the
    ``step``, the ``estimates`` and the labels.

    The state is ``x̂`` (3 per axis), then the memory (one per axis for each base name of ``memory``),
    then the covariance P (9 per axis). At each sample the estimator runs ``step`` on the first input
    (the measured position ``y``); its outputs are ``estimates`` of the posterior. The memory holds the
    inputs after the first (the command u*), so that the step at k reads those of k-1.

    Parameters
    ----------
    n_axes : int
        Number of modelled axes.
    dt : float
        Period L, s: the transition F is :func:`kalman_design`'s.
    step : callable
        ``step(x, P, y, memory, model, Q, p) -> (x, P)``, the predict and update (e.g. :func:`kalman_update`,
        a function defined at module level for a kernel that compiles; ``model`` is :func:`kalman_model` of F):
        ``x`` of shape (3, n_axes, B), ``P`` (3, 3, n_axes, B), ``y`` (n_axes, B), ``memory`` the memory
        rows (len(memory) n_axes, B), ``Q`` = ``p[0]`` of shape (3, 3, 1, B), ``p`` what ``prepare``
        returns.
    estimates : callable
        ``estimates(x, memory, p)`` (module level too, for a kernel that compiles): the outputs, shape
        (len(outputs) n_axes, B), from the posterior x̂.
    inputs, outputs, states, covariance, memory : tuple of str
        Base names (each a vector over the axes): of the inputs (``y`` first), the outputs, the 3
        estimate states, the 9 covariance states (row by row) and the memory states (one per input
        after ``y``).
    params : dict
        Parameter name → default value.
    prepare : callable
        ``prepare(values) -> p`` with ``p[0]`` the process noise Q of shape (3, 3, 1) (see
        :func:`kalman_settings`).
    direct : tuple of str or None
        The inputs the outputs read directly (None: all).

    Returns
    -------
    Kernel

    Examples
    --------
    A Kalman filter whose output is its velocity estimate alone:

    >>> k = estimator_kernel(1, 0.002, lambda x, P, y, m, model, Q, p: kalman_update(x, P, y, model, Q, p[1]),
    ...                      lambda x, m, p: x[1], inputs=("y",), outputs=("v_hat",), states=KALMAN_STATES,
    ...                      covariance=KALMAN_COVARIANCE, params={},
    ...                      prepare=lambda values: (kalman_noise(0.002, 3e5)[:, :, None], 1e-8))
    >>> k.outputs, len(k.states)
    (('v_hat[0]',), 12)
    """
    n, m = n_axes, len(memory)
    model = kalman_model(kalman_design(dt, 1.0, 1.0).F)      # the step's constants, shaped once
    p0 = prepare(params)

    def output(t, x, u, p=p0):
        xs, _, mem = _advance(x, u, p, n, m, model, step)
        return estimates(xs, mem, p)

    def update(t, x, u, p=p0):
        xs, P, _ = _advance(x, u, p, n, m, model, step)
        if m:
            return np.concatenate((xs.reshape(3 * n, -1), u[n:], P.reshape(9 * n, -1)))
        return np.concatenate((xs.reshape(3 * n, -1), P.reshape(9 * n, -1)))

    def labels(names):
        return tuple(lab for s in names for lab in vector_labels(s, n))

    return Kernel(inputs=labels(inputs), outputs=labels(outputs), states=labels(states + memory + covariance),
                  output=output, update=update, direct=direct, params=params, prepare=prepare)


def _advance(x, u, p, n, m, model, step):
    # an estimator kernel's step: its estimate (3, n, B), memory (m n, B) and covariance (3, 3, n, B) rows
    xs = x[:3 * n].reshape(3, n, -1)
    mem = x[3 * n:(3 + m) * n]
    P = x[(3 + m) * n:].reshape(3, 3, n, -1)
    xs, P = step(xs, P, u[:n].reshape(n, -1), mem, model, p[0][:, :, None, :], p)
    return xs, P, mem


def kalman_kernel(n_axes: int, dt: float, R: float | None, q: float, sensor: Sensor | None = None) -> Kernel:
    """Kernel of :func:`kalman_block`.

    Its parameters are ``filter.measurement_variance`` (R) and ``filter.process_noise`` (q), and with a
    ``sensor`` also ``sensor.noise`` and ``sensor.amplitude``, from which R comes when it is None
    (:func:`measurement_variance`).

    Parameters
    ----------
    n_axes : int
        Number of modelled axes.
    dt : float
        Period L, s.
    R : float or None
        Measurement variance, m² (> 0); None takes it from ``sensor``.
    q : float
        Process-noise spectral density, m²/s⁵ (> 0).
    sensor : Sensor, optional
        The sensor whose noise sets R when ``R`` is None.

    Returns
    -------
    Kernel
        ``p`` is ``(Q, R)``: Q of shape (3, 3, 1), R in m².

    Examples
    --------
    >>> k = kalman_kernel(1, 0.002, 1e-8, 3e5)
    >>> k.outputs, len(k.states), k.params
    (('p_hat[0]', 'v_hat[0]', 'a_hat[0]'), 12, {'filter.measurement_variance': 1e-08, 'filter.process_noise': 300000.0})
    """
    params = {"filter.measurement_variance": R, "filter.process_noise": q}
    if sensor is not None:
        params.update(section_params("sensor", sensor, SENSOR_PARAMS))
    elif R is None:
        raise ParameterError("kalman_kernel: R = None needs the sensor whose noise sets it")

    def prepare(values):
        _, Q, R = kalman_settings(values, dt, sensor)
        return Q, R

    return estimator_kernel(n_axes, dt, _kalman_estimator_step, _kalman_estimates, inputs=("y",), outputs=KALMAN_STATES,
                            states=KALMAN_STATES, covariance=KALMAN_COVARIANCE, params=params, prepare=prepare)


def _kalman_estimator_step(x, P, y, memory, model, Q, p):
    # the Kalman kernel's step: kalman_step's numbers
    return kalman_update(x, P, y, model, Q, p[1])


def _kalman_estimates(x, memory, p):
    # the Kalman kernel's outputs: the posterior, (3 n_axes, B)
    return x.reshape(3 * x.shape[1], -1)


def kalman_block(n_axes: int, dt: float, R: float | None, q: float, *, sensor: Sensor | None = None,
                 name: str = KALMAN_NAME) -> control.NonlinearIOSystem:
    """Kalman estimator block: ``y[i]`` → ``p_hat[i]``, ``v_hat[i]``, ``a_hat[i]``.

    Parameters
    ----------
    n_axes : int
        Number of modelled axes.
    dt : float
        Period L, s.
    R : float or None
        Measurement variance, m² (> 0); None takes it from ``sensor`` (:func:`measurement_variance`).
    q : float
        Process-noise spectral density (white jerk), m²/s⁵ (> 0).
    sensor : Sensor, optional
        The sensor whose noise sets R when ``R`` is None; its ``sensor.noise`` and ``sensor.amplitude``
        then become parameters of the block too.
    name : str
        System name.

    Returns
    -------
    control.NonlinearIOSystem
        Discrete-time. The output is the posterior after the measurement at k (direct feedthrough).

    Notes
    -----
    States
        ``p_hat[i]``, ``v_hat[i]``, ``a_hat[i]`` (posterior at k-1), then ``Pjk[i]`` the covariance.
        The initial estimate and covariance P_0 are the block's initial state, not a parameter: give
        them with :func:`kalman_initial_state` (``X0`` of ``control.input_output_response``).
    Equations
        Constant-acceleration Kalman filter; predict and Joseph-form update as in filterpy.

    Examples
    --------
    >>> blk = kalman_block(1, 0.002, 1e-8, 3e5)
    >>> blk.output_labels, blk.state_labels[3:5]
    (['p_hat[0]', 'v_hat[0]', 'a_hat[0]'], ['P00[0]', 'P01[0]'])
    """
    return io_block(kalman_kernel(n_axes, dt, R, q, sensor), name=name, dt=dt)
