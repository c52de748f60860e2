"""Loop margins at the actuator input: the diagram broken at one command direction at a time, the others
closed (:func:`loop_margins`, :func:`multiaxis_margins`, :data:`MARGIN_DEFINITION`) — at each axis, and
along and across the vessel, where the linear loop decouples into its modes. The crossovers are found on
the frequency response (:func:`frequency_margins`), not by ``control.margin``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import control
import numpy as np

from ...closed_loop import build_blocks
from .common import LINEARIZE_EPS, AnalysisError, dead_states, loop_connections, tdc_only
from .operating_point import operating_point, trim_command

if TYPE_CHECKING:
    from numpy.typing import ArrayLike

    from ...scenario import Scenario

__all__ = ["MARGIN_DEFINITION", "open_loop", "margin_directions", "loop_margins", "unit_direction",
           "multiaxis_margins", "frequency_margins"]


#: How the margins of a loop with more than one axis are defined (written into analysis.md).
MARGIN_DEFINITION = (
    "Each margin is that of the loop broken at one command direction, with the commands along every "
    "other direction of an orthonormal frame closed: L(z) = -du_sat/du_in for an input u_in along that "
    "direction only. 'axes' breaks the command of one axis with the other axes closed; 'vessel_frame' "
    "breaks it along the vessel and across it, where the linear loop decouples (identical gains on every "
    "axis: the drag's Jacobian has its eigenvectors along and across the flow, the weight is constant), "
    "so those are the margins of the loop's own modes. The gain margin is the smallest factor k > 1 for "
    "which k L(e^{jωL}) = -1 at some 0 < ω ≤ π/L; since Ḡ scales every command, Ḡ times the smallest "
    "gain margin of the vessel frame is the critical Ḡ. The phase margin is 180° + arg L at the gain "
    "crossover |L| = 1, in (-180°, 180°] (the smallest in magnitude if |L| crosses 1 more than once); "
    "where |L| never crosses 1 there is no gain crossover and no phase margin (null in the JSON). "
    "'smallest' is the smallest over all the breaks listed.")


def open_loop(scenario: Scenario) -> control.InterconnectedSystem:
    """The diagram broken at the actuator input: input ``u_in[i]`` drives the plant, output ``u_sat[i]``
    is what the loop would feed back. Built with ``control.interconnect`` from the same blocks and
    signal names as :func:`~mrcontrol.closed_loop.build_loop`.

    Parameters
    ----------
    scenario : Scenario
        A hover scenario; the TSM term is switched off, as in :func:`linearize_loop`.

    Returns
    -------
    control.InterconnectedSystem
    """
    sc = tdc_only(scenario)
    blocks = build_blocks(sc)
    conns = [c for c in loop_connections(sc.filter.placement) if c[0] != "plant.u"]
    n = sc.n_axes
    return control.interconnect(
        list(blocks.values()), connections=conns, inplist=["plant.u"], check_unused=False,
        inputs=[f"u_in[{i}]" for i in range(n)], outlist=["sat.u_sat", "plant.p"],
        outputs=[f"u_sat[{i}]" for i in range(n)] + [f"p[{i}]" for i in range(n)], name="open_loop")


def _open_loop_linear(scenario):
    """``control.linearize`` of :func:`open_loop` at the hover operating point (MIMO ``u_in → u_sat, p``)."""
    sc = tdc_only(scenario)
    _, xeq = operating_point(sc)
    # The open loop's states are the closed loop's, in the same subsystem order.
    return control.linearize(open_loop(sc), xeq, trim_command(sc), eps=LINEARIZE_EPS)


def margin_directions(scenario: Scenario) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """The command directions the loop is broken at: each axis, and (two or more axes) the vessel frame.

    Parameters
    ----------
    scenario : Scenario
        The scenario (its axes and vessel).

    Returns
    -------
    axes, vessel_frame : dict
        Name → unit vector, shape (n_axes,): ``{"x": e_x, …}`` and ``{"along": up the vessel,
        "across": …}`` (``"across 1"``, ``"across 2"`` with three axes; empty with one axis).

    Examples
    --------
    >>> from mrcontrol import Scenario
    >>> margin_directions(Scenario())                  # one axis: that axis, no vessel frame
    ({'z': array([1.])}, {})
    """
    n = scenario.n_axes
    axes = {a: np.eye(n)[i] for i, a in enumerate(scenario.axes)}
    if n == 1:
        return axes, {}
    unit = scenario.geometry[1]
    q, _ = np.linalg.qr(np.column_stack([unit, np.eye(n)]))
    q = q[:, :n] * np.sign(q[:, 0] @ unit)                 # the first column is +unit
    names = ["across"] if n == 2 else [f"across {k}" for k in range(1, n)]
    return axes, {"along": unit, **dict(zip(names, q[:, 1:].T))}


def _broken_at(lin, direction):
    """SISO ``L(z) = -du_sat/du_in`` along ``direction``, the orthogonal command directions closed."""
    n = lin.ninputs
    q, _ = np.linalg.qr(np.column_stack([direction, np.eye(n)]))
    T = np.column_stack([direction, q[:, 1:n]])            # orthonormal, first column the direction
    A, B, C, D = (np.asarray(m, dtype=float) for m in (lin.A, lin.B, lin.C, lin.D))
    G = control.ss(A, B @ T, T.T @ C[:n], T.T @ D[:n] @ T, lin.dt)
    closed = control.feedback(G, np.diag([0.0] + [1.0] * (n - 1)), sign=1)   # u_in = u_sat off channel 0
    return -_reduced(closed, 0, 0)


def loop_margins(scenario: Scenario, axis: int = 0, direction: ArrayLike | None = None) -> dict[str, Any]:
    """Gain and phase margins of the loop broken at one command, the other axes closed.

    The loop transfer is ``L(z) = -∂u_sat/∂u_in`` (the loop closes with ``u_in = u_sat``, so with
    python-control's negative-feedback convention ``L`` is minus the open-loop transfer). See
    :data:`MARGIN_DEFINITION`.

    Parameters
    ----------
    scenario : Scenario
        A hover scenario.
    axis : int
        The axis whose command is broken (ignored when ``direction`` is given).
    direction : array_like, optional
        A unit command direction, shape (n_axes,), to break at instead (e.g. across the vessel).

    Returns
    -------
    dict
        ``L`` (discrete SISO StateSpace), ``gain_margin`` (ratio), ``phase_margin`` (deg), ``wg`` (phase
        crossover), ``wp`` (gain crossover, rad/s) — None where there is no crossover —,
        ``gain_reduction_margin``, ``S`` = 1/(1+L), ``T`` = L/(1+L), ``n_axes``.
    """
    lin = _open_loop_linear(scenario)
    n = scenario.n_axes
    d = np.eye(n)[axis] if direction is None else unit_direction(direction, n)
    return _margin_record(_broken_at(lin, d), n)


def unit_direction(direction: ArrayLike, n: int) -> np.ndarray:
    """``direction`` scaled to unit length, or :class:`AnalysisError` unless it is a finite non-zero vector.

    Parameters
    ----------
    direction : array_like, shape (n,)
        A command or displacement direction.
    n : int
        The number of axes.

    Returns
    -------
    ndarray, shape (n,)
    """
    d = np.asarray(direction, dtype=float).reshape(-1)
    if d.size != n or not np.all(np.isfinite(d)) or not np.any(d):
        raise AnalysisError(f"direction = {d.tolist()}: must be a finite non-zero vector of {n} value(s)")
    return d / np.linalg.norm(d)


def _margin_record(Lsys, n):
    m = frequency_margins(Lsys)
    S = control.feedback(control.ss([], [], [], [[1.0]], dt=Lsys.dt), Lsys)
    T = control.feedback(Lsys, 1.0)
    return {"L": Lsys, "gain_margin": m["gain_margin"], "phase_margin": m["phase_margin_deg"],
            "wg": m["phase_crossover_rad_s"], "wp": m["gain_crossover_rad_s"],
            "gain_reduction_margin": m["gain_reduction_margin"], "S": S, "T": T, "n_axes": n}


def multiaxis_margins(scenario: Scenario) -> dict[str, Any]:
    """The margins of every break point of :func:`margin_directions`, and the smallest.

    Parameters
    ----------
    scenario : Scenario
        A hover scenario (see :func:`hover_scenario`).

    Returns
    -------
    dict
        ``definition`` (:data:`MARGIN_DEFINITION`), ``axes`` and ``vessel_frame`` (name → the dict of
        :func:`frequency_margins`, the vessel frame's with its ``direction``), ``smallest``
        (``gain_margin`` with its ``gain_margin_at`` and ``phase_crossover_rad_s``, ``phase_margin_deg``
        with its ``phase_margin_at`` and ``gain_crossover_rad_s``) and ``_systems`` (name → L).
    """
    lin = _open_loop_linear(scenario)
    axes, frame = margin_directions(scenario)
    out: dict[str, Any] = {"definition": MARGIN_DEFINITION, "axes": {}, "vessel_frame": {}, "_systems": {}}
    for group, dirs in (("axes", axes), ("vessel_frame", frame)):
        for name, d in dirs.items():
            Lsys = _broken_at(lin, d)
            out[group][name] = frequency_margins(Lsys)
            if group == "vessel_frame":
                out[group][name]["direction"] = [float(v) for v in d]
            out["_systems"][f"{group}:{name}"] = Lsys
    out["smallest"] = _smallest({**{f"axis {k}": v for k, v in out["axes"].items()}, **out["vessel_frame"]})
    return out


def _smallest(records):
    """The smallest gain and phase margins over named records (None when none has one)."""
    def pick(key):
        have = {k: v for k, v in records.items() if v[key] is not None}
        return min(have, key=lambda k: have[k][key]) if have else None
    g, p = pick("gain_margin"), pick("phase_margin_deg")
    return {"gain_margin": records[g]["gain_margin"] if g else None, "gain_margin_at": g,
            "phase_crossover_rad_s": records[g]["phase_crossover_rad_s"] if g else None,
            "phase_margin_deg": records[p]["phase_margin_deg"] if p else None, "phase_margin_at": p,
            "gain_crossover_rad_s": records[p]["gain_crossover_rad_s"] if p else None}


def _roots(f, w):
    """The sign changes of ``f`` on the grid ``w``, refined with ``scipy.optimize.brentq``."""
    from scipy.optimize import brentq
    v = f(w)
    idx = np.nonzero(np.sign(v[:-1]) * np.sign(v[1:]) < 0)[0]
    return np.array([brentq(lambda x: float(f(np.array([x]))[0]), w[i], w[i + 1], xtol=1e-13 * w[i],
                            rtol=1e-14) for i in idx])


def frequency_margins(Lsys: control.StateSpace, n_grid: int = 4000) -> dict[str, Any]:
    """Gain and phase margins of a discrete SISO loop transfer from its frequency response.

    Every crossover is located on a logarithmic grid from 1e-3 rad/s to the Nyquist frequency π/L and
    refined with ``brentq`` on ``control.frequency_response``; ``π/L`` itself (where ``L(-1)`` is real) is a
    phase crossover when ``L(-1) < 0``. ``control.margin`` is not used: for these loops (a double
    integrator at z = 1, a dozen states) its polynomial method warns and falls back to a coarse grid
    that finds crossovers which are not there.

    Parameters
    ----------
    Lsys : control.StateSpace
        A discrete SISO loop transfer.
    n_grid : int
        Points of the logarithmic frequency grid the crossovers are bracketed on.

    Returns
    -------
    dict
        ``gain_margin`` (smallest k > 1 with k L = -1), ``phase_crossover_rad_s`` (where),
        ``gain_reduction_margin`` (largest k < 1 with k L = -1: the loop is conditionally stable),
        ``phase_margin_deg`` (180° + arg L at the gain crossover, in (-180°, 180°], the smallest in
        magnitude) and ``gain_crossover_rad_s``. Each is None when there is no such crossover.
    """
    w_n = np.pi / Lsys.dt

    def resp(w):
        return np.atleast_1d(np.squeeze(control.frequency_response(Lsys, w).complex))

    w = np.logspace(-3, np.log10(w_n), n_grid)[:-1]
    w180 = [x for x in _roots(lambda x: resp(x).imag, w) if resp(np.array([x]))[0].real < 0]
    if resp(np.array([w_n]))[0].real < 0:
        w180.append(w_n)
    gms = [(float(1.0 / abs(resp(np.array([x]))[0])), float(x)) for x in w180]
    up = min((g for g in gms if g[0] > 1.0), default=(None, None))
    down = max((g for g in gms if g[0] < 1.0), default=(None, None))
    pms = []
    for x in _roots(lambda x: np.abs(resp(x)) - 1.0, w):
        pm: Any = 180.0 + float(np.degrees(np.angle(resp(np.array([x]))[0])))
        pms.append((pm - 360.0 if pm > 180.0 else pm, float(x)))
    pm = min(pms, key=lambda p: abs(p[0]), default=(None, None))
    return {"gain_margin": up[0], "phase_crossover_rad_s": up[1], "gain_reduction_margin": down[0],
            "phase_margin_deg": pm[0], "gain_crossover_rad_s": pm[1]}


def _reduced(lin, out, inp):
    """The SISO channel ``inp → out`` of a linearisation, without the states nothing depends on."""
    A, B, C, D = (np.asarray(m, dtype=float) for m in (lin.A, lin.B, lin.C, lin.D))
    keep = dead_states(A, C[[out], :])
    ix = np.ix_(keep, keep)
    return control.ss(A[ix], B[keep][:, [inp]], C[[out]][:, keep], D[[out]][:, [inp]], lin.dt)
