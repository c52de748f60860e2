"""Position sensor ``y = p + n`` and its measurement-noise source (errata 17).

The noise is drawn once, from a seeded :class:`numpy.random.Generator`, into a table with one value per
axis and sample; the source block plays the table back as a function of time. It is a separate block,
so the noise is a signal in the diagram.
"""

from dataclasses import dataclass

import control
import numpy as np

from . import _validate as _v

__all__ = ["Sensor", "noise_table", "noise_source", "sensor_block"]

NOISE_KINDS = ("none", "uniform", "gaussian")


@dataclass(frozen=True)
class Sensor:
    """Measurement noise.

    Parameters
    ----------
    noise : {"none", "uniform", "gaussian"}
        ``uniform``: i.i.d. on [-amplitude, +amplitude] (the thesis's ±0.1 mm, errata 17);
        ``gaussian``: i.i.d. normal with standard deviation ``amplitude``. Default "none".
    amplitude : float
        Half-width or standard deviation, m (>= 0). Default 1e-4.
    """

    noise: str = "none"
    amplitude: float = 1e-4

    def __post_init__(self):
        _v.choice("sensor.noise", self.noise, NOISE_KINDS)
        object.__setattr__(self, "amplitude", _v.real("sensor.amplitude", self.amplitude, ge=0))


def noise_table(sensor, n_samples, n_axes, rng):
    """Noise samples, m, shape (n_axes, n_samples); independent per axis and sample.

    Parameters
    ----------
    sensor : Sensor
    n_samples, n_axes : int
    rng : numpy.random.Generator
        The only source of randomness; the same seed gives the same table.
    """
    if sensor.noise == "uniform":
        return rng.uniform(-sensor.amplitude, sensor.amplitude, size=(n_axes, n_samples))
    if sensor.noise == "gaussian":
        return rng.normal(0.0, sensor.amplitude, size=(n_axes, n_samples))
    return np.zeros((n_axes, n_samples))


def noise_source(table, dt, *, name="noise"):
    """Noise source block: plays ``table[:, k]`` at ``t = k·dt``.

    Parameters
    ----------
    table : ndarray, shape (n_axes, n_samples)
        From :func:`noise_table`. Past its end the last column is held.
    dt : float
        Sample period, s.
    name : str

    Returns
    -------
    control.NonlinearIOSystem
        Static (``dt=None``), outputs ``n[i]`` (m).
    """
    table = np.array(table, dtype=float)
    table.setflags(write=False)
    n_axes, n_samples = table.shape

    def outfcn(t, x, u, params):
        k = min(max(int(round(t / dt)), 0), n_samples - 1)
        return table[:, k]

    return control.NonlinearIOSystem(None, outfcn, inputs=0, outputs=[f"n[{i}]" for i in range(n_axes)],
                                     dt=None, name=name)


def sensor_block(n_axes, *, name="sensor"):
    """Sensor block ``y = p + n``: static (``dt=None``); inputs ``p[i]``, ``n[i]``; outputs ``y[i]`` (m)."""

    def outfcn(t, x, u, params):
        u = np.asarray(u, dtype=float)
        return u[:n_axes] + u[n_axes:]

    return control.NonlinearIOSystem(
        None, outfcn, inputs=[f"{s}[{i}]" for s in ("p", "n") for i in range(n_axes)],
        outputs=[f"y[{i}]" for i in range(n_axes)], dt=None, name=name)
