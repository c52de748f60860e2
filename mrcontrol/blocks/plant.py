"""The bead in the vessel (eq. 3-1): pure dynamics, the RK4 zero-order-hold step, and two IO blocks.

``m p̈ = V M u - F_d(v - v_f) - W_a ẑ + d`` per axis, with the forces of :mod:`mrcontrol.blocks.physics`.

python-control refuses to interconnect a continuous-time system (``dt=0``) with a discrete-time one
(``dt > 0``). The closed loop therefore uses :func:`sampled_plant`, a discrete-time block at the
controller period L that holds its inputs over each period and integrates with ``n_substeps`` classical
RK4 steps. :func:`continuous_plant` is the same model with ``dt=0``, for analysis on its own.

Arrays follow the package convention: axis first, batch dimensions after, ``(n_axes, *batch)``.
"""

from typing import NamedTuple

import numpy as np

from .kernel import Kernel, io_block, vector_labels
from .physics import GRAVITY, apparent_weight, drag_coefficients, drag_from_coefficients

__all__ = [
    "DEFAULT_SUBSTEPS",
    "PlantConstants",
    "plant_constants",
    "plant_acceleration",
    "rk4_hold_step",
    "plant_kernel",
    "continuous_plant",
    "sampled_plant",
]

#: RK4 sub-steps per 2 ms period, chosen by the convergence test in ``tests/blocks/test_plant.py``: over the
#: 5 s thesis run, the largest position difference from a 32-sub-step reference is 1.7e-8 m with 1
#: sub-step, 9.8e-10 m with 2 (too close to the 1e-9 m requirement), 1.9e-10 m with 3 and 5.9e-11 m
#: with 4. Three is the smallest count that meets 1e-9 m with a margin (5x).
DEFAULT_SUBSTEPS = 3


class PlantConstants(NamedTuple):
    """The plant's numbers in SI units, made once from the parameter dataclasses.

    Each field is a float or an array that broadcasts against the batch dimensions;
    ``weight`` has the axis first, like the state.
    """

    mass: object          #: m, kg
    force_gain: object    #: V M, N/(T/m)
    radius: object        #: r, m
    fluid_density: object  #: ρ_f, kg/m³
    viscosity: object     #: η, Pa·s
    drag_scale: object    #: factor on the drag
    weight: object        #: W_a ẑ, N, shape (n_axes, *batch)

    @property
    def drag(self):
        """The :class:`~mrcontrol.blocks.physics.DragCoefficients` of these constants."""
        return drag_coefficients(self.radius, self.fluid_density, self.viscosity, self.drag_scale)


def plant_constants(bead, blood, up, g=GRAVITY):
    """The :class:`PlantConstants` of a :class:`~mrcontrol.blocks.physics.Bead` and a
    :class:`~mrcontrol.blocks.physics.Blood` with ``up`` the +z unit vector in the model's axes."""
    up = np.asarray(up, dtype=float)
    w = apparent_weight(bead.radius, bead.density, blood.density, g)
    return PlantConstants(
        mass=float(bead.mass),
        force_gain=float(bead.volume * bead.magnetization),
        radius=bead.radius,
        fluid_density=blood.density,
        viscosity=blood.viscosity,
        drag_scale=blood.drag_scale,
        weight=float(w) * up,
    )


def plant_acceleration(v, u, v_f, d, k):
    """Acceleration p̈ (m/s²) of eq. 3-1.

    Parameters
    ----------
    v, u, v_f, d : array_like, shape (n_axes, *batch)
        Bead velocity (m/s), field gradient (T/m), flow velocity (m/s), disturbance force (N).
    k : PlantConstants
    """
    return _acceleration(v, k.force_gain * u - k.weight + d, v_f, k.drag, 1.0 / k.mass)


def _acceleration(v, held_force, v_f, drag, inv_mass):
    # eq. 3-1 with the forces that do not depend on v summed once per period
    return (held_force - drag_from_coefficients(v - v_f, drag)) * inv_mass


def rk4_hold_step(p, v, u, v_f, d, k, dt, n_substeps=DEFAULT_SUBSTEPS):
    """Integrate eq. 3-1 over one period ``dt`` with the inputs held (zero-order hold).

    Parameters
    ----------
    p, v : array_like, shape (n_axes, *batch)
        Position (m) and velocity (m/s) at the start of the period.
    u, v_f, d : array_like, shape (n_axes, *batch)
        Held inputs: field gradient (T/m), flow velocity (m/s), force (N).
    k : PlantConstants
    dt : float
        Period, s.
    n_substeps : int
        Classical RK4 steps per period.

    Returns
    -------
    p, v : ndarray
        State at the end of the period.
    """
    return _rk4(p, v, u, v_f, d, k.force_gain, k.weight, k.drag, 1.0 / k.mass, dt, n_substeps)


def _rk4(p, v, u, v_f, d, force_gain, weight, drag, inv_mass, dt, n_substeps):
    h = dt / n_substeps
    held = force_gain * u - weight + d
    for _ in range(n_substeps):
        a1 = _acceleration(v, held, v_f, drag, inv_mass)
        v2 = v + 0.5 * h * a1
        a2 = _acceleration(v2, held, v_f, drag, inv_mass)
        v3 = v + 0.5 * h * a2
        a3 = _acceleration(v3, held, v_f, drag, inv_mass)
        v4 = v + h * a3
        a4 = _acceleration(v4, held, v_f, drag, inv_mass)
        p = p + h / 6.0 * (v + 2.0 * v2 + 2.0 * v3 + v4)
        v = v + h / 6.0 * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
    return p, v


def plant_kernel(constants, n_axes, dt=None, n_substeps=DEFAULT_SUBSTEPS):
    """Kernel of the plant blocks: ``dt=None`` gives the continuous right-hand side, a period the
    sampled update (:func:`rk4_hold_step`). ``constants`` may hold batch arrays."""
    n = n_axes

    def split(x, u):
        return x[:n], x[n:], u[:n], u[n:2 * n], u[2 * n:]

    k = constants
    drag, inv_mass = k.drag, 1.0 / k.mass          # made once per kernel, not per step

    if dt is None:
        def update(t, x, u):
            p, v, uu, vf, d = split(x, u)
            return np.concatenate([v, _acceleration(v, k.force_gain * uu - k.weight + d, vf, drag, inv_mass)])
    else:
        def update(t, x, u):
            p, v, uu, vf, d = split(x, u)
            return np.concatenate(_rk4(p, v, uu, vf, d, k.force_gain, k.weight, drag, inv_mass, dt, n_substeps))

    def output(t, x, u):
        return x

    return Kernel(
        inputs=tuple(vector_labels("u", n) + vector_labels("v_f", n) + vector_labels("d", n)),
        outputs=tuple(vector_labels("p", n) + vector_labels("v", n)),
        states=tuple(vector_labels("p", n) + vector_labels("v", n)),
        output=output, update=update, direct=())


def continuous_plant(constants, n_axes, *, name="plant"):
    """Continuous-time bead model (``dt=0``), for analysis.

    Parameters
    ----------
    constants : PlantConstants
        From :func:`plant_constants` (float fields; ``weight`` of shape (n_axes,)).
    n_axes : int
    name : str

    Returns
    -------
    control.NonlinearIOSystem

    Notes
    -----
    States
        ``p[i]`` (m), ``v[i]`` (m/s).
    Inputs
        ``u[i]`` field gradient (T/m), ``v_f[i]`` flow velocity (m/s), ``d[i]`` force (N).
    Outputs
        ``p[i]``, ``v[i]``.
    Equations
        eq. 3-1 with eqs. 3-2 to 3-6 (readings 3, 18).
    """
    return io_block(plant_kernel(_column(constants), n_axes), name=name, dt=0)


def sampled_plant(constants, n_axes, dt, *, n_substeps=DEFAULT_SUBSTEPS, name="plant"):
    """Sampled bead model at the controller period ``dt``, inputs held over each period.

    Parameters
    ----------
    constants : PlantConstants
    n_axes : int
    dt : float
        Controller period L, s.
    n_substeps : int
        RK4 sub-steps per period (see :data:`DEFAULT_SUBSTEPS`).
    name : str

    Returns
    -------
    control.NonlinearIOSystem
        Discrete-time, with the signals of :func:`continuous_plant`. The state update is
        :func:`rk4_hold_step`; the output is the state (no feedthrough).
    """
    return io_block(plant_kernel(_column(constants), n_axes, dt, n_substeps), name=name, dt=dt)


def _column(constants):
    # The weight vector of an unbatched plant as a column, so it broadcasts against (n_axes, 1).
    w = np.asarray(constants.weight, dtype=float)
    return constants._replace(weight=w.reshape(-1, 1)) if w.ndim == 1 else constants
