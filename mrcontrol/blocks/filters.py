"""Filters against measurement noise (§2.4.3, §3.4): a first-order low-pass block and a Kalman estimator.

**Low-pass filter.** A first-order filter ``T_c ẏ = u - y`` discretised by backward Euler at the period
L: ``y_k = α u_k + (1 - α) y_{k-1}`` with ``α = L / (T_c + L)``. This is eq. 2-36 with the printed τ
read as the ratio L / T_c (reading 13): ``τ/(1+τ) = α``. Its DC gain is 1 and its step response is
``1 - (1 - α)^{k+1}``, whose time constant ``L / ln(1 + L/T_c)`` is T_c + L/2 to first order. It sits on
the measured position (``feedback``, location 1 of Fig. 3-13) or on the command (``command``,
location 2, where the TDC's previous command is the filtered one; eq. 2-37).

**Filtered differentiator.** :func:`filtered_derivative` is the same low-pass in the form
``s / (T_c s + 1)`` of eq. 3-18 (reading 22); the controller calls it for its ``velocity`` and
``acceleration`` estimates (reading 23). :data:`PLACEMENT_ESTIMATES` says, for each placement, which
estimation mode the controller runs.

**Kalman estimator.** A ``filterpy`` Kalman filter on a constant-acceleration model of each axis,
``x = [p, v, a]``, ``F = [[1, L, L²/2], [0, 1, L], [0, 0, 1]]``, ``H = [1, 0, 0]``, with the process noise
of a continuous white jerk of spectral density q (``filterpy.common.Q_continuous_white_noise``) and the
measurement variance R. filterpy designs the filter (:func:`kalman_design`); the block runs the same
predict/update equations (the Joseph form filterpy uses) on numpy arrays, vectorised over axes and
batch members, with ``x̂`` and ``P`` in the block's state, so one simulation never leaks into the next.

Tuning: R is the sensor's noise variance (a²/3 for uniform ±a, σ² for Gaussian) and should stay so. q sets
the bandwidth: a larger q trusts the measurement more (less lag, more noise in v̂ and â); a smaller q
smooths more. The acceleration of the bead changes by metres per second squared within milliseconds
when the controller reacts, so q must be large enough to follow it; ``mrcontrol compare-filters`` reports
what each setting costs.
"""

from dataclasses import dataclass

import numpy as np

from .. import _validate as _v
from .kernel import Kernel, io_block, section_from_params, section_params, vector_labels
from .sensor import SENSOR_PARAMS, Sensor
from ..errors import ParameterError

__all__ = [
    "PLACEMENT_ESTIMATES",
    "PLACEMENTS",
    "KALMAN_NAME",
    "KALMAN_STATES",
    "KALMAN_COVARIANCE",
    "PRIORS",
    "filtered_derivative",
    "Filter",
    "lowpass_alpha",
    "lowpass_kernel",
    "lowpass_block",
    "kalman_design",
    "kalman_step",
    "kalman_initial_state",
    "kalman_noise",
    "kalman_kernel",
    "kalman_block",
    "measurement_variance",
]

#: Where a filter can sit (the keys, in order) and the controller's estimation mode each one needs
#: (the values; see :data:`mrcontrol.blocks.controller.ESTIMATION_MODES`): ``difference`` backward
#: differences (eqs. 2-32, 2-33), ``velocity`` / ``acceleration`` a filtered differentiator (eq. 3-18)
#: for that estimate, ``external`` the estimates of the Kalman block.
PLACEMENT_ESTIMATES = {
    "none": "difference",
    "feedback": "difference",
    "command": "difference",
    "velocity": "velocity",
    "acceleration": "acceleration",
    "kalman": "external",
    "observer": "external",
}
#: Where a filter can sit.
PLACEMENTS = tuple(PLACEMENT_ESTIMATES)
#: Where the observer's disturbance estimate starts (``filter.prior``): at 0, or from the model.
PRIORS = ("none", "model")

#: The Kalman block's name in the loop.
KALMAN_NAME = "kf"
#: The Kalman block's estimate states (and outputs), per axis: x̂ = [p, v, a].
KALMAN_STATES = ("p_hat", "v_hat", "a_hat")
#: The Kalman block's covariance states, per axis: ``Pjk`` is row j, column k of P.
KALMAN_COVARIANCE = tuple(f"P{i}{j}" for i in range(3) for j in range(3))


def _covariance(name, value):
    try:
        m = np.asarray(value, dtype=float)
        if np.asarray(value).dtype.kind not in "iuf":     # booleans and strings are not variances
            m = None
    except (TypeError, ValueError, OverflowError):      # OverflowError: an int past the largest float
        m = None
    if m is not None and m.shape == (3,):
        m = np.diag(m)
    if m is None or m.shape != (3, 3) or not np.all(np.isfinite(m)):
        raise ParameterError(f"{name} = {_v.shown(value)}: must be 3 variances or a 3x3 matrix")
    big = np.max(np.abs(m))
    c = m / big if big > 1e307 else m    # near the largest float c + cᵀ overflows: judge m scaled to 1
    # Symmetry to rounding, relative to each entry (variances here span 1e-9 m² to 1e2 (m/s²)²).
    asym = np.abs(c - c.T) > 1e-12 * np.maximum(np.abs(c), np.abs(c.T)) + 1e-300
    # Positive definite: the eigenvalues of c + cᵀ (twice the symmetric part) are all > 0 (an all-zero
    # matrix fails here too).
    if asym.any() or np.any(np.linalg.eigvalsh(c + c.T) <= 0):
        raise ParameterError(f"{name} = {value!r}: must be symmetric positive definite")
    return tuple(map(tuple, m.tolist()))


@dataclass(frozen=True)
class Filter:
    """The ``[filter]`` section.

    Parameters
    ----------
    placement : {"none", "feedback", "command", "velocity", "acceleration", "kalman", "observer"}
        Default "none". ``observer`` is the input-aware disturbance observer
        (:mod:`mrcontrol.blocks.observer`).
    time_constant : float
        T_c of the low-pass filter or the filtered differentiator, s (> 0). Default 0.01 (§3.4).
    measurement_variance : float or None
        Kalman (and observer) R, m² (> 0). None (default) takes it from the sensor's noise spec.
    process_noise : float
        Kalman q, the spectral density of the white jerk, m²/s⁵ (> 0); for the observer, of the white
        rate of change of its disturbance d (the same units). Default 3e5: with the default
        (Fig. 3-5b) gains under ±0.1 mm noise and 70 mT/m it keeps the 95th-percentile peak error over
        seeds 0-49 at 0.56 mm (q = 1e3 lags: 1.72 mm).
    initial_covariance : 3 variances, a 3x3 matrix, or None
        Kalman P_0 for (p, v, a) in m², (m/s)², (m/s²)² (the observer's for (p, v, d)); must be
        symmetric positive definite. None (default) is diag(R, 1e-4, 1e2).
    input_gain : float or None
        The observer's b̄ in p̈ = b̄ u* + d, (m/s²)/(T/m) (> 0). None (default) is 1/Ḡ, the controller's
        own input gain.
    prior : {"none", "model"}
        Where the observer's d̂ starts: ``none`` (default) at 0, model-free; ``model`` at the bead's
        acceleration at rest with no command (weight, the flow's drag at t = 0, the disturbance): a model
        assumption.
    """

    placement: str = "none"
    time_constant: float = 0.01
    measurement_variance: object = None
    process_noise: float = 3e5
    initial_covariance: object = None
    input_gain: object = None
    prior: str = "none"

    def __post_init__(self):
        _v.choice("filter.placement", self.placement, PLACEMENTS)
        object.__setattr__(self, "time_constant", _v.real("filter.time_constant", self.time_constant, gt=0))
        if self.measurement_variance is not None:
            object.__setattr__(self, "measurement_variance",
                               _v.real("filter.measurement_variance", self.measurement_variance, gt=0))
        object.__setattr__(self, "process_noise", _v.real("filter.process_noise", self.process_noise, gt=0))
        if self.initial_covariance is not None:
            object.__setattr__(self, "initial_covariance",
                               _covariance("filter.initial_covariance", self.initial_covariance))
        if self.input_gain is not None:
            object.__setattr__(self, "input_gain", _v.real("filter.input_gain", self.input_gain, gt=0))
        _v.choice("filter.prior", self.prior, PRIORS)


def measurement_variance(sensor, filt=None, floor=1e-12):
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


def filtered_derivative(s, z, time_constant, dt):
    """One step of the filtered differentiator of eq. 3-18, discretised by backward Euler (reading 22).

    ``z_k = α s_k + (1 - α) z_{k-1}`` with ``α = L / (T_c + L)`` is the low-pass state and
    ``(s_k - z_k) / T_c`` the derivative estimate, i.e. ``s / (T_c s + 1)``; as T_c → 0 it becomes the
    backward difference ``(s_k - s_{k-1}) / L``.

    Parameters
    ----------
    s : float or array_like, shape (n_axes, *batch)
        The signal at k (m for a position, m/s for a velocity).
    z : float or array_like, shape (n_axes, *batch)
        The filter state z_{k-1}, in the unit of ``s``.
    time_constant : float or array_like, shape batch
        T_c, s (> 0).
    dt : float
        Period L, s.

    Returns
    -------
    derivative, z : ndarray
        The derivative estimate (unit of ``s`` per second) and the new state z_k.

    Examples
    --------
    >>> d, z = filtered_derivative(1.0, 0.5, 0.008, 0.002)
    >>> round(float(d), 9), round(float(z), 12)
    (50.0, 0.6)
    """
    alpha = dt / (time_constant + dt)
    z = alpha * s + (1.0 - alpha) * z
    return (s - z) / time_constant, z


def lowpass_alpha(time_constant, dt):
    """Backward-Euler gain ``α = L / (T_c + L)`` (the τ/(1+τ) of eq. 2-36, reading 13).

    Parameters
    ----------
    time_constant : float or array_like, shape batch
        T_c, s.
    dt : float
        Period L, s.

    Returns
    -------
    ndarray
        α, dimensionless.

    Examples
    --------
    >>> round(float(lowpass_alpha(0.008, 0.002)), 12)
    0.2
    """
    return dt / (np.asarray(time_constant, dtype=float) + dt)


def lowpass_kernel(time_constant, n_axes, dt, signal="y"):
    """Kernel of :func:`lowpass_block`; its parameter is ``filter.time_constant``.

    Parameters
    ----------
    time_constant : float
        T_c, s (> 0): the parameter's default.
    n_axes : int
        Number of modelled axes.
    dt : float
        Period L, s.
    signal : str
        Base name of the filtered signal.

    Returns
    -------
    Kernel
        ``p`` is the gain α of :func:`lowpass_alpha`.

    Examples
    --------
    >>> k = lowpass_kernel(0.008, 1, 0.002, signal="u")
    >>> k.states, round(float(k.output(0.0, np.zeros((1, 1)), np.ones((1, 1)))[0, 0]), 12)
    (('u_f[0]',), 0.2)
    """
    def prepare(values):
        return lowpass_alpha(_v.real("filter.time_constant", values["filter.time_constant"], gt=0), dt)

    def output(t, x, u, p=lowpass_alpha(time_constant, dt)):
        return p * u + (1.0 - p) * x

    # The state is the previous output, so the update is the output itself.
    out = tuple(vector_labels(f"{signal}_f", n_axes))
    return Kernel(inputs=tuple(vector_labels(signal, n_axes)), outputs=out, states=out,
                  output=output, update=output, params={"filter.time_constant": time_constant},
                  prepare=prepare)


def lowpass_block(time_constant, n_axes, dt, *, signal="y", name="lpf"):
    """First-order low-pass filter block (backward Euler, eq. 2-36 with reading 13).

    Parameters
    ----------
    time_constant : float
        T_c, s (> 0).
    n_axes : int
        Number of modelled axes.
    dt : float
        Period L, s.
    signal : str
        Base name of the filtered signal: inputs ``{signal}[i]``, outputs ``{signal}_f[i]``.
    name : str
        System name.

    Returns
    -------
    control.NonlinearIOSystem

    Notes
    -----
    States
        ``{signal}_f[i]``: the previous output.
    Inputs / Outputs
        ``{signal}[i]`` → ``{signal}_f[i] = α {signal} + (1 - α) {signal}_f,prev``, α = L / (T_c + L).
    Equations
        eq. 2-36 (reading 13); direct feedthrough.

    Examples
    --------
    >>> blk = lowpass_block(0.008, 1, 0.002)
    >>> blk.output_labels, round(float(blk.output(0.0, [0.0], [1.0])[0]), 12)
    (['y_f[0]'], 0.2)
    """
    _v.real("filter.time_constant", time_constant, gt=0)
    return io_block(lowpass_kernel(time_constant, n_axes, dt, signal), name=name, dt=dt)


def kalman_design(dt, R, q, P0=None):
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


def kalman_step(x, P, y, F, Q, R, drive=None):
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
    F = np.asarray(F, dtype=float)
    x = _product(_expand(F, np.ndim(x) + 1), np.asarray(x)[:, None])[:, 0]
    if drive is not None:
        x = x + drive
    Fe = _expand(F, P.ndim)
    P = _product(_product(Fe, P), Fe.swapaxes(0, 1)) + _expand(Q, P.ndim)
    S = P[0, 0] + R
    K = P[:, 0] / S
    x = x + K * (y - x[0])
    eye = np.eye(3).reshape((3, 3) + (1,) * (P.ndim - 2))
    ikh = eye - K[:, None] * np.array([1.0, 0.0, 0.0]).reshape((1, 3) + (1,) * (P.ndim - 2))
    P = _product(_product(ikh, P), ikh.swapaxes(0, 1)) + K[:, None] * K[None, :] * R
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


def kalman_initial_state(p0, P0):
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


def kalman_noise(dt, q):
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


def kalman_kernel(n_axes, dt, R, q, sensor=None):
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
    n = n_axes
    F = kalman_design(dt, 1.0, 1.0).F
    params = {"filter.measurement_variance": R, "filter.process_noise": q}
    if sensor is not None:
        params.update(section_params("sensor", sensor, SENSOR_PARAMS))
    elif R is None:
        raise ParameterError("kalman_kernel: R = None needs the sensor whose noise sets it")

    def prepare(values):
        filt = section_from_params(Filter, "filter", values, ("measurement_variance", "process_noise"))
        s = sensor and section_from_params(Sensor, "sensor", values, SENSOR_PARAMS)
        return kalman_noise(dt, filt.process_noise)[:, :, None], measurement_variance(s, filt)

    def step(x, u, p):
        xs = x[:3 * n].reshape(3, n, -1)
        P = x[3 * n:].reshape(3, 3, n, -1)
        return kalman_step(xs, P, u.reshape(n, -1), F, p[0][:, :, None, :], p[1])

    p0 = prepare(params)

    def output(t, x, u, p=p0):
        xs, _ = step(x, u, p)
        return xs.reshape(3 * n, -1)

    def update(t, x, u, p=p0):
        xs, P = step(x, u, p)
        return np.concatenate([xs.reshape(3 * n, -1), P.reshape(9 * n, -1)])

    P_labels = [lab for s in KALMAN_COVARIANCE for lab in vector_labels(s, n)]
    x_labels = [lab for s in KALMAN_STATES for lab in vector_labels(s, n)]
    return Kernel(inputs=tuple(vector_labels("y", n)), outputs=tuple(x_labels),
                  states=tuple(x_labels + P_labels), output=output, update=update, params=params,
                  prepare=prepare)


def kalman_block(n_axes, dt, R, q, *, sensor=None, name=KALMAN_NAME):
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
