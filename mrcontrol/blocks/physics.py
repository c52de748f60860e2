"""Physics of a magnetic bead in blood: parameters and the force laws (pure numpy).

Every function broadcasts: vector quantities have the axis as their **first** dimension and any batch
dimensions after it, shape ``(n_axes, *batch)``; scalar parameters may be floats or arrays of shape
``batch`` (they broadcast against the trailing axes).

Equations (thesis numbering, read as in ``docs/thesis-readings.md``):

* magnetic force ``F_m = V M u`` (eq. 3-2 without µ0, reading 3), ``u`` the field gradient in T/m;
* drag (eqs. 3-3 to 3-5) with ``C_d Re`` expanded so that it is finite at zero relative speed
  (reading 18): ``F_d = [6 π η r + ½ ρ_f A |Δv| (6 / (1 + √Re) + 0.4)] Δv``, ``Δv = v - v_f``,
  ``Re = 2 ρ_f |Δv| r / η``;
* apparent weight ``W_a = V (ρ_r - ρ_f) g`` along -z (eq. 3-6).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np

from .. import _validate as _v
from ..errors import ParameterError
from ..limits import MAX_DENSITY, MAX_VISCOSITY, MIN_DENSITY, MIN_VISCOSITY

if TYPE_CHECKING:
    from numpy.typing import ArrayLike

__all__ = [
    "GRAVITY",
    "unchecked_magnetic_force",
    "MIN_BEAD_RADIUS",
    "Bead",
    "Blood",
    "bead_volume",
    "bead_mass",
    "apparent_weight",
    "reynolds_number",
    "drag_force",
    "DragCoefficients",
    "drag_coefficients",
    "drag_from_coefficients",
    "magnetic_force",
]

#: Standard gravity, m/s².
GRAVITY = 9.81
#: The smallest bead radius, m (0.1 µm): far below it, V = 4/3 π r³ underflows to zero.
MIN_BEAD_RADIUS = 1e-7


@dataclass(frozen=True)
class Bead:
    """The ferromagnetic bead (Table 3-1).

    Parameters
    ----------
    radius : float
        Sphere radius r, m (>= :data:`MIN_BEAD_RADIUS`, 0.1 µm: smaller, its volume underflows). Default 300e-6.
    density : float
        Bead density ρ_r, kg/m³ (:data:`~mrcontrol.limits.MIN_DENSITY` to
        :data:`~mrcontrol.limits.MAX_DENSITY`, 1e-3 to 1e5). Default 8000.
    magnetization : float
        Magnetization M, A/m (> 0). Default 1.95e6.
    """

    radius: float = 300e-6
    density: float = 8000.0
    magnetization: float = 1.95e6

    def __post_init__(self) -> None:
        object.__setattr__(self, "radius", _v.real("bead.radius", self.radius, ge=MIN_BEAD_RADIUS))
        object.__setattr__(self, "density", _v.real("bead.density", self.density, ge=MIN_DENSITY, le=MAX_DENSITY))
        object.__setattr__(self, "magnetization", _v.real("bead.magnetization", self.magnetization, gt=0))

    @property
    def volume(self) -> float:
        """Bead volume V = 4/3 π r³, m³."""
        return _volume(self.radius)

    @property
    def mass(self) -> float:
        """Bead mass m = ρ_r V, kg."""
        return self.density * _volume(self.radius)

    @property
    def tdc_gain(self) -> float:
        """The true TDC gain G = m / (V M) = ρ_r / M, (T/m)/(m/s²) (eq. 2-6)."""
        return self.density / self.magnetization


@dataclass(frozen=True)
class Blood:
    """The blood (Table 3-1, reading 1).

    Parameters
    ----------
    viscosity : float
        Dynamic viscosity η, Pa·s (:data:`~mrcontrol.limits.MIN_VISCOSITY` to
        :data:`~mrcontrol.limits.MAX_VISCOSITY`, 1e-6 to 1e6). Default 5e-3.
    density : float
        Density ρ_f, kg/m³ (:data:`~mrcontrol.limits.MIN_DENSITY` to :data:`~mrcontrol.limits.MAX_DENSITY`,
        1e-3 to 1e5). Default 1060.
    drag_scale : float
        Factor on the whole drag force (>= 0), for the thesis's "drag +20 %" runs. Default 1.
    """

    viscosity: float = 5e-3
    density: float = 1060.0
    drag_scale: float = 1.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "viscosity", _v.real("blood.viscosity", self.viscosity, ge=MIN_VISCOSITY,
                                                      le=MAX_VISCOSITY))
        object.__setattr__(self, "density", _v.real("blood.density", self.density, ge=MIN_DENSITY, le=MAX_DENSITY))
        object.__setattr__(self, "drag_scale", _v.real("blood.drag_scale", self.drag_scale, ge=0))


def bead_volume(radius: ArrayLike) -> np.ndarray:
    """Sphere volume V = 4/3 π r³ (Table 3-1).

    Parameters
    ----------
    radius : float or array_like, shape batch
        Bead radius r, m (>= :data:`MIN_BEAD_RADIUS`, as :class:`Bead`).

    Returns
    -------
    ndarray
        V, m³.

    Raises
    ------
    ParameterError
        If the radius is out of its range or not real numbers, or V overflows.

    Examples
    --------
    >>> round(float(bead_volume(300e-6)), 15)
    1.13097e-10
    """
    radius = _radius("bead_volume", radius)
    return _result("bead_volume", "V", lambda: _volume(radius))


def _volume(radius):
    return 4.0 / 3.0 * np.pi * np.asarray(radius, dtype=float) ** 3


def bead_mass(radius: ArrayLike, density: ArrayLike) -> np.ndarray:
    """Bead mass m = ρ_r V (Table 3-1).

    Parameters
    ----------
    radius : float or array_like, shape batch
        Bead radius r, m (>= :data:`MIN_BEAD_RADIUS`).
    density : float or array_like, shape batch
        Bead density ρ_r, kg/m³ (:data:`~mrcontrol.limits.MIN_DENSITY` to
        :data:`~mrcontrol.limits.MAX_DENSITY`, as :class:`Bead`).

    Returns
    -------
    ndarray
        m, kg.

    Raises
    ------
    ParameterError
        If an argument is out of its range or not real numbers, the shapes do not broadcast, or m overflows.

    Examples
    --------
    >>> round(float(bead_mass(300e-6, 8000.0)), 13)
    9.047787e-07
    """
    radius, density = _radius("bead_mass", radius), _density("bead_mass", "density", density)
    _broadcast("bead_mass", radius=radius, density=density)
    return _result("bead_mass", "m", lambda: density * _volume(radius))


def apparent_weight(radius: ArrayLike, bead_density: ArrayLike, fluid_density: ArrayLike,
                    g: ArrayLike = GRAVITY) -> np.ndarray:
    """Apparent weight W_a = V (ρ_r - ρ_f) g, eq. 3-6 (reading 24).

    Parameters
    ----------
    radius : float or array_like, shape batch
        Bead radius r, m (>= :data:`MIN_BEAD_RADIUS`).
    bead_density : float or array_like, shape batch
        ρ_r, kg/m³ (:data:`~mrcontrol.limits.MIN_DENSITY` to :data:`~mrcontrol.limits.MAX_DENSITY`).
    fluid_density : float or array_like, shape batch
        ρ_f, kg/m³ (the same range).
    g : float or array_like, shape batch
        Gravity, m/s² (>= 0, finite). Default :data:`GRAVITY`.

    Returns
    -------
    ndarray
        W_a, N; positive means it pulls down.

    Raises
    ------
    ParameterError
        If an argument is out of its range or not real numbers, the shapes do not broadcast, or W_a
        overflows.

    Examples
    --------
    >>> round(float(apparent_weight(300e-6, 8000.0, 1060.0)) * 1e6, 3)
    7.7
    """
    f = "apparent_weight"
    args = dict(radius=_radius(f, radius), bead_density=_density(f, "bead_density", bead_density),
                fluid_density=_density(f, "fluid_density", fluid_density), g=_v.real_array(f"{f}: g", g, ge=0))
    _broadcast(f, **args)
    return _result(f, "W_a", lambda: _apparent_weight(**args))


def _apparent_weight(radius, bead_density, fluid_density, g):
    return _volume(radius) * (bead_density - fluid_density) * g


def reynolds_number(speed: Any, radius: Any, fluid_density: Any, viscosity: Any) -> float | np.ndarray:
    """Reynolds number Re = 2 ρ_f |Δv| r / η (eq. 3-5).

    Not on the model path: the drag uses ``√Re = reynolds_root √|Δv|`` with the constant
    :attr:`DragCoefficients.reynolds_root`, made once per bead and blood; this function is for reports.

    Parameters
    ----------
    speed : float or array_like
        Relative speed |Δv|, m/s, finite (its absolute value is taken).
    radius : float or array_like
        Bead radius r, m (>= :data:`MIN_BEAD_RADIUS`).
    fluid_density : float or array_like
        ρ_f, kg/m³ (:data:`~mrcontrol.limits.MIN_DENSITY` to :data:`~mrcontrol.limits.MAX_DENSITY`).
    viscosity : float or array_like
        η, Pa·s (:data:`~mrcontrol.limits.MIN_VISCOSITY` to :data:`~mrcontrol.limits.MAX_VISCOSITY`).

    Returns
    -------
    float or ndarray
        Re, dimensionless.

    Raises
    ------
    ParameterError
        If an argument is out of its range or not real numbers, the shapes do not broadcast, or Re overflows.

    Examples
    --------
    >>> round(float(reynolds_number(0.1, 300e-6, 1060.0, 5e-3)), 6)
    12.72
    """
    f = "reynolds_number"
    speed, radius = _v.real_array(f"{f}: speed", speed), _radius(f, radius)
    fluid_density, viscosity = _density(f, "fluid_density", fluid_density), _viscosity(f, viscosity)
    _broadcast(f, speed=speed, radius=radius, fluid_density=fluid_density, viscosity=viscosity)
    return _result(f, "Re", lambda: 2.0 * fluid_density * np.abs(speed) * radius / viscosity)


class DragCoefficients(NamedTuple):
    """The constant factors of the drag law, made once per bead and blood (floats or batch arrays).

    ``F_d = Δv (stokes + |Δv| (form / (1 + reynolds_root √|Δv|) + newton))``, i.e. Stokes drag plus
    ``½ ρ_f A |Δv| Δv (6 / (1 + √Re) + 0.4)``. :func:`drag_from_coefficients` computes the middle
    fraction as ``form_per_root / (inverse_root + √|Δv|)``, one array operation fewer.
    """

    stokes: Any          #: 6 π η r · scale, N/(m/s)
    form: Any            #: 6 · ½ ρ_f π r² · scale, N/(m/s)²
    newton: Any          #: 0.4 · ½ ρ_f π r² · scale, N/(m/s)²
    reynolds_root: Any   #: √(2 ρ_f r / η), so that √Re = reynolds_root √|Δv|
    form_per_root: Any   #: form / reynolds_root
    inverse_root: Any    #: 1 / reynolds_root


def drag_coefficients(radius: float | np.ndarray, fluid_density: float | np.ndarray, viscosity: float | np.ndarray,
                      drag_scale: float | np.ndarray = 1.0) -> DragCoefficients:
    """The :class:`DragCoefficients` of a bead and blood (eqs. 3-3 to 3-5, reading 18).

    Parameters
    ----------
    radius : float or array_like, shape batch
        Bead radius r, m.
    fluid_density : float or array_like, shape batch
        ρ_f, kg/m³.
    viscosity : float or array_like, shape batch
        η, Pa·s.
    drag_scale : float or array_like, shape batch
        Factor on the whole force. Default 1.

    Returns
    -------
    DragCoefficients

    Examples
    --------
    >>> c = drag_coefficients(300e-6, 1060.0, 5e-3)
    >>> round(float(c.stokes), 12), round(float(c.reynolds_root), 4)
    (2.8274334e-05, 11.2783)
    """
    quadratic = drag_scale * 0.5 * fluid_density * np.pi * radius**2
    root = np.sqrt(2.0 * fluid_density * radius / viscosity)
    return DragCoefficients(
        stokes=drag_scale * 6.0 * np.pi * viscosity * radius,
        form=6.0 * quadratic,
        newton=0.4 * quadratic,
        reynolds_root=root,
        form_per_root=6.0 * quadratic / root,
        inverse_root=1.0 / root,
    )


def drag_from_coefficients(dv: np.ndarray, c: DragCoefficients, out: np.ndarray | None = None) -> np.ndarray:
    """Drag force of a relative velocity with precomputed coefficients (eqs. 3-3 to 3-5, reading 18).

    Parameters
    ----------
    dv : ndarray, shape (n_axes, *batch)
        Relative velocity v - v_f, m/s.
    c : DragCoefficients
        From :func:`drag_coefficients`.
    out : ndarray, optional
        Where to write the force: an array of the broadcast shape of ``dv`` and the coefficients, not
        sharing memory with ``dv``. The formula runs in it in place, so a caller that steps the drag
        many times (the plant's RK4, for many members) allocates nothing. Default: a new array.

    Returns
    -------
    ndarray, shape of ``dv`` (broadcast with the coefficients)
        The drag force, N, pointing along ``dv``.

    Examples
    --------
    >>> c = drag_coefficients(300e-6, 1060.0, 5e-3)
    >>> round(float(drag_from_coefficients(np.array([0.1]), c)[0]) * 1e6, 4)
    5.3958
    """
    # the norm over the axes, shape (1, *batch): the sum's own values reshaped (keepdims=True's, in numba's subset)
    speed = np.abs(dv) if dv.shape[0] == 1 else np.sqrt(np.sum(dv * dv, axis=0)).reshape((1,) + dv.shape[1:])
    if out is None:
        return dv * (c.stokes + speed * (c.form_per_root / (c.inverse_root + np.sqrt(speed)) + c.newton))
    # the same, operation for operation, in out (numpy's in-place operations pay off for large arrays
    # only: the plant's RK4 passes out from plant.IN_PLACE_MEMBERS members on)
    np.sqrt(speed, out)                          # out positional: numba's ufuncs take it so
    out += c.inverse_root
    np.divide(c.form_per_root, out, out)
    out += c.newton
    out *= speed
    out += c.stokes
    out *= dv
    return out


def drag_force(dv: Any, radius: ArrayLike, fluid_density: ArrayLike, viscosity: ArrayLike,
               drag_scale: ArrayLike = 1.0) -> np.ndarray:
    """Drag force on the bead, N, shape of ``dv`` (eqs. 3-3 to 3-5, reading 18).

    Parameters
    ----------
    dv : array_like, shape (n_axes, *batch)
        Relative velocity v - v_f of the bead with respect to the blood, m/s, finite. A number is one axis.
    radius, fluid_density, viscosity : float or array_like, shape batch
        r (m, >= :data:`MIN_BEAD_RADIUS`), ρ_f (kg/m³, :data:`~mrcontrol.limits.MIN_DENSITY` to
        :data:`~mrcontrol.limits.MAX_DENSITY`), η (Pa·s, :data:`~mrcontrol.limits.MIN_VISCOSITY` to
        :data:`~mrcontrol.limits.MAX_VISCOSITY`): the ranges of :class:`Bead` and :class:`Blood`.
    drag_scale : float or array_like, shape batch
        Factor on the whole force (>= 0, finite).

    Returns
    -------
    ndarray, shape (n_axes, *batch)
        The drag force, pointing along ``dv`` (the force *opposes* motion: the plant subtracts it).

    Raises
    ------
    ParameterError
        If an argument is out of its range or not real numbers, the parameters do not broadcast against
        ``dv``'s members (its trailing axes), or the force overflows.

    Examples
    --------
    >>> round(float(drag_force([[0.1]], 300e-6, 1060.0, 5e-3)[0, 0]) * 1e6, 4)
    5.3958

    Notes
    -----
    ``C_d = 24/Re + 6/(1 + √Re) + 0.4`` is infinite at Re = 0, but ``½ ρ_f A C_d |Δv| Δv`` is not:
    with ``Re = 2 ρ_f |Δv| r / η`` the 24/Re term is exactly Stokes drag 6 π η r Δv. The force is odd,
    finite and monotone in Δv. The speed is the norm of ``dv`` over the axes.
    """
    f = "drag_force"
    dv = _v.real_array(f"{f}: dv", dv)
    args = dict(radius=_radius(f, radius), fluid_density=_density(f, "fluid_density", fluid_density),
                viscosity=_viscosity(f, viscosity), drag_scale=_v.real_array(f"{f}: drag_scale", drag_scale, ge=0))
    _broadcast(f, batch=dv.shape[1:], **args)
    axes = dv.reshape((1,) * (dv.ndim == 0) + dv.shape)          # a number is one axis
    return _result(f, "the force",
                   lambda: drag_from_coefficients(axes, drag_coefficients(**args)).reshape(dv.shape))


def magnetic_force(u: Any, volume: ArrayLike, magnetization: ArrayLike) -> np.ndarray:
    """Magnetic force F_m = V M u (eq. 3-2 read without µ0, reading 3).

    The plant calls it with ``volume`` = V M (its ``force_gain``) and ``magnetization`` = 1.

    Parameters
    ----------
    u : array_like, shape (n_axes, *batch)
        Field gradient, T/m, finite.
    volume : float or array_like, shape batch
        Bead volume V, m³ (> 0, finite).
    magnetization : float or array_like, shape batch
        Magnetization M, A/m (> 0, finite, as :class:`Bead`).

    Returns
    -------
    ndarray, shape of ``u``
        F_m, N.

    Raises
    ------
    ParameterError
        If an argument is out of its range or not real numbers, ``volume`` and ``magnetization`` do not
        broadcast against ``u``'s members (its trailing axes), or F_m overflows.

    Examples
    --------
    >>> round(float(magnetic_force(0.0635, bead_volume(300e-6), 1.95e6)) * 1e6, 3)
    14.004
    """
    f = "magnetic_force"
    u = _v.real_array(f"{f}: u", u)
    volume = _v.real_array(f"{f}: volume", volume, gt=0)
    magnetization = _v.real_array(f"{f}: magnetization", magnetization, gt=0)
    _broadcast(f, batch=u.shape[1:], volume=volume, magnetization=magnetization)
    return _result(f, "F_m", lambda: unchecked_magnetic_force(u, volume, magnetization))


def unchecked_magnetic_force(u: ArrayLike, volume: float | np.ndarray, magnetization: float | np.ndarray) -> np.ndarray:
    """F_m = V M u (eq. 3-2), N, without :func:`magnetic_force`'s checks: the plant's per-period path.

    Parameters
    ----------
    u : array_like
        Field gradient, T/m.
    volume : float or ndarray
        Bead volume V, m³.
    magnetization : float or ndarray
        Magnetization M, A/m.

    Returns
    -------
    ndarray

    Examples
    --------
    >>> float(unchecked_magnetic_force(0.05, 1.0e-10, 1.95e6))
    9.75e-06
    """
    return volume * magnetization * np.asarray(u, dtype=np.float64)   # np.float64: numba types it, float it does not


def _radius(f, radius):
    return _v.real_array(f"{f}: radius", radius, ge=MIN_BEAD_RADIUS)


def _density(f, name, density):
    return _v.real_array(f"{f}: {name}", density, ge=MIN_DENSITY, le=MAX_DENSITY)


def _viscosity(f, viscosity):
    return _v.real_array(f"{f}: viscosity", viscosity, ge=MIN_VISCOSITY, le=MAX_VISCOSITY)


def _broadcast(f, batch=None, **arrays):
    # The arguments' shapes broadcast together (and, given a batch shape, into it), or ParameterError
    shapes = {name: np.shape(a) for name, a in arrays.items()}
    try:
        shape = np.broadcast_shapes(*shapes.values(), *([batch] if batch is not None else []))
        fits = batch is None or shape == batch
    except ValueError:
        fits = False
    if not fits:
        listed = ", ".join(f"{name} {shape}" for name, shape in shapes.items())
        into = f" into the members' shape {batch}" if batch is not None else ""
        raise ParameterError(f"{f}: the shapes {listed} do not broadcast{into}")


def _result(f, what, compute):
    # compute(), or ParameterError if it overflowed (its arguments were checked finite)
    with np.errstate(over="ignore", invalid="ignore"):
        value = compute()
    if not np.all(np.isfinite(value)):
        raise ParameterError(f"{f}: {what} overflows (past 1.798e+308): the arguments are too large")
    return value
