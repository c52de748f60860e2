"""The linearised sampled closed loop and the Ḡ stability limit, linear (spectral radius) and nonlinear
(a batched run displaced from the operating point).

**What linearisation does to the TSM term.** The TSM term ``K_tsm |x|^γ sat(λ x)`` behaves like
``K_tsm λ |x|^γ x`` near the sliding manifold, so for γ > 0 its derivative at x = 0 is exactly zero:
the TSM term drops out of the linear model, whose dynamics are those of the TDC law alone. Finite
differences cannot see that (the slope of ``|x|^{1+γ}`` over a step h is ``h^γ``, which vanishes only
slowly), so :func:`linearize_loop` linearises the loop with ``K_tsm = 0`` — the same diagram, with the
derivative the TSM term has at the operating point. The TSM's nonlinear effect must be judged by
simulation. The manifold's integral then feeds nothing back, and states that no other state or output
depends on (that integral, unused differentiator-filter states) are left out of the eigenvalues: their
eigenvalue 1 is not a property of the loop. :func:`linearize` is ``control.linearize`` with those states
removed.

The nonlinear check of the Ḡ limit displaces the bead along and across the vessel
(:func:`perturbation_directions`), so that it excites every mode.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import replace
from typing import TYPE_CHECKING, Any, NamedTuple

import control
import numpy as np

from .common import LINEARIZE_EPS, AnalysisError, dead_states, tdc_only
from .margins import margin_directions, unit_direction
from .operating_point import at_trim, find_operating_state, operating_point, run_from_operating_point, trim_command

if TYPE_CHECKING:
    from numpy.typing import ArrayLike

    from ...scenario import Scenario

__all__ = ["LinearLoop", "linearize", "linearize_loop", "spectral_radius", "gbar_critical",
           "perturbation_directions", "gbar_critical_nonlinear"]


class LinearLoop(NamedTuple):
    """The linearised sampled closed loop."""

    sys: control.StateSpace   #: discrete-time, dt = L (all states)
    xeq: np.ndarray           #: operating point of the full loop
    kept: list                #: labels of the states whose eigenvalues count
    eigenvalues: np.ndarray   #: discrete eigenvalues of the kept states
    spectral_radius: float
    continuous_poles: np.ndarray   #: log(z) / L


def linearize(sys: control.NonlinearIOSystem, xeq: ArrayLike, ueq: ArrayLike | None = None, t: float = 0,
              params: Mapping[str, Any] | None = None, eps: float = LINEARIZE_EPS,
              **kwargs: Any) -> control.StateSpace:
    """``control.linearize`` of ``sys``, without the states it does not use.

    The signature is python-control's (extra keywords such as ``copy_names`` or ``name`` go to
    ``control.linearize``), except that the finite-difference step defaults to :data:`LINEARIZE_EPS`.
    States that nothing depends on — no other kept state, no output — are removed, repeatedly (a state
    read only by a removed one goes too). In the Fig. 3-1 loop those are the filtered differentiator's
    ``ctrl_zv`` and ``ctrl_za`` when no filter reads them, the sliding manifold's integral when the TSM term
    is off, and the law's last-command states that only feed them. Each has the eigenvalue 1 (it holds
    its value) or 0, so ``control.linearize`` of the loop has a spectral radius of exactly 1 that is no
    property of the loop: the loop's dynamics, and so its stability, are those of the states kept.

    Parameters
    ----------
    sys : control.NonlinearIOSystem
        The system, e.g. :func:`mrcontrol.build_loop` of a scenario (a closed loop has no inputs).
    xeq : array_like
        The state to linearise at, shape (sys.nstates,).
    ueq : array_like, optional
        The input there, shape (sys.ninputs,) (default zeros).
    t : float
        The time, s.
    params : dict, optional
        python-control's parameters of ``sys``.
    eps : float
        The finite-difference step, in each state's unit (python-control's default is 1e-6).
    **kwargs
        Passed to ``control.linearize``.

    Returns
    -------
    control.StateSpace
        The linear system on the states kept, named as in ``sys`` (whatever ``copy_names``); the inputs
        and outputs are those of ``control.linearize``.

    Examples
    --------
    The thesis's hover (Fig. 3-5b gains, Ḡ = 0.001) with the TSM term off (its derivative at the
    manifold is 0; finite differences see ``h^γ`` instead, see :func:`linearize_loop`):

    >>> import numpy as np, control
    >>> from mrcontrol import Scenario
    >>> from mrcontrol.studies.linear.operating_point import hover_scenario
    >>> sc = hover_scenario(Scenario().updated({"controller.Ktsm": 0.0}))
    >>> loop, xeq = operating_point(sc)
    >>> plain = control.linearize(loop, xeq, [])          # python-control: all 11 states
    >>> lin = linearize(loop, xeq, [])
    >>> plain.nstates, round(float(np.max(np.abs(plain.poles()))), 4)
    (11, 1.0)
    >>> lin.nstates, round(float(np.max(np.abs(lin.poles()))), 4)
    (6, 0.9861)
    >>> sorted(set(loop.state_labels) - set(lin.state_labels))
    ['ctrl_a1[0]', 'ctrl_integral[0]', 'ctrl_us1[0]', 'ctrl_za[0]', 'ctrl_zv[0]']

    The spectral radius of the plain linearisation, 1.0, is that of ``ctrl_integral``, ``ctrl_zv`` and
    ``ctrl_za``; 0.9861 is the loop's (:func:`linearize_loop` gives the same).
    """
    full = control.linearize(sys, xeq, ueq, t=t, params=params, eps=eps, **kwargs)
    A, B, C, D = (np.asarray(m, dtype=float) for m in (full.A, full.B, full.C, full.D))
    keep = dead_states(A, C)
    return control.ss(A[np.ix_(keep, keep)], B[keep], C[:, keep], D, full.dt,
                      states=[sys.state_labels[i] for i in keep], inputs=full.input_labels,
                      outputs=full.output_labels, name=full.name)


def linearize_loop(scenario: Scenario, start: ArrayLike | None = None) -> LinearLoop:
    """``control.linearize`` of the sampled closed loop at its hover operating point.

    Parameters
    ----------
    scenario : Scenario
        A hover scenario (see :func:`hover_scenario`).
    start : array_like, optional
        Where the operating-point search starts (see :func:`operating_point`).

    Returns
    -------
    LinearLoop
    """
    sc = tdc_only(scenario)
    loop, xeq = operating_point(sc, start)
    return _linear(loop, xeq)


def _linear(loop, xeq, params=None):
    """:class:`LinearLoop` of ``loop`` at ``xeq``, with ``params`` (python-control's)."""
    lin = control.linearize(loop, xeq, [], params=params, eps=LINEARIZE_EPS)
    A, C = np.asarray(lin.A), np.asarray(lin.C)
    keep = dead_states(A, C)
    ev = np.linalg.eigvals(A[np.ix_(keep, keep)])
    L = loop.dt
    with np.errstate(divide="ignore"):
        cpoles = np.log(ev.astype(complex)) / L
    return LinearLoop(lin, xeq, [loop.state_labels[i] for i in keep], ev, float(np.max(np.abs(ev))), cpoles)


def spectral_radius(scenario: Scenario) -> float:
    """Spectral radius of the linearised sampled closed loop (< 1: locally stable).

    Parameters
    ----------
    scenario : Scenario
        A hover scenario (see :func:`hover_scenario`).

    Returns
    -------
    float
    """
    return linearize_loop(scenario).spectral_radius


def gbar_critical(scenario: Scenario, lo: float = 1e-5, hi: float = 2e-2, tol: float = 1e-7) -> float:
    """The smallest Ḡ above which the spectral radius of the linear loop reaches 1 (bisection).

    Returns NaN when the loop is stable over the whole bracket.

    Parameters
    ----------
    scenario : Scenario
        A hover scenario (see :func:`hover_scenario`). Its ``controller.Gbar`` is replaced; an
        observer's default b̄ = 1/Ḡ stays at the scenario's Ḡ.
    lo, hi : float
        The bisection bracket of Ḡ.
    tol : float
        Width of the bracket at which the bisection stops.

    Returns
    -------
    float
    """
    # The loop is built once; each step changes Ḡ through python-control's params. The hover state
    # does not depend on Ḡ (the error is zero there), so every search starts from the one found with
    # the scenario's own gains: far from it, at a large Ḡ, a search from rest may stall.
    sc = _observer_gain_held(tdc_only(scenario))
    loop, start = operating_point(sc)
    trim = trim_command(sc)

    def rho(g):
        params = {"controller.Gbar": g}
        x0 = at_trim(replace(sc, controller=replace(sc.controller, Gbar=g)), loop, start, trim)
        return _linear(loop, find_operating_state(loop, x0, params), params).spectral_radius

    if rho(lo) >= 1.0:
        raise AnalysisError(f"the loop is unstable already at Gbar = {lo:g}")
    if rho(hi) < 1.0:
        return float("nan")
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if rho(mid) < 1.0 else (lo, mid)
    return 0.5 * (lo + hi)


def _observer_gain_held(sc):
    """An observer's default b̄ = 1/Ḡ fixed at the scenario's Ḡ, so that a Ḡ limit moves the law only
    (the observer's model stays what it was designed with)."""
    f, g = sc.filter, sc.controller.Gbar
    if f.placement != "observer" or f.input_gain is not None or isinstance(g, tuple):
        return sc
    return replace(sc, filter=replace(f, input_gain=1.0 / g))


def perturbation_directions(scenario: Scenario) -> np.ndarray:
    """Unit displacements that excite every mode of the loop: along and across the vessel.

    With one axis, that axis. With more, the vessel frame of :func:`margin_directions` (along the
    centre line, then across it): the linear loop decouples there, so each displacement excites one
    mode. Displacing all axes equally does not: in a 45° vessel it moves the bead along the vessel only
    and misses the cross-vessel mode, which sees only the drag secant and is the less damped one.

    Parameters
    ----------
    scenario : Scenario
        The scenario (its axes and vessel).

    Returns
    -------
    ndarray, shape (n_directions, n_axes)
    """
    axes, frame = margin_directions(scenario)
    return np.array(list((frame or axes).values()))


def gbar_critical_nonlinear(scenario: Scenario, gbars: ArrayLike, duration: float = 2.0, offset: float = 5e-6,
                            directions: ArrayLike | None = None) -> tuple[float, np.ndarray]:
    """The Ḡ limit of the nonlinear sampled loop, from one batched run over a grid of Ḡ.

    Like the linear prediction it is the limit of the TDC law: the TSM term is off (it drops out of the
    linear model; near the manifold its |x|^γ keeps a small chattering that never decays).

    Each member starts at its hover operating point with the bead displaced by ``offset`` (m) along one
    of ``directions`` and runs ``duration`` s; it is unstable when the distance from the hover point over
    the last quarter of the run is still as large as the initial offset (the oscillation did not decay)
    or the run diverges. A Ḡ is unstable when the run along any direction is.

    Parameters
    ----------
    scenario : Scenario
        A hover scenario.
    gbars : array_like
        The Ḡ grid, increasing.
    duration, offset : float
        Run length (s) and displacement (m).
    directions : array_like, optional
        Displacement directions, shape (k, n_axes); default :func:`perturbation_directions`.

    Returns
    -------
    gbar_limit : float
        The first unstable Ḡ of the grid, interpolated halfway to the last stable one (NaN if none).
    growth : ndarray
        Largest distance over the last quarter divided by the offset, per Ḡ (the largest over the
        directions).
    """
    gbars = np.asarray(gbars, dtype=float)
    sc = tdc_only(replace(scenario, simulation=replace(scenario.simulation, duration=duration)))
    dirs = perturbation_directions(sc) if directions is None else np.array(
        [unit_direction(d, sc.n_axes) for d in np.atleast_2d(np.asarray(directions, dtype=float))])
    members = [replace(sc, controller=replace(sc.controller, Gbar=float(g))) for _ in dirs for g in gbars]
    offsets = offset * np.repeat(dirs.T, gbars.size, axis=1)                      # (n_axes, B)
    out = run_from_operating_point(members, ("p",), offset=offsets)
    rel = out["p"] - np.asarray(sc.trajectory.start)[:, None, None]
    with np.errstate(all="ignore"):                   # a diverged member's inf - inf is a NaN, judged below
        dev = np.sqrt(np.sum(rel * rel, axis=0))                                  # (B, n_t)
    # not np.nanmax: it warns on a member that is NaN throughout, which is marked unstable here anyway
    q4 = np.max(np.where(np.isnan(dev), -np.inf, dev)[:, 3 * dev.shape[-1] // 4:], axis=-1)
    growth = np.where(np.all(np.isfinite(dev), axis=-1), q4 / offset, np.inf)
    growth = np.max(growth.reshape(len(dirs), gbars.size), axis=0)
    unstable = ~(growth < 1.0)
    if not unstable.any():
        return float("nan"), growth
    j = int(np.argmax(unstable))
    return (float(gbars[j]) if j == 0 else 0.5 * float(gbars[j - 1] + gbars[j])), growth
