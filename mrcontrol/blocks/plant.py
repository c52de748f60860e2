"""The bead in the vessel (eq. 3-1): pure dynamics, the RK4 zero-order-hold step, and two IO blocks.

``m p̈ = V M u - F_d(v - v_f) - W_a ẑ + d`` per axis, with the forces of :mod:`mrcontrol.blocks.physics`.

python-control refuses to interconnect a continuous-time system (``dt=0``) with a discrete-time one
(``dt > 0``). The closed loop therefore uses :func:`sampled_plant`, a discrete-time block at the
controller period L that holds its inputs over each period and integrates with ``n_substeps`` classical
RK4 steps. :func:`continuous_plant` is the same model with ``dt=0``, for analysis on its own.

Arrays follow the package convention: axis first, batch dimensions after, ``(n_axes, *batch)``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np

from ..sampling import rk4_steps
from .kernel import Kernel, io_block, section_from_params, section_params, vector_labels
from .physics import (
    GRAVITY,
    Bead,
    Blood,
    DragCoefficients,
    apparent_weight,
    drag_coefficients,
    drag_from_coefficients,
    unchecked_magnetic_force,
)

if TYPE_CHECKING:
    import control
    from numpy.typing import ArrayLike

__all__ = [
    "rk4_substeps",
    "DEFAULT_SUBSTEPS",
    "PLANT_NAME",
    "PLANT_STATES",
    "PLANT_INPUTS",
    "BEAD_PARAMS",
    "BLOOD_PARAMS",
    "PlantConstants",
    "PlantParameters",
    "plant_constants",
    "plant_parameters",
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

#: The plant's block name in the loop.
PLANT_NAME = "plant"
#: The plant's per-axis states, which are also its outputs: position p (m), velocity v (m/s).
PLANT_STATES = ("p", "v")
#: The plant's per-axis inputs: field gradient u (T/m), flow velocity v_f (m/s), force d (N).
PLANT_INPUTS = ("u", "v_f", "d")
#: The bead's and the blood's fields that are parameters of the plant (``bead.radius``, ``blood.viscosity``, …).
BEAD_PARAMS = ("radius", "density", "magnetization")
BLOOD_PARAMS = ("viscosity", "density", "drag_scale")


class PlantConstants(NamedTuple):
    """The plant's numbers in SI units, made once from the parameter dataclasses.

    Each field is a float or an array that broadcasts against the batch dimensions;
    ``weight`` has the axis first, like the state.
    """

    mass: Any          #: m, kg
    force_gain: Any    #: V M, N/(T/m)
    radius: Any        #: r, m
    fluid_density: Any  #: ρ_f, kg/m³
    viscosity: Any     #: η, Pa·s
    drag_scale: Any    #: factor on the drag
    weight: Any        #: W_a ẑ, N, shape (n_axes, *batch)

    @property
    def drag(self) -> DragCoefficients:
        """The :class:`~mrcontrol.blocks.physics.DragCoefficients` of these constants."""
        return drag_coefficients(self.radius, self.fluid_density, self.viscosity, self.drag_scale)


def plant_constants(bead: Bead, blood: Blood, up: ArrayLike, g: float = GRAVITY) -> PlantConstants:
    """The :class:`PlantConstants` of a bead and the blood (eq. 3-1 with eqs. 3-2 to 3-6).

    Parameters
    ----------
    bead : Bead
        The bead (:class:`~mrcontrol.blocks.physics.Bead`).
    blood : Blood
        The blood (:class:`~mrcontrol.blocks.physics.Blood`).
    up : array_like, shape (n_axes,)
        The +z unit vector in the model's axes (the weight acts along -up).
    g : float
        Gravity, m/s². Default :data:`~mrcontrol.blocks.physics.GRAVITY`.

    Returns
    -------
    PlantConstants
        Float fields; ``weight`` of shape (n_axes,).

    Examples
    --------
    >>> from mrcontrol.blocks.physics import Bead, Blood
    >>> k = plant_constants(Bead(), Blood(), [1.0])
    >>> round(k.mass * 1e9, 3), round(k.force_gain * 1e6, 4), round(float(k.weight[0]) * 1e6, 4)
    (904.779, 220.5398, 7.6998)
    """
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


def plant_acceleration(v: ArrayLike, u: ArrayLike, v_f: ArrayLike, d: ArrayLike, k: PlantConstants) -> np.ndarray:
    """Acceleration p̈ (m/s²) of eq. 3-1.

    Parameters
    ----------
    v, u, v_f, d : array_like, shape (n_axes, *batch)
        Bead velocity (m/s), field gradient (T/m), flow velocity (m/s), disturbance force (N).
    k : PlantConstants
        From :func:`plant_constants`; ``weight`` with the axis first.

    Returns
    -------
    ndarray, shape (n_axes, *batch)
        p̈, m/s².

    Examples
    --------
    >>> from mrcontrol.blocks.physics import Bead, Blood
    >>> k = plant_constants(Bead(), Blood(), [1.0])
    >>> round(float(plant_acceleration(np.zeros((1, 1)), np.zeros((1, 1)), 0.0, 0.0, k)[0, 0]), 4)
    -8.5102
    """
    p = _parameters(k)               # the weight as given: (n_axes,) for 1-D arrays, a column for batches
    return _acceleration(v, _held_acceleration(u, d, k.force_gain, k.weight, p.inv_mass), v_f, p.drag_per_mass)


def _held_acceleration(u, d, force_gain, weight, inv_mass):
    # The forces that do not depend on v, summed once per period and divided by the mass:
    # (V M u - W_a ẑ + d) / m. The magnetic force is physics.magnetic_force with V M already multiplied
    # out (force_gain), so its magnetization is 1.
    return (unchecked_magnetic_force(u, force_gain, 1.0) - weight + d) * inv_mass     # unchecked: once per period


def _acceleration(v, held, v_f, drag_per_mass):
    # eq. 3-1: the held part less the drag, both per unit mass (the drag coefficients divided by m once)
    return held - drag_from_coefficients(v - v_f, drag_per_mass)


def rk4_hold_step(p: ArrayLike, v: ArrayLike, u: ArrayLike, v_f: ArrayLike, d: ArrayLike, k: PlantConstants,
                  dt: float, n_substeps: int = DEFAULT_SUBSTEPS) -> tuple[np.ndarray, np.ndarray]:
    """Integrate eq. 3-1 over one period ``dt`` with the inputs held (zero-order hold).

    Parameters
    ----------
    p, v : array_like, shape (n_axes, *batch)
        Position (m) and velocity (m/s) at the start of the period.
    u, v_f, d : array_like, shape (n_axes, *batch)
        Held inputs: field gradient (T/m), flow velocity (m/s), force (N).
    k : PlantConstants
        From :func:`plant_constants`; ``weight`` with the axis first.
    dt : float
        Period, s.
    n_substeps : int
        Classical RK4 steps per period.

    Returns
    -------
    p, v : ndarray
        State at the end of the period.

    Examples
    --------
    >>> from mrcontrol.blocks.physics import Bead, Blood
    >>> k = plant_constants(Bead(), Blood(), [1.0])
    >>> hover = np.full((1, 1), float(k.weight[0] / k.force_gain))      # V M u = W_a
    >>> p, v = rk4_hold_step(np.zeros((1, 1)), np.zeros((1, 1)), hover, np.zeros((1, 1)), 0.0, k, 0.002)
    >>> round(float(p[0, 0]), 15), round(float(v[0, 0]), 15)
    (0.0, 0.0)
    """
    x = _rk4(p, v, u, v_f, d, _parameters(k), rk4_steps(dt, n_substeps), n_substeps)
    n = len(x) // 2
    return x[:n], x[n:]


#: From this many members on, the RK4 works in place in one workspace per period: at 10 000 members
#: that is 20 % faster than new arrays at every operation (they no longer stream through the cache).
#: For few members numpy's in-place operations cost more than new arrays (2.6x for one member), so
#: there the RK4 makes new ones. Both do the same operations in the same order: the same bits.
IN_PLACE_MEMBERS = 256


def _rk4(p, v, u, v_f, d, params, steps, n_substeps):
    # mrcontrol.sampling.rk4_hold on x = (p, v), dx/dt = (v, a), specialised to eq. 3-1: the same stages,
    # stage sums (k1 + k4) + 2 (k2 + k3) and step constants (rk4_steps), so the same bits
    # (tests/blocks/test_plant_rk4.py); the position stages, which the acceleration never reads, are
    # skipped, and the held part of the acceleration is computed once per period (eq. 3-1 as
    # _acceleration writes it, inlined). ``steps`` is rk4_steps(dt, n_substeps). Returns the next state
    # stacked, (2 n_axes, B). (In numba's numpy subset too: no star arguments, no keyword ``out``.)
    k = params.constants
    held = _held_acceleration(u, d, k.force_gain, k.weight, params.inv_mass)
    c = params.drag_per_mass
    shape = np.broadcast_shapes(np.shape(p), np.shape(v), np.shape(v_f), np.shape(held), np.shape(c.stokes),
                                np.shape(c.form), np.shape(c.newton), np.shape(c.reynolds_root),
                                np.shape(c.form_per_root), np.shape(c.inverse_root))
    members = 1
    for size in shape[1:]:
        members *= size
    if len(shape) > 1 and members >= IN_PLACE_MEMBERS:
        return _rk4_in_place(p, v, v_f, held, c, shape, steps, n_substeps)
    p, v = rk4_substeps(p, v, v_f, held, c, steps, n_substeps)
    return _stacked(p, v)


def rk4_substeps(p: np.ndarray, v: np.ndarray, v_f: Any, held: Any, c: DragCoefficients,
                 steps: tuple[Any, Any, Any, Any], n_substeps: int) -> tuple[np.ndarray, np.ndarray]:
    """The RK4 sub-steps of one period on eq. 3-1, new arrays at every operation (the plant's few-member path).

    Parameters
    ----------
    p, v : ndarray, shape (n_axes, *batch)
        Position (m) and velocity (m/s) at the start of the period.
    v_f : ndarray, shape (n_axes, *batch)
        Flow velocity held over the period, m/s.
    held : ndarray, shape (n_axes, *batch)
        The part of the acceleration that does not depend on the velocity, m/s² (``(V M u - W_a + d) / m``).
    c : DragCoefficients
        The drag coefficients divided by the mass (:class:`PlantParameters` ``drag_per_mass``).
    steps : tuple
        ``rk4_steps(dt, n_substeps)``: h, h/2, h/6 and 2 (s, s, s, 1).
    n_substeps : int

    Returns
    -------
    p, v : ndarray
        At the end of the period; the stages summed ``(k1 + k4) + 2 (k2 + k3)``, as
        :func:`mrcontrol.sampling.rk4_hold` sums them.

    Examples
    --------
    A bead at rest in still blood with its weight balanced (``held`` = 0) stays at rest:

    >>> from mrcontrol.blocks.physics import Bead, Blood
    >>> from mrcontrol.sampling import rk4_steps
    >>> c = plant_parameters(plant_constants(Bead(), Blood(), [1.0])).drag_per_mass
    >>> zero = np.zeros((1, 1))
    >>> p, v = rk4_substeps(zero + 1e-4, zero, zero, zero, c, rk4_steps(0.002, 3), 3)
    >>> float(p[0, 0]), float(v[0, 0])
    (0.0001, 0.0)
    """
    drag, (h, half, sixth, two) = drag_from_coefficients, steps
    for _ in range(n_substeps):
        a1 = held - drag(v - v_f, c)
        v2 = v + half * a1
        a2 = held - drag(v2 - v_f, c)
        v3 = v + half * a2
        a3 = held - drag(v3 - v_f, c)
        v4 = v + h * a3
        a4 = held - drag(v4 - v_f, c)
        p = p + sixth * ((v + v4) + two * (v2 + v3))
        v = v + sixth * ((a1 + a4) + two * (a2 + a3))
    return p, v


def _stacked(p, v):
    # (p, v) stacked, (2 n_axes, B); p alone may be wider
    if p.shape == v.shape:
        return np.concatenate((p, v))
    shape = np.broadcast_shapes(p.shape, v.shape)
    return np.concatenate((np.broadcast_to(p, shape), np.broadcast_to(v, shape)))


def _rk4_in_place(p, v, v_f, held, c, shape, steps, n_substeps):
    # _rk4's substeps, operation for operation, with the stages written in place in one workspace
    # (the outputs of numpy's functions given positionally, as numba's subset takes them)
    work = np.empty((8,) + shape)
    dv, a1, a2, a3, a4, v2, v3, v4 = work[0], work[1], work[2], work[3], work[4], work[5], work[6], work[7]
    x = np.empty((2 * shape[0],) + shape[1:])
    h, half, sixth, two = steps
    for i in range(n_substeps):
        _acceleration_in(v, a1, dv, v_f, held, c)
        np.multiply(half, a1, v2)
        _acceleration_in(np.add(v2, v, v2), a2, dv, v_f, held, c)
        np.multiply(half, a2, v3)
        _acceleration_in(np.add(v3, v, v3), a3, dv, v_f, held, c)
        np.multiply(h, a3, v4)
        _acceleration_in(np.add(v4, v, v4), a4, dv, v_f, held, c)
        v4 += v
        v2 += v3
        v2 *= two
        v4 += v2
        v4 *= sixth                                  # sixth ((v + v4) + 2 (v2 + v3))
        a4 += a1
        a2 += a3
        a2 *= two
        a4 += a2
        a4 *= sixth                                  # sixth ((a1 + a4) + 2 (a2 + a3))
        if i == n_substeps - 1:                      # the last sums into the result
            p = np.add(p, v4, x[:shape[0]])
            v = np.add(v, a4, x[shape[0]:])
        else:
            p = np.add(p, v4)
            v = np.add(v, a4)
    return x


def _acceleration_in(vel, out, dv, v_f, held, c):
    # held - drag(vel - v_f), in out, with dv as the workspace of vel - v_f
    drag_from_coefficients(np.subtract(vel, v_f, dv), c, out)
    return np.subtract(held, out, out)


class PlantParameters(NamedTuple):
    """What the plant kernel reads (its ``p``): the constants and what is made of them once."""

    constants: PlantConstants  #: with ``weight`` a column (n_axes, 1) (batched: (n_axes, B))
    drag: DragCoefficients     #: their :class:`~mrcontrol.blocks.physics.DragCoefficients`
    inv_mass: Any              #: 1 / m, 1/kg
    drag_per_mass: DragCoefficients  #: the drag coefficients divided by m (``reynolds_root`` as it is)


def plant_parameters(constants: PlantConstants) -> PlantParameters:
    """The plant kernel's ``p`` for some :class:`PlantConstants` (one member, or stacked ones).

    Parameters
    ----------
    constants : PlantConstants
        From :func:`plant_constants`; a ``weight`` of shape (n_axes,) becomes a column.

    Returns
    -------
    PlantParameters

    Examples
    --------
    >>> from mrcontrol.blocks.physics import Bead, Blood
    >>> p = plant_parameters(plant_constants(Bead(), Blood(), [1.0]))
    >>> p.constants.weight.shape, round(float(p.inv_mass) * 1e-6, 4)
    ((1, 1), 1.1052)
    """
    return _parameters(_column(constants))


def _parameters(k):
    # The per-mass coefficients as arrays (a number becomes a 0-d array): numpy multiplies an array by
    # an array about 150 ns faster than by a Python number, and the RK4 does so 48 times a period.
    drag, inv_mass = k.drag, 1.0 / k.mass
    per_mass = DragCoefficients(*(np.asarray(f, dtype=float) for f in drag._replace(
        stokes=drag.stokes * inv_mass, form=drag.form * inv_mass, newton=drag.newton * inv_mass,
        form_per_root=drag.form_per_root * inv_mass)))
    return PlantParameters(k, drag, inv_mass, per_mass)


def plant_kernel(bead: Bead, blood: Blood, up: ArrayLike, n_axes: int, dt: float | None = None,
                 n_substeps: int = DEFAULT_SUBSTEPS) -> Kernel:
    """Kernel of the plant blocks (eq. 3-1); its parameters are the bead's and the blood's fields.

    ``bead.radius``, ``bead.density``, ``bead.magnetization``, ``blood.viscosity``, ``blood.density`` and
    ``blood.drag_scale`` (:data:`BEAD_PARAMS`, :data:`BLOOD_PARAMS`); the vessel's orientation ``up`` is
    structure.

    Parameters
    ----------
    bead : Bead
        The bead (:class:`~mrcontrol.blocks.physics.Bead`): the parameters' defaults.
    blood : Blood
        The blood (:class:`~mrcontrol.blocks.physics.Blood`).
    up : array_like, shape (n_axes,)
        The +z unit vector in the model's axes (the weight acts along -up).
    n_axes : int
        Number of modelled axes.
    dt : float or None
        ``None`` gives the continuous right-hand side, a period (s) the sampled update
        (:func:`rk4_hold_step`).
    n_substeps : int
        RK4 sub-steps per period (see :data:`DEFAULT_SUBSTEPS`).

    Returns
    -------
    Kernel
        ``p`` is a :class:`PlantParameters` (:func:`plant_parameters`).

    Examples
    --------
    >>> from mrcontrol.blocks.physics import Bead, Blood
    >>> k = plant_kernel(Bead(), Blood(), [1.0], 1, 0.002)
    >>> k.inputs, k.states, k.params["bead.radius"]
    (('u[0]', 'v_f[0]', 'd[0]'), ('p[0]', 'v[0]'), 0.0003)
    """
    n = n_axes
    up = tuple(np.asarray(up, dtype=float).tolist())

    def prepare(values):
        return plant_parameters(plant_constants(section_from_params(Bead, "bead", values, BEAD_PARAMS),
                                                section_from_params(Blood, "blood", values, BLOOD_PARAMS), up))

    params = {**section_params("bead", bead, BEAD_PARAMS), **section_params("blood", blood, BLOOD_PARAMS)}
    p0 = prepare(params)
    if dt is None:
        def update(t, x, u, p=p0):
            pos, v, uu, vf, d = _split(x, u, n)
            held = _held_acceleration(uu, d, p.constants.force_gain, p.constants.weight, p.inv_mass)
            return np.concatenate([v, _acceleration(v, held, vf, p.drag_per_mass)])
    else:
        steps = rk4_steps(dt, n_substeps)            # the step constants, once

        def update(t, x, u, p=p0):
            pos, v, uu, vf, d = _split(x, u, n)
            return _rk4(pos, v, uu, vf, d, p, steps, n_substeps)

    def output(t, x, u, p=None):
        return x

    states = tuple(lab for s in PLANT_STATES for lab in vector_labels(s, n))
    return Kernel(inputs=tuple(lab for s in PLANT_INPUTS for lab in vector_labels(s, n)),
                  outputs=states, states=states, output=output, update=update, direct=(),
                  params=params, prepare=prepare)


def continuous_plant(bead: Bead, blood: Blood, up: ArrayLike, n_axes: int, *,
                     name: str = PLANT_NAME) -> control.NonlinearIOSystem:
    """Continuous-time bead model (``dt=0``), for analysis.

    Parameters
    ----------
    bead : Bead
        The bead (:class:`~mrcontrol.blocks.physics.Bead`).
    blood : Blood
        The blood (:class:`~mrcontrol.blocks.physics.Blood`).
    up : array_like, shape (n_axes,)
        The +z unit vector in the model's axes.
    n_axes : int
        Number of modelled axes.
    name : str
        System name.

    Returns
    -------
    control.NonlinearIOSystem
        With the parameters of :func:`plant_kernel`.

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

    Examples
    --------
    >>> from mrcontrol.blocks.physics import Bead, Blood
    >>> sys = continuous_plant(Bead(), Blood(), [1.0], 1)   # at rest in still blood: -g (1 - ρ_f / ρ_r)
    >>> [round(float(x), 4) for x in sys.dynamics(0.0, [0.0, 0.0], [0.0, 0.0, 0.0])]
    [0.0, -8.5102]
    >>> [round(float(x), 4) for x in sys.dynamics(0.0, [0.0, 0.0], [0.0, 0.0, 0.0], {"bead.density": 4000.0})]
    [0.0, -7.2104]
    """
    return io_block(plant_kernel(bead, blood, up, n_axes), name=name, dt=0)


def sampled_plant(bead: Bead, blood: Blood, up: ArrayLike, n_axes: int, dt: float, *,
                  n_substeps: int = DEFAULT_SUBSTEPS, name: str = PLANT_NAME) -> control.NonlinearIOSystem:
    """Sampled bead model at the controller period ``dt``, inputs held over each period.

    Parameters
    ----------
    bead : Bead
        The bead (:class:`~mrcontrol.blocks.physics.Bead`).
    blood : Blood
        The blood (:class:`~mrcontrol.blocks.physics.Blood`).
    up : array_like, shape (n_axes,)
        The +z unit vector in the model's axes.
    n_axes : int
        Number of modelled axes.
    dt : float
        Controller period L, s.
    n_substeps : int
        RK4 sub-steps per period (see :data:`DEFAULT_SUBSTEPS`).
    name : str
        System name.

    Returns
    -------
    control.NonlinearIOSystem
        Discrete-time, with the signals and parameters of :func:`continuous_plant`. The state update is
        :func:`rk4_hold_step`; the output is the state (no feedthrough).

    Examples
    --------
    >>> from mrcontrol.blocks.physics import Bead, Blood
    >>> sys = sampled_plant(Bead(), Blood(), [1.0], 1, 0.002)
    >>> sys.dt, sys.state_labels
    (0.002, ['p[0]', 'v[0]'])
    """
    return io_block(plant_kernel(bead, blood, up, n_axes, dt, n_substeps), name=name, dt=dt)


def _split(x, u, n):
    # the plant kernel's states (p, v) and inputs (u, v_f, d), each (n_axes, B): views
    return x[:n], x[n:], u[:n], u[n:2 * n], u[2 * n:]


def _column(constants):
    # The weight vector of an unbatched plant as a column, so it broadcasts against (n_axes, 1).
    w = np.asarray(constants.weight)
    return constants._replace(weight=w.reshape(-1, 1)) if w.ndim == 1 else constants
