"""Position sensor ``y = p + n`` and its measurement-noise source (reading 17).

The noise is drawn once, from a seeded :class:`numpy.random.Generator`, into a table with one value per
axis and sample; the source block plays the table back as a function of time. It is a separate block,
so the noise is a signal in the diagram.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from .. import _validate as _v
from ..errors import ParameterError
from ..limits import MAX_POSITION, MAX_SAMPLE_TIME, MAX_STEPS, MIN_SAMPLE_TIME
from .kernel import AXES, Kernel, io_block, section_from_params, section_params, vector_labels

if TYPE_CHECKING:
    import control
    from numpy.typing import ArrayLike

__all__ = ["Sensor", "SENSOR_PARAMS", "noise_table", "noise_kernel", "sensor_noise_kernel", "sensor_kernel",
           "noise_source", "sensor_noise_source", "sensor_block"]

NOISE_KINDS = ("none", "uniform", "gaussian")
#: The sensor's fields that are parameters (``sensor.noise``, ``sensor.amplitude``).
SENSOR_PARAMS = ("noise", "amplitude")


@dataclass(frozen=True)
class Sensor:
    """Measurement noise.

    Parameters
    ----------
    noise : {"none", "uniform", "gaussian"}
        ``uniform``: i.i.d. on [-amplitude, +amplitude] (the thesis's ±0.1 mm, reading 17);
        ``gaussian``: i.i.d. normal with standard deviation ``amplitude``. Default "none".
    amplitude : float
        Half-width or standard deviation, m (0 to :data:`~mrcontrol.limits.MAX_POSITION`; -0.0 is 0).
        Default 1e-4.
    """

    noise: str = "none"
    amplitude: float = 1e-4

    def __post_init__(self) -> None:
        _v.choice("sensor.noise", self.noise, NOISE_KINDS)
        # + 0.0 makes -0.0 plain 0.0, which numpy's generators take as a width (-0.0 they refuse)
        object.__setattr__(self, "amplitude",
                           _v.real("sensor.amplitude", self.amplitude, ge=0, le=MAX_POSITION) + 0.0)


def noise_table(sensor: Sensor, n_samples: int, n_axes: int, rng: np.random.Generator) -> np.ndarray:
    """Noise samples, m, shape (n_axes, n_samples); independent per axis and sample.

    Parameters
    ----------
    sensor : Sensor
        The noise kind and amplitude (reading 17).
    n_samples : int
        Samples per axis, 1 to ``MAX_STEPS + 1`` (:data:`~mrcontrol.limits.MAX_STEPS`: a run's periods
        and its first sample).
    n_axes : int
        Axes, 1 to 3 (x, y, z: ``len(mrcontrol.scenario.AXES)``).
    rng : numpy.random.Generator
        The only source of randomness; the same seed gives the same table.

    Returns
    -------
    ndarray, shape (n_axes, n_samples)
        Noise, m.

    Raises
    ------
    ParameterError
        If ``sensor`` is not a :class:`Sensor`, a size is not an integer in its range, or ``rng`` is not a
        :class:`numpy.random.Generator`.

    Examples
    --------
    >>> t = noise_table(Sensor("uniform", 1e-4), 1000, 1, np.random.default_rng(0))
    >>> t.shape, bool(np.abs(t).max() <= 1e-4)
    ((1, 1000), True)
    """
    _check_table(sensor, n_samples, n_axes, rng)
    if sensor.noise == "uniform":
        return rng.uniform(-sensor.amplitude, sensor.amplitude, size=(n_axes, n_samples))
    if sensor.noise == "gaussian":
        return rng.normal(0.0, sensor.amplitude, size=(n_axes, n_samples))
    return np.zeros((n_axes, n_samples))


def _check_table(sensor, n_samples, n_axes, rng):
    # noise_table's arguments, each refused in one line naming it
    if not isinstance(sensor, Sensor):
        raise ParameterError(f"noise_table: sensor = {_v.shown(sensor)}: must be a Sensor")
    _v.integer("noise_table: n_samples", n_samples, ge=1, le=MAX_STEPS + 1)
    _v.integer("noise_table: n_axes", n_axes, ge=1, le=len(AXES))
    if not isinstance(rng, np.random.Generator):
        raise ParameterError(f"noise_table: rng = {_v.shown(rng)}: must be a numpy.random.Generator "
                             "(numpy.random.default_rng(seed))")


def noise_kernel(table: ArrayLike, dt: float) -> Kernel:
    """Kernel of :func:`noise_source`: a table played back, without parameters.

    Parameters
    ----------
    table : array_like, shape (n_axes, n_samples)
        Noise, m, finite; 1 to 3 axes, at least one sample.
    dt : float
        Sample period, s (:data:`~mrcontrol.limits.MIN_SAMPLE_TIME` to :data:`~mrcontrol.limits.MAX_SAMPLE_TIME`).

    Returns
    -------
    Kernel
        ``p`` is the table with a member axis, shape (n_axes, n_samples, 1) (batched: B).

    Raises
    ------
    ParameterError
        If the table is not finite real numbers of that shape, or ``dt`` is out of its range.

    Examples
    --------
    >>> noise_kernel([[1e-5, 2e-5]], 0.002).output(0.002, None, None).tolist()
    [[2e-05]]
    """
    table = np.array(_v.real_array("noise_kernel: table", table))
    if table.ndim != 2 or not 1 <= table.shape[0] <= len(AXES) or table.shape[1] < 1:
        raise ParameterError(f"noise_kernel: table has shape {table.shape}: must be (n_axes, n_samples), "
                             f"1 to {len(AXES)} axes and at least one sample")
    table = table[:, :, None]
    table.setflags(write=False)
    return _playback(table, dt, {}, lambda values: table)


def _playback(table, dt, params, prepare, prepare_batch=None):
    dt = _v.real("noise source: dt", dt, ge=MIN_SAMPLE_TIME, le=MAX_SAMPLE_TIME)
    n_axes, n_samples = table.shape[:2]

    def output(t, x, u, p=table):
        return p[:, min(max(int(round(t / dt)), 0), n_samples - 1)]

    def timeline(times, p):
        # output's sample index at every time at once: np.rint rounds half to even, as round does
        index = np.clip(np.rint(np.asarray(times, dtype=float) / dt), 0, n_samples - 1).astype(np.intp)
        return p[:, index, 0]

    return Kernel(inputs=(), outputs=tuple(vector_labels("n", n_axes)), output=output, timeline=timeline,
                  params=params, prepare=prepare, prepare_batch=prepare_batch)


def sensor_noise_kernel(sensor: Sensor, n_samples: int, n_axes: int, dt: float, seed: int = 0) -> Kernel:
    """Kernel of :func:`sensor_noise_source`; its parameters are ``sensor.noise``, ``sensor.amplitude`` and
    ``simulation.seed``.

    Parameters
    ----------
    sensor : Sensor
        The noise kind and amplitude (the parameters' defaults).
    n_samples, n_axes : int
        Table size (structure: the run's length and axes).
    dt : float
        Sample period, s (:data:`~mrcontrol.limits.MIN_SAMPLE_TIME` to :data:`~mrcontrol.limits.MAX_SAMPLE_TIME`).
    seed : int
        Seed of ``numpy.random.default_rng`` that draws the table.

    Returns
    -------
    Kernel
        ``p`` is the table drawn by :func:`noise_table`, shape (n_axes, n_samples, 1).

    Examples
    --------
    >>> k = sensor_noise_kernel(Sensor("uniform", 1e-4), 10, 1, 0.002, seed=3)
    >>> sorted(k.params), k.prepared().shape
    (['sensor.amplitude', 'sensor.noise', 'simulation.seed'], (1, 10, 1))
    """
    def prepare(values):
        s = section_from_params(Sensor, "sensor", values, SENSOR_PARAMS)
        rng = np.random.default_rng(_v.integer("simulation.seed", values["simulation.seed"], ge=0, le=_v.MAX_SEED))
        return noise_table(s, n_samples, n_axes, rng)[:, :, None]

    def prepare_batch(members, block=64):
        # each member's table drawn into a block of member-major rows, and each block written into the
        # batch's table at once (B tables are never alive together; a block moves in long runs)
        table = np.empty((n_axes, n_samples, len(members)))
        rows = np.empty((min(block, len(members)), n_axes, n_samples))
        for j0 in range(0, len(members), block):
            chunk = members[j0:j0 + block]
            for i, values in enumerate(chunk):
                rows[i] = prepare(values)[:, :, 0]
            table[:, :, j0:j0 + len(chunk)] = rows[:len(chunk)].transpose(1, 2, 0)
        return table

    params = {**section_params("sensor", sensor, SENSOR_PARAMS), "simulation.seed": seed}
    return _playback(prepare(params), dt, params, prepare, prepare_batch)


def sensor_kernel(n_axes: int) -> Kernel:
    """Kernel of :func:`sensor_block`.

    Parameters
    ----------
    n_axes : int
        Number of modelled axes.

    Returns
    -------
    Kernel

    Examples
    --------
    >>> sensor_kernel(1).output(0.0, None, np.array([[1e-3], [1e-4]])).round(12).tolist()
    [[0.0011]]
    """
    def output(t, x, u, p=None):
        return u[:n_axes] + u[n_axes:]

    return Kernel(inputs=tuple(vector_labels("p", n_axes) + vector_labels("n", n_axes)),
                  outputs=tuple(vector_labels("y", n_axes)), output=output)


def noise_source(table: ArrayLike, dt: float, *, name: str = "noise") -> control.NonlinearIOSystem:
    """Noise source block: plays ``table[:, k]`` at ``t = k·dt``.

    Parameters
    ----------
    table : ndarray, shape (n_axes, n_samples)
        From :func:`noise_table`. Past its end the last column is held.
    dt : float
        Sample period, s (:data:`~mrcontrol.limits.MIN_SAMPLE_TIME` to :data:`~mrcontrol.limits.MAX_SAMPLE_TIME`).
    name : str
        System name.

    Returns
    -------
    control.NonlinearIOSystem
        Static (``dt=None``), outputs ``n[i]`` (m).

    Examples
    --------
    >>> src = noise_source(np.array([[1e-5, 2e-5]]), 0.002)
    >>> src.output_labels, src.output(1.0, [], []).tolist()
    (['n[0]'], [2e-05])
    """
    return io_block(noise_kernel(table, dt), name=name, dt=None)


def sensor_block(n_axes: int, *, name: str = "sensor") -> control.NonlinearIOSystem:
    """Sensor block ``y = p + n``: static (``dt=None``); inputs ``p[i]``, ``n[i]``; outputs ``y[i]`` (m).

    Parameters
    ----------
    n_axes : int
        Number of modelled axes.
    name : str
        System name.

    Returns
    -------
    control.NonlinearIOSystem

    Examples
    --------
    >>> sensor_block(1).input_labels
    ['p[0]', 'n[0]']
    """
    return io_block(sensor_kernel(n_axes), name=name, dt=None)


def sensor_noise_source(sensor: Sensor, n_samples: int, n_axes: int, dt: float, *, seed: int = 0,
                        name: str = "noise") -> control.NonlinearIOSystem:
    """Noise source block that draws its own table from ``sensor`` and ``seed`` (:func:`noise_table`).

    Parameters
    ----------
    sensor : Sensor
        The noise kind and amplitude.
    n_samples, n_axes : int
        Table size; past its end the last sample is held.
    dt : float
        Sample period, s (:data:`~mrcontrol.limits.MIN_SAMPLE_TIME` to :data:`~mrcontrol.limits.MAX_SAMPLE_TIME`).
    seed : int
        Seed of ``numpy.random.default_rng``.
    name : str
        System name.

    Returns
    -------
    control.NonlinearIOSystem
        Static (``dt=None``), outputs ``n[i]`` (m); parameters ``sensor.noise``, ``sensor.amplitude``,
        ``simulation.seed``, so ``params={"simulation.seed": 7}`` draws another table.

    Examples
    --------
    >>> src = sensor_noise_source(Sensor("uniform", 1e-4), 10, 1, 0.002)
    >>> a, b = src.output(0.0, [], []), src.output(0.0, [], [], params={"simulation.seed": 1})
    >>> bool(a[0] != b[0]), bool(abs(b[0]) <= 1e-4)
    (True, True)
    """
    return io_block(sensor_noise_kernel(sensor, n_samples, n_axes, dt, seed), name=name, dt=None)
