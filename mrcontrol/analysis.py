"""Linear analysis of the block diagram: desired dynamics, operating points, the sampled closed loop,
the Ḡ stability limit, loop margins and noise paths — on python-control's LTI tools.

**What linearisation does to the TSM term.** The TSM term ``K_tsm |x|^γ sat(λ x)`` behaves like
``K_tsm λ |x|^γ x`` near the sliding manifold, so for γ > 0 its derivative at x = 0 is exactly zero:
the TSM term drops out of the linear model, whose dynamics are those of the TDC law alone. Finite
differences cannot see that (the slope of ``|x|^{1+γ}`` over a step h is ``h^γ``, which vanishes only
slowly), so :func:`linearize_loop` linearises the loop with ``K_tsm = 0`` — the same diagram, with the
derivative the TSM term has at the operating point. The TSM's nonlinear effect must be judged by
simulation. The manifold's integral then feeds nothing back, and states that no other state or output
depends on (that integral, unused differentiator-filter states) are left out of the eigenvalues: their
eigenvalue 1 is not a property of the loop.
"""

from dataclasses import replace
from typing import NamedTuple

import control
import numpy as np

from .batch import plan, run_kernels
from .errors import MrcontrolError
from .filters import measurement_variance
from .loop import _connections, build_blocks, build_kernels, build_loop, initial_state
from .physics import drag_force
from .plant import plant_constants
from .trajectory import Trajectory

__all__ = [
    "AnalysisError", "desired_dynamics", "sliding_manifold", "hover_scenario", "trim_command",
    "operating_point", "run_from_operating_point", "linearize_loop", "LinearLoop", "spectral_radius", "gbar_critical",
    "gbar_critical_nonlinear", "open_loop", "loop_margins", "noise_input_loop", "noise_path",
]


class AnalysisError(MrcontrolError, ValueError):
    """The analysis cannot be done for this scenario (no operating point, an unstable loop, …)."""


# --- desired dynamics -----------------------------------------------------------------------------

def desired_dynamics(Kd, Kp):
    """The desired error dynamics s² + K_d s + K_p (eq. 2-9) as a transfer function and its numbers.

    Returns
    -------
    dict
        ``tf`` = 1 / (s² + K_d s + K_p) (from the TDE error ε to e, eq. 2-18), ``poles``,
        ``natural_frequency`` ω_n = √K_p (rad/s), ``damping_ratio`` ζ = K_d / (2 √K_p) and
        ``settling_time`` (2 %, s, from the step response).
    """
    tf = control.tf([1.0], [1.0, float(Kd), float(Kp)])
    wn = float(np.sqrt(Kp))
    zeta = float(Kd) / (2.0 * wn) if wn > 0 else float("inf")
    info = control.step_info(tf, SettlingTimeThreshold=0.02)
    return {"tf": tf, "poles": np.sort_complex(control.poles(tf)), "natural_frequency": wn,
            "damping_ratio": zeta, "settling_time": float(info["SettlingTime"])}


def sliding_manifold(Kd, Kp):
    """The sliding variable of eq. 2-20, x = ė + K_d e + K_p ∫e, as the transfer function e → x.

    ``(s² + K_d s + K_p) / s``: its zeros are the desired poles (on x = 0 the error obeys eq. 2-9) and
    the integral gives a pole at 0.
    """
    return control.tf([1.0, float(Kd), float(Kp)], [1.0, 0.0])


# --- operating points -----------------------------------------------------------------------------

def hover_scenario(scenario, position=None, flow_speed=None, force=None):
    """The scenario held at a fixed point: constant p_d, a constant flow and a constant force.

    Parameters
    ----------
    scenario : Scenario
    position : array_like, optional
        Hover point, m (default the trajectory's start).
    flow_speed : float, optional
        Constant flow speed down the vessel, m/s (default the profile's mean).
    force : float, optional
        Disturbance force along z, N, acting from t = 0 (default the scenario's).
    """
    speed = scenario.flow.mean if flow_speed is None else float(flow_speed)
    if not np.isfinite(speed):
        raise AnalysisError(f"flow speed = {speed!r}: an unbounded flow has no operating point")
    p = scenario.trajectory.start if position is None else tuple(np.atleast_1d(position).astype(float))
    f = scenario.disturbance.force if force is None else float(force)
    return replace(_noise_off(scenario), trajectory=Trajectory(p, ()),
                   flow=replace(scenario.flow, mean=speed, amplitude=0.0, function=None),
                   disturbance=replace(scenario.disturbance, force=f, start=0.0))


def _noise_off(scenario):
    """The scenario without sensor noise, keeping the Kalman R that the noise spec implied."""
    f = scenario.filter
    if f.measurement_variance is None and scenario.sensor.noise != "none":
        f = replace(f, measurement_variance=measurement_variance(scenario.sensor, f))
    return replace(scenario, sensor=replace(scenario.sensor, noise="none"), filter=f)


def trim_command(scenario):
    """The command (T/m, per axis) that holds the bead still in a hover scenario, by hand:
    ``V M u = W_a ẑ + F_d(-v_f) - d`` (eq. 3-1 with p̈ = ṗ = 0)."""
    k = plant_constants(scenario.bead, scenario.blood, scenario.up)
    v_f = scenario.flow.mean * scenario.flow_direction
    drag = drag_force(-v_f, k.radius, k.fluid_density, k.viscosity, k.drag_scale)
    d = scenario.disturbance.force * scenario.up
    return (k.weight + drag - d) / k.force_gain


def _tdc_only(scenario):
    return replace(scenario, controller=replace(scenario.controller, Ktsm=0.0))


def operating_point(scenario):
    """``control.find_operating_point`` of the sampled closed loop of a hover scenario.

    The search starts from the loop's rest state (command 0), not from the answer. Returns
    ``(loop, xeq)`` and raises :class:`AnalysisError` when there is no operating point: a trim beyond
    the actuator limit, or a search that does not converge.
    """
    u = trim_command(scenario)
    u_max = scenario.actuator.u_max
    if u_max is not None:
        size = np.linalg.norm(u) if scenario.actuator.limit == "norm" else np.max(np.abs(u))
        if size > u_max:
            raise AnalysisError(
                f"no operating point: holding the bead needs {size * 1e3:.1f} mT/m, more than "
                f"actuator.u_max = {u_max * 1e3:.1f} mT/m (weight, drag of a {scenario.flow.mean:g} m/s flow "
                f"and the disturbance)")
    loop = build_loop(scenario)
    x0 = initial_state(scenario, loop)
    if scenario.filter.placement == "kalman":
        x0 = _steady_covariance(scenario, loop, x0)
    with np.errstate(all="ignore"):
        res = control.find_operating_point(loop, x0, [], return_result=True)
    xeq = np.asarray(res.states, dtype=float)
    step = loop._rhs(0.0, xeq, np.zeros(0)) - xeq
    residual = float(np.max(np.abs(step))) if np.all(np.isfinite(step)) else float("inf")
    if residual > 1e-8:                   # judged by the state update itself, not the solver's flag
        raise AnalysisError(f"no operating point found for this scenario (the search stopped with a "
                            f"state update of {residual:.3g}: {res.result.message.strip()})")
    return loop, xeq


def _steady_covariance(scenario, loop, x0):
    """Start the search with the Kalman covariance at its steady state.

    The covariance entries span 1e-9 m² to 1e2 (m/s²)², far below the root finder's tolerance at the
    small end, so the search alone would accept a covariance that has not converged; the Riccati
    recursion does not depend on the measurements, so its fixed point is found here by iterating it.
    """
    from .filters import kalman_step
    from .loop import _kalman
    kf = _kalman(scenario)
    P = kf.P.copy()
    for _ in range(20000):
        _, P_next = kalman_step(np.zeros(3), P, 0.0, kf.F, kf.Q, kf.R[0, 0])
        if np.allclose(P_next, P, rtol=1e-13, atol=0):
            break
        P = P_next
    x0 = x0.copy()
    n = scenario.n_axes
    start = next(i for i, lab in enumerate(loop.state_labels) if lab.startswith("kf_P00["))
    x0[start:start + 9 * n] = np.repeat(P.reshape(9, 1), n, axis=1).reshape(-1)
    return x0


# --- closed-loop linearisation ---------------------------------------------------------------------

class LinearLoop(NamedTuple):
    """The linearised sampled closed loop."""

    sys: control.StateSpace   #: discrete-time, dt = L (all states)
    xeq: np.ndarray           #: operating point of the full loop
    kept: list                #: labels of the states whose eigenvalues count
    eigenvalues: np.ndarray   #: discrete eigenvalues of the kept states
    spectral_radius: float
    continuous_poles: np.ndarray   #: log(z) / L


def _dead_states(A, C):
    """Indices of states nothing depends on (no other state, no output), removed repeatedly."""
    keep = list(range(A.shape[0]))
    changed = True
    while changed:
        changed = False
        for i in list(keep):
            others = [j for j in keep if j != i]
            if not np.any(A[others, i]) and not np.any(C[:, i]):
                keep.remove(i)
                changed = True
    return keep


def linearize_loop(scenario):
    """``control.linearize`` of the sampled closed loop at its hover operating point.

    Parameters
    ----------
    scenario : Scenario
        A hover scenario (see :func:`hover_scenario`).

    Returns
    -------
    LinearLoop
    """
    sc = _tdc_only(scenario)
    loop, xeq = operating_point(sc)
    lin = control.linearize(loop, xeq, [])
    A, C = np.asarray(lin.A), np.asarray(lin.C)
    keep = _dead_states(A, C)
    ev = np.linalg.eigvals(A[np.ix_(keep, keep)])
    L = sc.simulation.sample_time
    with np.errstate(divide="ignore"):
        cpoles = np.log(ev.astype(complex)) / L
    return LinearLoop(lin, xeq, [loop.state_labels[i] for i in keep], ev, float(np.max(np.abs(ev))), cpoles)


def spectral_radius(scenario):
    """Spectral radius of the linearised sampled closed loop (< 1: locally stable)."""
    return linearize_loop(scenario).spectral_radius


def gbar_critical(scenario, lo=1e-5, hi=2e-2, tol=1e-7):
    """The smallest Ḡ above which the spectral radius of the linear loop reaches 1 (bisection).

    ``scenario`` is a hover scenario; its ``controller.Gbar`` is replaced. Returns NaN when the loop
    is stable over the whole bracket.
    """
    def rho(g):
        return spectral_radius(replace(scenario, controller=replace(scenario.controller, Gbar=g)))

    if rho(lo) >= 1.0:
        raise AnalysisError(f"the loop is unstable already at Gbar = {lo:g}")
    if rho(hi) < 1.0:
        return float("nan")
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if rho(mid) < 1.0 else (lo, mid)
    return 0.5 * (lo + hi)


def gbar_critical_nonlinear(scenario, gbars, duration=2.0, offset=5e-6):
    """The Ḡ limit of the nonlinear sampled loop, from one batched run over a grid of Ḡ.

    Like the linear prediction it is the limit of the TDC law: the TSM term is off (it drops out of the
    linear model; near the manifold its |x|^γ keeps a small chattering that never decays).

    Each member starts at its hover operating point with the bead displaced by ``offset`` (m) and runs
    ``duration`` s; a member is unstable when the displacement over the last quarter of the run is still
    as large as the initial offset (the oscillation did not decay) or the run diverges.

    Returns
    -------
    gbar_limit : float
        The first unstable Ḡ of the grid, interpolated halfway to the last stable one (NaN if none).
    growth : ndarray
        Largest displacement over the last quarter divided by the offset, per Ḡ.
    """
    gbars = np.asarray(gbars, dtype=float)
    sc = _tdc_only(replace(scenario, simulation=replace(scenario.simulation, duration=duration)))
    members = [replace(sc, controller=replace(sc.controller, Gbar=float(g))) for g in gbars]
    out = run_from_operating_point(members, ("p",), offset=offset)
    dev = np.max(np.abs(out["p"] - np.asarray(sc.trajectory.start)[:, None, None]), axis=0)   # (B, n_t)
    n = dev.shape[-1]
    q4 = np.nanmax(dev[:, 3 * n // 4:], axis=-1)
    growth = np.where(np.all(np.isfinite(dev), axis=-1), q4 / offset, np.inf)
    unstable = ~(growth < 1.0)
    if not unstable.any():
        return float("nan"), growth
    j = int(np.argmax(unstable))
    return (float(gbars[j]) if j == 0 else 0.5 * float(gbars[j - 1] + gbars[j])), growth


def run_from_operating_point(members, record, offset=0.0):
    """One batched run of structurally equal hover scenarios, every member starting at the operating
    point of the first (found with the noise off) with the bead displaced by ``offset`` (m).

    Returns the recorded loop outputs, as :func:`mrcontrol.batch.run_kernels`.
    """
    loop, xeq = operating_point(_noise_off(members[0]))
    x0 = np.repeat(xeq[:, None], len(members), axis=1)
    if offset:
        x0[[i for i, lab in enumerate(loop.state_labels) if lab.startswith("plant_p[")]] += offset
    return run_kernels(plan(loop, build_kernels(members)), x0, members[0].simulation.times, record=record)


# --- loop margins and noise paths ------------------------------------------------------------------

def open_loop(scenario):
    """The diagram broken at the actuator input: input ``u_in[i]`` drives the plant, output ``u_sat[i]``
    is what the loop would feed back. Built with ``control.interconnect`` from the same blocks and
    signal names as :func:`~mrcontrol.loop.build_loop`."""
    sc = _tdc_only(scenario)
    blocks = build_blocks(sc)
    conns = [c for c in _connections(sc.filter.placement) if c[0] != "plant.u"]
    n = sc.n_axes
    return control.interconnect(
        list(blocks.values()), connections=conns, inplist=["plant.u"], check_unused=False,
        inputs=[f"u_in[{i}]" for i in range(n)], outlist=["sat.u_sat", "plant.p"],
        outputs=[f"u_sat[{i}]" for i in range(n)] + [f"p[{i}]" for i in range(n)], name="open_loop")


def loop_margins(scenario, axis=0):
    """Gain and phase margins of the loop broken at the actuator input of one axis.

    The loop transfer is ``L(z) = -∂u_sat/∂u_in`` (the loop closes with ``u_in = u_sat``, so with
    python-control's negative-feedback convention ``L`` is minus the open-loop transfer).

    Returns
    -------
    dict
        ``L`` (discrete SISO StateSpace), ``gain_margin`` (ratio), ``phase_margin`` (deg), ``wg``, ``wp``
        (rad/s), ``S`` = 1/(1+L), ``T`` = L/(1+L).
    """
    sc = _tdc_only(scenario)
    closed, xeq = operating_point(sc)
    ol = open_loop(sc)
    # The open loop's states are the closed loop's, in the same subsystem order.
    u_trim = trim_command(sc)
    lin = control.linearize(ol, xeq, u_trim)
    n = sc.n_axes
    Lsys = -_reduced(lin, axis, axis)
    gm, pm, wg, wp = _refined_margins(Lsys)
    S = control.feedback(control.ss([], [], [], [[1.0]], dt=lin.dt), Lsys)
    T = control.feedback(Lsys, 1.0)
    return {"L": Lsys, "gain_margin": float(gm), "phase_margin": float(pm), "wg": float(wg), "wp": float(wp),
            "S": S, "T": T, "n_axes": n}


def _refined_margins(Lsys):
    """``control.margin``, with each crossover refined on the frequency response.

    For this discrete loop python-control 0.10.2's ``stability_margins`` returns a phase margin about
    0.4° off its own ``frequency_response`` at the crossover it reports, so the crossovers it finds are
    refined with ``scipy.optimize.brentq`` and the margins read from ``control.frequency_response``.
    """
    from scipy.optimize import brentq
    gm, pm, wg, wp = control.margin(Lsys)

    def resp(w):
        return complex(np.squeeze(control.frequency_response(Lsys, [w]).complex))

    def refine(fn, w0):
        if not np.isfinite(w0) or w0 <= 0:
            return w0
        lo, hi = 0.8 * w0, min(1.25 * w0, np.pi / Lsys.dt * (1 - 1e-9))
        return brentq(fn, lo, hi, xtol=1e-10) if fn(lo) * fn(hi) < 0 else w0

    wp = refine(lambda w: abs(resp(w)) - 1.0, wp)
    if np.isfinite(wp) and wp > 0:
        pm = 180.0 + np.degrees(np.angle(resp(wp)))
    wg = refine(lambda w: resp(w).imag, wg)
    if np.isfinite(wg) and wg > 0:
        gm = 1.0 / abs(resp(wg))
    return gm, pm, wg, wp


def noise_input_loop(scenario):
    """The closed loop with the sensor noise as an input ``n[i]`` (the noise block left out), and its
    hover operating point. Outputs ``u_sat[i]``, ``e[i]``, ``p[i]``. The TSM term is off, as in
    :func:`linearize_loop`.

    Returns
    -------
    sys : control.InterconnectedSystem
    xeq : ndarray
        The operating point with ``n = 0``.
    """
    sc = _tdc_only(_noise_off(scenario))
    _, xeq = operating_point(sc)
    blocks = build_blocks(sc)
    conns = [c for c in _connections(sc.filter.placement) if c[0] != "sensor.n"]
    n = sc.n_axes
    sys = control.interconnect(
        [b for name, b in blocks.items() if name != "noise"], connections=conns, inplist=["sensor.n"],
        inputs=[f"n[{i}]" for i in range(n)], outlist=["sat.u_sat", "err.e", "plant.p"],
        outputs=[f"{s}[{i}]" for s in ("u_sat", "e", "p") for i in range(n)], check_unused=False,
        name="noise_path")
    return sys, xeq


def noise_path(scenario):
    """Linear transfers from sensor noise ``n`` to the command ``u_sat`` and to the error ``e = p_d - p``.

    Returns
    -------
    dict
        ``to_u``, ``to_e`` (discrete SISO StateSpace, axis 0) and ``var_u``, ``var_e``: the variance each
        predicts for white noise of the scenario's variance (uniform ±a: a²/3), from the H2 norm
        ``Σ h_k²`` of the impulse response.
    """
    sys, xeq = noise_input_loop(scenario)
    n = scenario.n_axes
    lin = control.linearize(sys, xeq, np.zeros(n))
    to_u, to_e = _reduced(lin, 0, 0), _reduced(lin, n, 0)
    s = scenario.sensor
    var = s.amplitude**2 / 3.0 if s.noise == "uniform" else s.amplitude**2
    return {"to_u": to_u, "to_e": to_e, "var_u": var * _h2(to_u), "var_e": var * _h2(to_e), "noise_variance": var}


def _reduced(lin, out, inp):
    """The SISO channel ``inp → out`` of a linearisation, without the states nothing depends on."""
    A, B, C, D = (np.asarray(m, dtype=float) for m in (lin.A, lin.B, lin.C, lin.D))
    keep = _dead_states(A, C[[out], :])
    ix = np.ix_(keep, keep)
    return control.ss(A[ix], B[keep][:, [inp]], C[[out]][:, keep], D[[out]][:, [inp]], lin.dt)


def _h2(sys, tol=1e-14):
    """Σ h_k² of a discrete SISO system (its impulse response's energy); inf if it does not decay."""
    A, B, C, D = (np.asarray(m, dtype=float) for m in (sys.A, sys.B, sys.C, sys.D))
    rho = float(np.max(np.abs(np.linalg.eigvals(A)))) if A.size else 0.0
    if rho >= 1.0:
        return float("inf")
    n = int(np.ceil(np.log(tol) / np.log(max(rho, 1e-3)))) + 10
    x, total = B[:, 0].copy(), float(D[0, 0] ** 2)
    for _ in range(n):
        total += float((C @ x)[0] ** 2)
        x = A @ x
    return total
