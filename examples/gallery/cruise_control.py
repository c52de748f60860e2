"""python-control's cruise control (``examples/cruise-control.py``) as a sampled-data loop, batched over a
grid of vehicle masses, PI gains and anti-windup gains.

It follows python-control's example ``examples/cruise-control.py`` (Åström & Murray, *Feedback Systems*,
2nd ed., Section 4.1, Fig. 4.3 "car with cruise control encountering a sloping road", and Examples 11.5
and 11.6, integrator windup and anti-windup): the nonlinear vehicle of that file (engine torque curve,
five gears, rolling friction, aerodynamic drag and road slope; its ``vehicle_update`` and
``motor_torque``) under its PI controller with anti-windup (``pi_update``, ``pi_output``; kp = 0.5,
ki = 0.1, kaw = 2). The functions are python-control's, written in broadcasting numpy (``np.sin``,
``np.sign``, ``np.clip``; the gear indexes an array), so they take one member or a trailing member axis;
the one difference, ``np.sign(0) = 0`` where the example's ``copysign(1, 0)`` is 1, is at v = 0 only.

The continuous vehicle is sampled by ``mrcontrol.sampled(vehicle, DT)`` (RK4 sub-steps, the throttle held
over each period); the PI controller is discrete at DT = 0.1 s (its integrator stepped by forward Euler);
two source blocks close the loop: ``driver`` (the set speed vref = 20 m/s and gear 4) and ``road``
(Example 11.5's hill: the slope ramps from 0 to 6 degrees over 1 s from t = 5 s). The loop is wired by
signal name with ``control.interconnect``.

What it shows: ``mrcontrol.batch_response`` runs the grid of vehicle masses (1000 ... 1600 kg, the
example's 1200 and 1600 among them; from about 1700 kg the car cannot climb this hill at 20 m/s in 4th
gear), proportional gains kp (0.2 ... 1) and anti-windup gains kaw (0, no anti-windup, as Example 11.5,
and 2, Example 11.6) in one call, every member equal to ``control.input_output_response`` of the same
loop with that member's ``params`` (checked on a few members; the largest relative difference is
printed). The hill slows the car by 0.4 ... 1.8 m/s (printed), more for a heavy car and a low gain; the
integrator brings it back to 20 m/s, its throttle settling at the trim the force balance on the slope
gives (printed against it). At 1600 kg the throttle saturates: without anti-windup the integrator winds
up and the car overshoots 20 m/s by 0.4 m/s; with kaw = 2 it does not.

Run:  python examples/gallery/cruise_control.py [--out cruise_control.png]
"""

import argparse
import time

import control
import matplotlib.pyplot as plt
import numpy as np

import mrcontrol as mr
from mrcontrol.plotting import show_or_save

#: Controller period, s.
DT = 0.1
#: Sample times, s: 70 s as Example 11.5 (the hill starts at 5 s).
T = np.arange(701) * DT
#: python-control's vehicle parameters (``vehicle_update``, ``motor_torque``); alpha is gear ratio / wheel
#: radius for gears 1 ... 5, 1/m.
VEHICLE_PARAMS = {"m": 1600.0, "g": 9.8, "Cr": 0.01, "Cd": 0.32, "rho": 1.3, "A": 2.4,
                  "Tm": 190.0, "omega_m": 420.0, "beta": 0.4}
ALPHA = np.array([40.0, 25.0, 16.0, 12.0, 10.0])
#: python-control's PI gains (throttle per m/s, per m) and anti-windup gain (1/s).
PI_PARAMS = {"kp": 0.5, "ki": 0.1, "kaw": 2.0}
#: Set speed (m/s), gear, hill start (s) and default slope (degrees).
VREF, GEAR, T_HILL, HILL = 20.0, 4, 5.0, 6.0
#: The default grid: vehicle masses (kg), proportional gains (throttle per m/s), anti-windup gains (1/s).
MASSES = np.linspace(1000.0, 1600.0, 7)
KPS = np.array([0.2, 0.35, 0.5, 0.7, 1.0])
KAWS = np.array([0.0, 2.0])


def motor_torque(omega, params):
    """Engine torque (N m) at engine speed ``omega`` (rad/s): python-control's ``motor_torque``.

    Parameters
    ----------
    omega : float or ndarray
        Engine angular speed, rad/s.
    params : dict
        ``Tm`` (N m), ``omega_m`` (rad/s), ``beta`` (1).

    Returns
    -------
    float or ndarray
        Torque, N m, >= 0.
    """
    Tm, omega_m, beta = params.get("Tm", 190.0), params.get("omega_m", 420.0), params.get("beta", 0.4)
    return np.clip(Tm * (1 - beta * (omega / omega_m - 1) ** 2), 0, None)


def drag_force(v, theta, params):
    """The disturbance force Fd = Fg + Fr + Fa (N) of ``vehicle_update``: gravity on the slope, rolling
    friction, aerodynamic drag.

    Parameters
    ----------
    v : float or ndarray
        Speed, m/s.
    theta : float or ndarray
        Road slope, rad.
    params : dict
        ``m`` (kg), ``g`` (m/s²), ``Cr``, ``Cd``, ``rho`` (kg/m³), ``A`` (m²).

    Returns
    -------
    float or ndarray
        Fd, N.
    """
    m, g = params.get("m", 1600.0), params.get("g", 9.8)
    Cr, Cd, rho, A = (params.get(k, d) for k, d in (("Cr", 0.01), ("Cd", 0.32), ("rho", 1.3), ("A", 2.4)))
    return m * g * np.sin(theta) + m * g * Cr * np.sign(v) + 1 / 2 * rho * Cd * A * np.abs(v) * v


def vehicle_update(t, x, u, params):
    """python-control's vehicle dynamics dv/dt (m/s²); inputs throttle u (clipped to [0, 1]), gear, slope.

    Parameters
    ----------
    t : float
        Time, s.
    x : ndarray, shape (1,) or (1, B)
        Speed v, m/s.
    u : ndarray, shape (3,) or (3, B)
        Throttle (1), gear (1 ... 5), road slope (rad).
    params : dict

    Returns
    -------
    ndarray, shape (1,) or (1, B)
        dv/dt, m/s².
    """
    v, throttle, gear, theta = x[0], np.clip(u[0], 0, 1), u[1], u[2]
    alpha = ALPHA[np.asarray(gear).astype(int) - 1]           # gear ratio / wheel radius, 1/m
    F = alpha * motor_torque(alpha * v, params) * throttle   # engine force, N
    return np.array([(F - drag_force(v, theta, params)) / params.get("m", 1600.0)])


def pi_command(x, u, params):
    """The PI controller's throttle command kp (vref - v) + ki z (python-control's ``pi_output``), unclipped.

    Parameters
    ----------
    x : ndarray, shape (1,) or (1, B)
        Integrated error z, m.
    u : ndarray, shape (2,) or (2, B)
        Speed v and set speed vref, m/s.
    params : dict
        ``kp``, ``ki``.

    Returns
    -------
    float or ndarray
        Throttle command (1).
    """
    return params.get("kp", 0.5) * (u[1] - u[0]) + params.get("ki", 0.1) * x[0]


def pi_block(dt=DT):
    """python-control's PI controller with anti-windup (``pi_update``), its integrator stepped at ``dt``.

    ``z[k+1] = z[k] + dt ((vref - v) + kaw / ki (clip(u_a, 0, 1) - u_a))`` with ``u_a`` the command;
    ``ki`` must be > 0.

    Parameters
    ----------
    dt : float
        Period, s.

    Returns
    -------
    control.NonlinearIOSystem
        Discrete; inputs ``v``, ``vref``; output ``u`` (throttle); state ``z``; params kp, ki, kaw.
    """
    def update(t, x, u, params):
        u_a = pi_command(x, u, params)
        u_aw = params.get("kaw", 2.0) / params.get("ki", 0.1) * (np.clip(u_a, 0, 1) - u_a)
        return x + dt * ((u[1] - u[0]) + u_aw)

    def output(t, x, u, params):
        return np.array([pi_command(x, u, params)])

    return control.nlsys(update, output, inputs=["v", "vref"], outputs=["u"], states=["z"], dt=dt,
                         params=dict(PI_PARAMS), name="control")


def hill_slope(t, params):
    """Road slope (rad) at ``t``: 0 until ``t_hill``, a ramp to ``hill`` degrees over 1 s, then constant."""
    return params.get("hill", HILL) / 180.0 * np.pi * np.clip(t - params.get("t_hill", T_HILL), 0.0, 1.0)


def build_loop(dt=DT, substeps=2):
    """The closed cruise-control loop: driver and road sources, the PI controller, the sampled vehicle.

    Parameters
    ----------
    dt : float
        Period, s.
    substeps : int
        RK4 sub-steps of the vehicle per period.

    Returns
    -------
    control.InterconnectedSystem
        States ``vehicle_v`` ... in the loop's order (:func:`initial_states`); outputs ``v`` (m/s),
        ``u`` (throttle), ``theta`` (rad); params those of the vehicle, the controller (kp, ki, kaw) and
        the road (hill in degrees, t_hill in s).
    """
    vehicle = control.nlsys(vehicle_update, None, inputs=["u", "gear", "theta"], outputs=["v"], states=["v"],
                            params=dict(VEHICLE_PARAMS), name="vehicle")
    driver = control.nlsys(None, lambda t, x, u, p: np.array([p.get("vref", VREF), p.get("gear", GEAR)]),
                           inputs=0, outputs=["vref", "gear"], params={"vref": VREF, "gear": GEAR}, dt=dt,
                           name="driver")
    road = control.nlsys(None, lambda t, x, u, p: np.array([hill_slope(t, p)]), inputs=0, outputs=["theta"],
                         params={"hill": HILL, "t_hill": T_HILL}, dt=dt, name="road")
    blocks = [driver, road, pi_block(dt), mr.sampled(vehicle, dt, substeps=substeps)]
    return control.interconnect(blocks, inplist=[], outlist=["vehicle.v", "control.u", "road.theta"],
                                outputs=["v", "u", "theta"], name="cruise")


def equilibrium_throttle(m, theta=0.0, v=VREF, gear=GEAR):
    """The throttle holding speed ``v`` on slope ``theta``: Fd / (alpha T(alpha v)) (force balance).

    Parameters
    ----------
    m : float or ndarray
        Mass, kg.
    theta : float or ndarray
        Slope, rad.
    v : float
        Speed, m/s.
    gear : int

    Returns
    -------
    float or ndarray
        Throttle (1); above 1 the car cannot hold ``v``.
    """
    params = {**VEHICLE_PARAMS, "m": m}
    alpha = ALPHA[gear - 1]
    return drag_force(v, theta, params) / (alpha * motor_torque(alpha * v, params))


def grid_params(masses=MASSES, kps=KPS, kaws=KAWS):
    """The members of the mass x kp x kaw grid and their initial states (20 m/s, integrator at trim).

    Parameters
    ----------
    masses : array_like
        Vehicle masses, kg.
    kps : array_like
        Proportional gains, throttle per m/s.
    kaws : array_like
        Anti-windup gains, 1/s.

    Returns
    -------
    params : dict
        ``{"m": [...], "kp": [...], "kaw": [...]}``, one value per member (masses vary slowest, kaw
        fastest).
    X0 : ndarray, shape (2, B)
        Rows ``control_z`` (m) and ``vehicle_v`` (m/s), in :func:`build_loop`'s state order.
    """
    axes = (np.asarray(a, dtype=float) for a in (masses, kps, kaws))
    m, kp, kaw = (a.ravel() for a in np.meshgrid(*axes, indexing="ij"))
    z0 = equilibrium_throttle(m) / PI_PARAMS["ki"]
    return {"m": m.tolist(), "kp": kp.tolist(), "kaw": kaw.tolist()}, np.vstack([z0, np.full(m.size, VREF)])


def member(params, m):
    """Member ``m``'s own params dict (for ``control.input_output_response``)."""
    return {k: v[m] for k, v in params.items()}


def max_relative_difference(loop, res, X0, params, members, t=T):
    """The largest |batch - input_output_response| / max |value| over ``members`` and every output."""
    worst = 0.0
    for m in members:
        ref = control.input_output_response(loop, t, 0, X0[:, m], params=member(params, m))
        for i, name in enumerate(("v", "u", "theta")):
            b = res.signals[name][0, m]
            worst = max(worst, float(np.max(np.abs(b - ref.outputs[i])) / max(np.max(np.abs(ref.outputs[i])), 1e-300)))
    return worst


def _index(params, m, kp, kaw):
    """The member with mass ``m``, gain ``kp`` and anti-windup gain ``kaw`` (the nearest)."""
    return int(np.argmin(sum(np.abs(np.asarray(params[k]) - v) / s for k, v, s in
                             (("m", m, 100.0), ("kp", kp, 0.1), ("kaw", kaw, 1.0)))))


def figure(res, masses=MASSES, kps=KPS, kaws=KAWS):
    """Speed and throttle at 1600 kg for the gains, with the largest kaw and without anti-windup; the speed
    drop against mass and kp; the block diagram.

    Parameters
    ----------
    res : BatchResult
        :func:`mrcontrol.batch_response` of :func:`build_loop` over :func:`grid_params` of the same grid.
    masses, kps, kaws : array_like
        The grid's masses (kg), gains and anti-windup gains (1/s).

    Returns
    -------
    matplotlib.figure.Figure
    """
    params, kaw = grid_params(masses, kps, kaws)[0], float(np.max(kaws))
    v, u, t = res.signals["v"][0], res.signals["u"][0], res.time
    fig = plt.figure(figsize=(13, 8.5), layout="constrained")
    grid = fig.add_gridspec(2, 2)
    ax_v, ax_u, ax_d = fig.add_subplot(grid[0, 0]), fig.add_subplot(grid[1, 0]), fig.add_subplot(grid[0, 1])
    colors = plt.cm.viridis(np.linspace(0, 0.9, len(kps)))
    for kp, c in zip(kps, colors):
        k = _index(params, 1600.0, kp, kaw)
        ax_v.plot(t, v[k], color=c, lw=1.2, label=f"kp = {kp:.3g}")
        ax_u.plot(t, u[k], color=c, lw=1.2, label=f"kp = {kp:.3g}")
    if 0 in kaws:
        k = _index(params, 1600.0, 0.5, 0.0)
        kp = params["kp"][k]
        ax_v.plot(t, v[k], color="C3", lw=1.2, ls="--", label=f"kp = {kp:.3g}, no anti-windup")
        ax_u.plot(t, u[k], color="C3", lw=1.2, ls="--", label=f"kp = {kp:.3g}, no anti-windup")
    ax_v.axhline(VREF, color="k", lw=0.8, ls=":")
    ax_v.set(xlabel="time t (s)", ylabel="speed v (m/s)",
             title=f"speed, m = {params['m'][_index(params, 1600.0, 0.5, kaw)]:.4g} kg, kaw = {kaw:.3g} 1/s, "
                   f"{HILL:.3g}° hill from t = {T_HILL:.3g} s")
    ax_v.legend(fontsize=8, loc="lower right")
    ax_u.axhline(1.0, color="k", lw=0.8, ls=":")
    ax_u.set(xlabel="time t (s)", ylabel="throttle command u (1; applied: clipped to [0, 1])",
             title="throttle command")
    ax_u.legend(fontsize=8, loc="lower right")
    drop = np.array([[VREF - v[_index(params, m, kp, kaw)].min() for kp in kps] for m in masses])
    mesh = ax_d.pcolormesh(np.arange(len(kps)), masses, drop, shading="nearest", cmap="magma")
    ax_d.set_xticks(np.arange(len(kps)), [f"{k:.3g}" for k in kps])
    fig.colorbar(mesh, ax=ax_d, label="largest speed drop vref - min v (m/s)")
    ax_d.set(xlabel="proportional gain kp (throttle per m/s)", ylabel="vehicle mass m (kg)",
             title=f"speed drop on the hill, kaw = {kaw:.3g} 1/s ({v.shape[0]} members in all)")
    for ax in (ax_v, ax_u):
        ax.grid(True, alpha=0.3)
    mr.draw_diagram(build_loop(), ax=fig.add_subplot(grid[1, 1]))
    fig.suptitle("python-control's cruise control (cruise-control.py; Feedback Systems Fig. 4.3, Ex. 11.5-11.6): "
                 f"PI with anti-windup, vehicle sampled at {DT:g} s")
    return fig


def main(argv=None):
    """Run the grid batched, check members against input_output_response, print numbers, plot to ``--out``."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="cruise_control.png", help="PNG to write (default: %(default)s)")
    args = parser.parse_args(argv)

    loop = build_loop()
    params, X0 = grid_params()
    t0 = time.perf_counter()
    res = mr.batch_response(loop, T, X0, params=params)
    wall = time.perf_counter() - t0
    B = X0.shape[1]
    checked = [0, B // 2, B - 1]
    diff = max_relative_difference(loop, res, X0, params, checked)
    m = np.array(params["m"])
    v, u = res.signals["v"][0], res.signals["u"][0]
    print(f"cruise control: {B} members (masses {MASSES[0]:.4g} ... {MASSES[-1]:.4g} kg x kp {KPS[0]:.4g} ... "
          f"{KPS[-1]:.4g} x kaw {', '.join(f'{k:.3g}' for k in KAWS)} 1/s), {len(T)} steps of {DT:g} s: "
          f"batch_response {wall:.4g} s; member by member: {', '.join(res.member_by_member) or 'none'}")
    print(f"max relative difference batch vs input_output_response (members {checked}): {diff:.4g}")
    trim = equilibrium_throttle(m, np.radians(HILL))
    aw = np.array(params["kaw"]) > 0
    print(f"with anti-windup (kaw > 0), at t = {T[-1]:.4g} s: max |v - vref| = "
          f"{np.max(np.abs(v[aw, -1] - VREF)):.4g} m/s; max |u - u_trim| = {np.max(np.abs(u[aw, -1] - trim[aw])):.4g} "
          f"(trim throttle on the {HILL:.3g} degree hill from the force balance: {trim.min():.4g} ... "
          f"{trim.max():.4g})")
    drop = VREF - np.min(v[aw], axis=1)
    print(f"speed drop on the hill with anti-windup: {drop.min():.4g} ... {drop.max():.4g} m/s")
    for kaw in KAWS:
        k = _index(params, 1600.0, 0.5, kaw)
        after = v[k, T > T_HILL]
        print(f"  m = 1600 kg, kp = 0.5, kaw = {kaw:.3g} 1/s: speed drop {VREF - after.min():.4g} m/s, "
              f"overshoot {after.max() - VREF:.4g} m/s, largest throttle command {u[k].max():.4g}")
    show_or_save(figure(res), args.out)


if __name__ == "__main__":
    main()
