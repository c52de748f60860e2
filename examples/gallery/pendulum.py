"""python-control's inverted pendulum under LQR state feedback, the nonlinear plant sampled by RK4, batched
over a grid of initial angles and torque limits.

It follows python-control's notebook ``examples/cds110-L2_invpend-dynamics.ipynb`` ("Nonlinear dynamics
(and control) of an inverted pendulum system", Murray, CDS 110; Åström & Murray, *Feedback Systems*,
2nd ed., Examples 3.3 and 5.4, Fig. 5.4 of ``examples/phase_plane_plots.py``): the pendulum
``theta'' = (m g l / Jt) sin(theta) - (b / Jt) theta' + (l / Jt) cos(theta) sat(u)``, Jt = J + m l^2,
with the notebook's m = 1, l = 1, b = 0.5, g = 1 (J = 0, so Jt = 1) and its torque limit |u| <= umax
(the notebook's ``invpend_update``; its model equation as the notebook writes it). Its state-feedback
section places the poles of the linearisation; here the gain is LQR, ``control.lqr`` on the
linearisation ``invpend.linearize([0, 0], [0])`` (Q = I, R = 1), as python-control's ``pvtol-lqr.py``
designs its gains.

The continuous pendulum (a ``control.nlsys``) is sampled by ``mrcontrol.sampled(invpend, DT,
substeps=5)`` (RK4 sub-steps, the torque held over each period) at DT = 0.05 s; the controller
``u = -K x`` is a static ``control.ss`` gain; the loop is wired by signal name with
``control.interconnect``. It is closed: the reference is the upright, theta = 0.

What it shows: ``mrcontrol.batch_response`` runs a grid of initial angles (the pendulum at rest, 0.1 ...
1.5 rad from the upright) and torque limits umax (0.25 ... 2) in one call, every member equal to
``control.input_output_response`` with its ``params`` (the largest relative difference is printed). A
member comes back to the upright exactly when full torque can hold the pendulum at its initial angle,
theta0 < arctan(umax l / (m g l)) = arctan(umax) (statics: the torque's moment against gravity's); from
farther it falls, and hangs where full torque balances gravity, theta = pi + arctan(umax) (both
printed against the runs). Near the upright the run is the discrete linear closed loop ``Ad - Bd K``
(``control.c2d``), printed against it.

Run:  python examples/gallery/pendulum.py [--out pendulum.png]
"""

import argparse
import time

import control
import matplotlib.pyplot as plt
import numpy as np

import mrcontrol as mr
from mrcontrol.plotting import show_or_save

#: Controller period, s.
DT = 0.05
#: Sample times, s: 30 s.
T = np.arange(601) * DT
#: The notebook's pendulum parameters (kg, m, N m s, m/s²; J in kg m²) and torque limit (N m).
INVPEND = {"m": 1.0, "l": 1.0, "b": 0.5, "g": 1.0, "J": 0.0, "umax": 1.0}
#: The default grid: initial angles (rad) and torque limits (N m).
THETA0S = np.round(np.linspace(0.1, 1.5, 15), 12)
UMAXES = np.array([0.25, 0.5, 0.75, 1.0, 1.5, 2.0])
#: |theta| (rad) at the end that counts as back at the upright.
UPRIGHT = 1e-3


def invpend_update(t, x, u, params):
    """The pendulum's dynamics: d/dt (theta, theta') with the torque saturated at ``umax``.

    Parameters
    ----------
    t : float
        Time, s.
    x : ndarray, shape (2,) or (2, B)
        theta (rad, 0 upright), theta' (rad/s).
    u : ndarray, shape (1,) or (1, B)
        Torque command, N m.
    params : dict
        m, l, b, g, J, umax.

    Returns
    -------
    ndarray, shape (2,) or (2, B)
    """
    m, ell, b, g, J = (params[k] for k in ("m", "l", "b", "g", "J"))
    Jt = J + m * ell ** 2
    usat = np.clip(u[0], -params["umax"], params["umax"])
    return np.array([x[1], m * g * ell / Jt * np.sin(x[0]) - b / Jt * x[1] + ell / Jt * np.cos(x[0]) * usat])


def invpend():
    """The continuous pendulum as a ``control.nlsys``: input ``tau``, outputs and states theta, thdot."""
    return control.nlsys(invpend_update, None, inputs=["tau"], outputs=["theta", "thdot"],
                         states=["theta", "thdot"], params=dict(INVPEND), name="invpend")


def lqr_gain(Q=np.eye(2), R=np.eye(1)):
    """The LQR gain K (N m per rad, per rad/s) of the linearisation about the upright, ``control.lqr``."""
    K, _, _ = control.lqr(invpend().linearize([0, 0], [0]), Q, R)
    return np.asarray(K)


def build_loop(dt=DT, substeps=5):
    """The closed loop: the sampled pendulum and the static LQR gain ``tau = -K (theta, thdot)``.

    Parameters
    ----------
    dt : float
        Period, s.
    substeps : int
        RK4 sub-steps per period.

    Returns
    -------
    control.InterconnectedSystem
        States ``invpend_theta``, ``invpend_thdot``; outputs ``theta`` (rad), ``thdot`` (rad/s),
        ``tau`` (N m, unsaturated); params the pendulum's (m, l, b, g, J, umax).
    """
    lqr = control.ss([], [], [], -lqr_gain(), inputs=["theta", "thdot"], outputs=["tau"], dt=dt, name="lqr")
    plant = mr.sampled(invpend(), dt, substeps=substeps)
    return control.interconnect([plant, lqr], inplist=[], outlist=["invpend.theta", "invpend.thdot", "lqr.tau"],
                                outputs=["theta", "thdot", "tau"], name="pendulum")


def grid_params(theta0s=THETA0S, umaxes=UMAXES):
    """The members of the theta0 x umax grid: params and initial states (at rest at theta0).

    Returns
    -------
    params : dict
        ``{"umax": [...]}``, one value per member (umax varies slowest).
    X0 : ndarray, shape (2, B)
        Rows theta (rad), thdot (rad/s).
    """
    umax, theta0 = (a.ravel() for a in np.meshgrid(np.asarray(umaxes, float), np.asarray(theta0s, float),
                                                    indexing="ij"))
    return {"umax": umax.tolist()}, np.vstack([theta0, np.zeros_like(theta0)])


def holding_angle(umax, params=INVPEND):
    """The largest angle (rad) at which torque ``umax`` holds the pendulum at rest:
    l cos(theta) umax = m g l sin(theta), so theta = arctan(umax / (m g))."""
    return np.arctan(np.asarray(umax) / (params["m"] * params["g"]))


def linear_response(x0, n, dt=DT):
    """``n`` samples of theta of the discrete linear closed loop ``x[k+1] = (Ad - Bd K) x[k]``
    (``control.c2d`` of the linearisation, zero-order hold), from ``x0``."""
    Pd = control.c2d(invpend().linearize([0, 0], [0]), dt)
    Acl = np.asarray(Pd.A) - np.asarray(Pd.B) @ lqr_gain()
    x, out = np.asarray(x0, dtype=float), []
    for _ in range(n):
        out.append(x[0])
        x = Acl @ x
    return np.array(out)


def max_relative_difference(loop, res, X0, params, members, t=T):
    """The largest |batch - input_output_response| / max |value| over ``members`` and every output."""
    worst = 0.0
    for m in members:
        ref = control.input_output_response(loop, t, 0, X0[:, m], params={k: v[m] for k, v in params.items()})
        for i, name in enumerate(("theta", "thdot", "tau")):
            scale = np.max(np.abs(ref.outputs[i]))
            worst = max(worst, float(np.max(np.abs(res.signals[name][0, m] - ref.outputs[i])) / scale))
    return worst


def figure(res, theta0s=THETA0S, umaxes=UMAXES):
    """Angle and torque of the members with umax = 1, the final angle map with the holding angle, the diagram.

    Parameters
    ----------
    res : BatchResult
        :func:`mrcontrol.batch_response` of :func:`build_loop` over :func:`grid_params`.
    theta0s, umaxes : array_like
        The grid (rad, N m).

    Returns
    -------
    matplotlib.figure.Figure
    """
    theta0s, umaxes = np.asarray(theta0s), np.asarray(umaxes)
    th, tau, t = res.signals["theta"][0], res.signals["tau"][0], res.time
    fig = plt.figure(figsize=(13, 8.5), layout="constrained")
    grid = fig.add_gridspec(2, 2)
    ax_th, ax_u, ax_f = fig.add_subplot(grid[0, 0]), fig.add_subplot(grid[1, 0]), fig.add_subplot(grid[0, 1])
    i_u = int(np.argmin(np.abs(umaxes - 1.0)))
    shown = range(0, len(theta0s), max(1, len(theta0s) // 7))
    colors = plt.cm.viridis(np.linspace(0, 0.9, len(shown)))
    for j, c in zip(shown, colors):
        k = i_u * len(theta0s) + j
        ax_th.plot(t, th[k], color=c, lw=1.2, label=f"θ0 = {theta0s[j]:.2f} rad")
        ax_u.plot(t, np.clip(tau[k], -umaxes[i_u], umaxes[i_u]), color=c, lw=1.2)
    ax_th.set(xlabel="time t (s)", ylabel="angle θ from the upright (rad)",
              title=f"angle, umax = {umaxes[i_u]:.3g} N m (holds up to θ = {holding_angle(umaxes[i_u]):.3f} rad)")
    ax_th.legend(fontsize=8, ncol=2, loc="center right")
    ax_u.set(xlabel="time t (s)", ylabel="applied torque sat(-K x) (N m)", title="torque")
    final = np.abs(th[:, -1]).reshape(len(umaxes), len(theta0s))
    mesh = ax_f.pcolormesh(theta0s, np.arange(len(umaxes)), final, shading="nearest", cmap="magma")
    ax_f.plot(holding_angle(umaxes), np.arange(len(umaxes)), "c^-")
    ax_f.set_yticks(np.arange(len(umaxes)), [f"{u:.3g}" for u in umaxes])
    fig.colorbar(mesh, ax=ax_f, label=f"|θ| at t = {t[-1]:.3g} s (rad)")
    ax_f.set(xlabel="initial angle θ0 (rad, at rest)", ylabel="torque limit umax (N m)",
             title=f"where each member ends, {th.shape[0]} members\n(cyan: holding angle arctan(umax / m g))")
    for ax in (ax_th, ax_u):
        ax.grid(True, alpha=0.3)
    mr.draw_diagram(build_loop(), ax=fig.add_subplot(grid[1, 1]))
    fig.suptitle("python-control's inverted pendulum (cds110-L2_invpend-dynamics.ipynb; FBS Ex. 3.3, 5.4): "
                 f"LQR state feedback, plant sampled by RK4 at {DT:g} s")
    return fig


def main(argv=None):
    """Run the grid batched, check it against python-control, print numbers, plot to ``--out``."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="pendulum.png", help="PNG to write (default: %(default)s)")
    args = parser.parse_args(argv)

    loop = build_loop()
    params, X0 = grid_params()
    t0 = time.perf_counter()
    res = mr.batch_response(loop, T, X0, params=params)
    wall = time.perf_counter() - t0
    B = X0.shape[1]
    checked = [0, B // 2, B - 1]
    diff = max_relative_difference(loop, res, X0, params, checked)
    th = res.signals["theta"][0]
    up = np.abs(th[:, -1]) < UPRIGHT
    holds = X0[0] < holding_angle(params["umax"])
    K = lqr_gain()
    print(f"inverted pendulum: {B} members (theta0 {THETA0S[0]:.4g} ... {THETA0S[-1]:.4g} rad x umax "
          f"{', '.join(f'{u:.3g}' for u in UMAXES)} N m), {len(T)} steps of {DT:g} s: batch_response {wall:.4g} s; "
          f"member by member: {', '.join(res.member_by_member) or 'none'}")
    print(f"LQR gain K = [{K[0, 0]:.4g}, {K[0, 1]:.4g}] (N m/rad, N m s/rad)")
    print(f"max relative difference batch vs input_output_response (members {checked}): {diff:.4g}")
    print(f"members back at the upright (|theta| < {UPRIGHT:g} rad at t = {T[-1]:.4g} s): {int(up.sum())} of {B}; "
          f"theta0 < arctan(umax / m g) for {int(holds.sum())}; the two sets agree: {bool(np.all(up == holds))}")
    print(f"  their largest |theta| at t = {T[-1]:.4g} s: {np.max(np.abs(th[up, -1])):.4g} rad")
    hang = np.pi + holding_angle(np.array(params["umax"]))
    if not up.all():
        print(f"  the others hang where full torque balances gravity, theta = pi + arctan(umax / m g): max |theta - "
              f"that| at t = {T[-1]:.4g} s = {np.max(np.abs(th[~up, -1] - hang[~up])):.4g} rad")
    k = int(np.argmin(np.abs(X0[0] - 0.1) + np.abs(np.array(params["umax"]) - 2.0)))
    lin = linear_response(X0[:, k], len(T))
    print(f"theta0 = {X0[0, k]:.4g} rad, umax = {params['umax'][k]:.4g} N m: max |theta - theta_linear| / theta0 = "
          f"{np.max(np.abs(th[k] - lin)) / X0[0, k]:.4g} (linear: Ad - Bd K, control.c2d)")
    show_or_save(figure(res), args.out)


if __name__ == "__main__":
    main()
