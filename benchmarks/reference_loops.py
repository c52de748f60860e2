"""Reference implementations of the default 1-D thesis loop, as yardsticks for mrcontrol's engines.

Two plain copies of the loop of Fig. 3-1 (TDC + TSM controller with backward differences and the delayed
acceleration estimate, saturation, the bead's RK4 zero-order-hold plant, the sine flow, the step
disturbance and the seeded sensor noise), written without mrcontrol's kernels and adapters:

* :func:`hand_fused` steps B members at once in one hand-written numpy loop on arrays of shape (B,).
  ``benchmarks/bench_batch.py`` times it next to :func:`mrcontrol.simulate_batch`: what a competent
  engineer's own vectorised loop costs, so the batched runner's overhead can be read off.
* :func:`plain_loop` builds the loop from seven plain ``control.nlsys`` blocks and :func:`run_plain`
  runs it with ``control.input_output_response``. ``benchmarks/bench_single_run.py`` times it next to
  :func:`mrcontrol.simulate`: what python-control costs on the same diagram without mrcontrol's
  ``Kernel`` / ``io_block`` adapters.

This is a deliberate second copy of the math, kept only here, in the benchmarks, as a yardstick; the
package itself has one copy of every block. Setup (constants, noise tables) may call mrcontrol
(:func:`~mrcontrol.blocks.plant.plant_constants`, :func:`~mrcontrol.blocks.sensor.noise_table`); the
stepping never does. The formulas follow mrcontrol's kernels operation for operation, so the results
agree to the last bit or nearly (``tests/test_reference_loops.py`` keeps both references honest against
:func:`mrcontrol.simulate_batch` and :func:`mrcontrol.simulate`, to 1e-9).

Only the default structure is covered: one axis, no filter or estimator (``filter.placement =
"none"``), the ``delayed`` acceleration estimate, a per-axis limit and the sine flow. Anything else is
refused with a ``ValueError``.
"""

from types import SimpleNamespace

import control
import numpy as np

from mrcontrol.blocks.plant import plant_constants
from mrcontrol.blocks.sensor import noise_table

__all__ = ["hand_fused", "plain_loop", "plain_initial_state", "run_plain"]

#: A disturbance sample within this many seconds of the step time counts as after it (as in mrcontrol).
TIME_EPS = 1e-12


def _check_structure(scenarios):
    """Refuse scenarios these references do not cover, or members that differ in structure."""
    first = scenarios[0] if scenarios else None
    if first is None:
        raise ValueError("scenarios = []: need at least one scenario")
    for i, sc in enumerate(scenarios):
        if (sc.n_axes != 1 or sc.filter.placement != "none" or sc.controller.acceleration_estimate != "delayed"
                or sc.actuator.limit != "per-axis" or sc.flow.function is not None):
            raise ValueError(f"scenarios[{i}]: the references cover the default 1-D structure only (one "
                             "axis, no filter, delayed acceleration estimate, per-axis limit, sine flow)")
        s, s0 = sc.simulation, first.simulation
        if ((s.sample_time, s.duration, s.substeps) != (s0.sample_time, s0.duration, s0.substeps)
                or sc.trajectory != first.trajectory):
            raise ValueError(f"scenarios[{i}]: differs from scenarios[0] in sample time, duration, "
                             "sub-steps or trajectory")


def _shared(values):
    """One float when every member has the same value (as mrcontrol stacks it), else an array (B,)."""
    values = [float(v) for v in values]
    return values[0] if all(v == values[0] for v in values) else np.array(values)


def _constants(scenarios):
    """Per-member numbers of the controller, actuator, plant, flow and disturbance.

    Parameters
    ----------
    scenarios : list of Scenario
        Default 1-D structure (checked by the caller).

    Returns
    -------
    types.SimpleNamespace
        Each field a float (equal in every member) or an array of shape (B,).
    """
    def get(fn):
        return _shared([fn(sc) for sc in scenarios])

    def gain(name):
        return get(lambda sc: np.ravel(getattr(sc.controller, name))[0])

    plants = [plant_constants(sc.bead, sc.blood, sc.up) for sc in scenarios]
    drags = [k.drag for k in plants]
    return SimpleNamespace(
        Gbar=gain("Gbar"), Kd=gain("Kd"), Kp=gain("Kp"), gamma=gain("gamma"), lam=gain("lam"),
        Kaw=gain("Kaw"), Ktsm=get(lambda sc: 0.0 if sc.controller.law == "tdc" else np.ravel(sc.controller.Ktsm)[0]),
        aw=get(lambda sc: 1.0 if sc.controller.tdc_antiwindup else 0.0),
        u_max=get(lambda sc: sc.actuator.limit_value),
        force_gain=_shared([k.force_gain for k in plants]), weight=_shared([k.weight[0] for k in plants]),
        inv_mass=_shared([1.0 / k.mass for k in plants]),
        stokes=_shared([c.stokes for c in drags]), form=_shared([c.form for c in drags]),
        newton=_shared([c.newton for c in drags]), root=_shared([c.reynolds_root for c in drags]),
        flow_dir=get(lambda sc: sc.flow_direction[0]), flow_mean=get(lambda sc: sc.flow.mean),
        flow_amp=get(lambda sc: sc.flow.amplitude), flow_w=get(lambda sc: 2.0 * np.pi * sc.flow.frequency),
        up=get(lambda sc: sc.up[0]), d_force=get(lambda sc: sc.disturbance.force),
        d_start=get(lambda sc: np.asarray(sc.disturbance.start) - TIME_EPS),
    )


def _desired(coef, bounds, t):
    """Desired position, velocity and acceleration of a 1-D trajectory (the quintic segments' Horner form).

    Parameters
    ----------
    coef : ndarray, shape (n_seg, 6)
        ``Trajectory.coefficients()[:, :, 0]``: a_k multiplies τ**k.
    bounds : ndarray, shape (n_seg + 1,)
        ``Trajectory.boundaries``, s.
    t : float or ndarray, shape (n_t,)
        Time, s; held at the start before 0 and at the last point after the end.

    Returns
    -------
    p_d, v_d, a_d : float or ndarray, shape of ``t``
        m, m/s, m/s².
    """
    i = np.clip(np.searchsorted(bounds, t, side="right") - 1, 0, len(coef) - 1)
    tau = np.clip(t, 0.0, bounds[-1]) - bounds[i]
    c = coef[i].T                                                       # (6,) or (6, n_t)
    p = c[0] + tau * (c[1] + tau * (c[2] + tau * (c[3] + tau * (c[4] + tau * c[5]))))
    v = c[1] + tau * (2 * c[2] + tau * (3 * c[3] + tau * (4 * c[4] + tau * 5 * c[5])))
    a = 2 * c[2] + tau * (6 * c[3] + tau * (12 * c[4] + tau * 20 * c[5]))
    return p, v, a


def _law(y, p_d, v_d, a_d, y1, y2, y3, u1, us1, integral, g, L):
    """One sample of the TDC + TSM law with anti-windup, backward differences, delayed p̈_{t-L}.

    Parameters
    ----------
    y, p_d, v_d, a_d : ndarray
        Measurement (m) and desired motion (m, m/s, m/s²) at sample k.
    y1, y2, y3, u1, us1, integral : ndarray
        The controller's states: delayed measurements, previous command and saturated command, I_{k-1}.
    g : types.SimpleNamespace
        Gains (:func:`_constants`).
    L : float
        Period, s.

    Returns
    -------
    u, integral : ndarray
        The command u_k (T/m, before saturation) and I_k (m·s).
    """
    e = p_d - y
    e_dot = v_d - (y - y1) / L
    acc = (y1 - 2.0 * y2 + y3) / L**2
    integral = integral + L * (e + g.Kaw * (us1 - u1))
    s = e_dot + g.Kd * e + g.Kp * integral                         # the sliding variable
    tsm = g.Ktsm * np.abs(s) ** g.gamma * np.clip(g.lam * s, -1.0, 1.0)
    u = g.aw * us1 + (1.0 - g.aw) * u1 + g.Gbar * (a_d - acc + g.Kd * e_dot + g.Kp * e + tsm)
    return u, integral


def _rk4_hold(p, v, u, v_f, d, k, L, n_sub):
    """The bead (eq. 3-1) over one period with u, v_f and d held: ``n_sub`` classical RK4 steps.

    Parameters
    ----------
    p, v : ndarray
        Position (m) and velocity (m/s) at the start of the period.
    u, v_f, d : ndarray or float
        Saturated command (T/m), flow velocity (m/s), disturbance force (N).
    k : types.SimpleNamespace
        Plant constants (:func:`_constants`).
    L : float
        Period, s.
    n_sub : int
        Sub-steps.

    Returns
    -------
    p, v : ndarray
        At the end of the period.
    """
    h = L / n_sub
    held = k.force_gain * u - k.weight + d

    def accel(vel):
        dv = vel - v_f
        speed = np.abs(dv)
        return (held - dv * (k.stokes + speed * (k.form / (1.0 + k.root * np.sqrt(speed)) + k.newton))) * k.inv_mass

    for _ in range(n_sub):
        a1 = accel(v)
        v2 = v + 0.5 * h * a1
        a2 = accel(v2)
        v3 = v + 0.5 * h * a2
        a3 = accel(v3)
        v4 = v + h * a3
        a4 = accel(v4)
        p = p + h / 6.0 * (v + 2.0 * v2 + 2.0 * v3 + v4)
        v = v + h / 6.0 * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
    return p, v


def hand_fused(scenarios):
    """Run B structurally equal default 1-D scenarios in one hand-written numpy loop.

    The desired motion is precomputed for all sample times (it does not depend on the member); the flow
    and the disturbance are computed in the loop, each step, on (B,) arrays (or floats where every
    member shares the values).

    Parameters
    ----------
    scenarios : list of Scenario
        E.g. ``members(n)[2]`` of ``bench_batch.py``: they may differ in seed, gains, bead, blood, flow,
        disturbance, noise and ``actuator.u_max``, not in structure.

    Returns
    -------
    dict
        ``"p"`` (m), ``"p_d"`` (m), ``"u_sat"`` (T/m), each of shape (n_t, B): row k is sample k, column
        j member j (the transpose of ``simulate_batch(...).signals[name][0]``).

    Raises
    ------
    ValueError
        For a structure the references do not cover, or members that differ in structure.
    """
    scenarios = list(scenarios)
    _check_structure(scenarios)
    sim, B = scenarios[0].simulation, len(scenarios)
    L, n_sub, times = sim.sample_time, sim.substeps, sim.times
    n_t = len(times)
    k = _constants(scenarios)
    traj = scenarios[0].trajectory
    p_d, v_d, a_d = _desired(traj.coefficients()[:, :, 0], traj.boundaries, times)
    noise = np.stack([noise_table(sc.sensor, n_t, 1, np.random.default_rng(sc.simulation.seed))[0]
                      for sc in scenarios], axis=1)                      # (n_t, B)
    p = np.full(B, float(scenarios[0].trajectory.start[0]))
    v, y1, y2, y3 = np.zeros(B), p.copy(), p.copy(), p.copy()
    u1, us1, integral = np.zeros(B), np.zeros(B), np.zeros(B)
    P, U = np.empty((n_t, B)), np.empty((n_t, B))
    with np.errstate(all="ignore"):
        for i in range(n_t):
            t = times[i]
            y = p + noise[i]                                            # sensor
            u, integral = _law(y, p_d[i], v_d[i], a_d[i], y1, y2, y3, u1, us1, integral, k, L)
            u_sat = np.clip(u, -k.u_max, k.u_max)                        # actuator
            v_f = k.flow_dir * (k.flow_mean + k.flow_amp * np.sin(k.flow_w * t))
            d = k.up * np.where(t >= k.d_start, k.d_force, 0.0)
            P[i], U[i] = p, u_sat
            y3, y2, y1, u1, us1 = y2, y1, y, u, u_sat
            p, v = _rk4_hold(p, v, u_sat, v_f, d, k, L, n_sub)
    return {"p": P, "p_d": np.repeat(p_d[:, None], B, axis=1), "u_sat": U}


def _static(fn, inputs, outputs, name):
    """A static ``control.nlsys`` block (``dt=None``) with output function ``fn(t, x, u, params)``."""
    return control.nlsys(None, fn, inputs=inputs, outputs=outputs, name=name, dt=None)


def _plain_blocks(sc):
    """The seven blocks, as plain ``control.nlsys`` systems on 1-D arrays (see :func:`plain_loop`)."""
    k, L, n_sub = _constants([sc]), sc.simulation.sample_time, sc.simulation.substeps
    coef, bounds = sc.trajectory.coefficients()[:, :, 0], sc.trajectory.boundaries

    def ctrl_output(t, x, u, params):
        y1, y2, y3, u1, us1, integral, _zv, _za, _a1 = x.reshape(9, 1)
        y, p_d, v_d, a_d, _u_sat, _u_cmd = u.reshape(6, 1)
        return _law(y, p_d, v_d, a_d, y1, y2, y3, u1, us1, integral, k, L)[0]

    def ctrl_update(t, x, u, params):
        y1, y2, y3, u1, us1, integral, zv, za, a1 = x.reshape(9, 1)
        y, p_d, v_d, a_d, u_sat, u_cmd = u.reshape(6, 1)
        integral = integral + L * ((p_d - y) + k.Kaw * (us1 - u1))
        a_now = (y - 2.0 * y1 + y2) / L**2                          # stored, not used by this estimate
        return np.concatenate([y, y1, y2, u_cmd, u_sat, integral, zv, za, a_now])

    def plant_update(t, x, u, params):
        return np.concatenate(_rk4_hold(x[:1], x[1:], u[:1], u[1:2], u[2:], k, L, n_sub))

    return [
        _static(lambda t, x, u, params: np.array(_desired(coef, bounds, t)), 0, ["p_d", "v_d", "a_d"], "traj"),
        _static(lambda t, x, u, params: np.array([k.flow_dir * (k.flow_mean + k.flow_amp * np.sin(k.flow_w * t))]),
                0, ["v_f"], "flow"),
        _static(lambda t, x, u, params: np.array([k.up * (k.d_force if t >= k.d_start else 0.0)]), 0, ["d"], "dist"),
        _static(lambda t, x, u, params: u[:1] + u[1:], ["p", "n"], ["y"], "sensor"),
        control.nlsys(ctrl_update, ctrl_output, inputs=["y", "p_d", "v_d", "a_d", "u_sat", "u_cmd"], outputs=["u"],
                      states=["y1", "y2", "y3", "u1", "us1", "integral", "zv", "za", "a1"], name="ctrl", dt=L),
        _static(lambda t, x, u, params: np.clip(u, -k.u_max, k.u_max), ["u"], ["u_sat"], "sat"),
        control.nlsys(plant_update, lambda t, x, u, params: x[:1], inputs=["u", "v_f", "d"], outputs=["p"],
                      states=["p", "v"], name="plant", dt=L),
    ]


def plain_loop(scenario):
    """The default 1-D loop as an interconnection of seven plain ``control.nlsys`` blocks.

    ``traj``, ``flow``, ``dist`` (sources), ``sensor`` (``y = p + n``), ``sat`` (static, ``dt=None``),
    ``ctrl`` (the TDC + TSM law, computing ``e = p_d - y`` itself, with mrcontrol's nine controller states)
    and ``plant`` (the RK4 hold step; states p, v, output p), both discrete-time with ``dt = L``. The noise
    is the loop's input.

    Parameters
    ----------
    scenario : Scenario
        Default 1-D structure (any parameter values).

    Returns
    -------
    control.InterconnectedSystem
        Input ``n[0]`` (m); outputs ``p[0]`` (m), ``p_d[0]`` (m), ``u_sat[0]`` (T/m), so
        :func:`mrcontrol.signal` reads them.

    Raises
    ------
    ValueError
        For a structure the references do not cover.
    """
    _check_structure([scenario])
    conns = [["sensor.p", "plant.p"], ["ctrl.y", "sensor.y"], ["ctrl.p_d", "traj.p_d"], ["ctrl.v_d", "traj.v_d"],
             ["ctrl.a_d", "traj.a_d"], ["ctrl.u_sat", "sat.u_sat"], ["ctrl.u_cmd", "ctrl.u"], ["sat.u", "ctrl.u"],
             ["plant.u", "sat.u_sat"], ["plant.v_f", "flow.v_f"], ["plant.d", "dist.d"]]
    return control.interconnect(_plain_blocks(scenario), connections=conns, inplist=["sensor.n"], inputs=["n[0]"],
                                outlist=["plant.p", "traj.p_d", "sat.u_sat"], outputs=["p[0]", "p_d[0]", "u_sat[0]"],
                                name="plain")


def plain_initial_state(scenario):
    """The initial state of :func:`plain_loop`: at rest at the trajectory's start.

    Parameters
    ----------
    scenario : Scenario

    Returns
    -------
    ndarray, shape (11,)
        The controller's nine states (y1, y2, y3 = start; u1, us1, integral = 0; zv = start; za, a1 = 0),
        then the plant's p = start, v = 0.
    """
    p0 = float(scenario.trajectory.start[0])
    return np.array([p0, p0, p0, 0.0, 0.0, 0.0, p0, 0.0, 0.0, p0, 0.0])


def run_plain(scenario):
    """Run :func:`plain_loop` over the scenario's sample times with its seeded noise table as the input.

    Parameters
    ----------
    scenario : Scenario

    Returns
    -------
    control.TimeResponseData
        ``control.input_output_response(loop, t, U=noise, X0=...)``; outputs ``p[0]``, ``p_d[0]``,
        ``u_sat[0]``.
    """
    loop = plain_loop(scenario)
    sim = scenario.simulation
    t = sim.times
    noise = noise_table(scenario.sensor, len(t), 1, np.random.default_rng(sim.seed))[0]
    return control.input_output_response(loop, t, U=noise, X0=plain_initial_state(scenario))
