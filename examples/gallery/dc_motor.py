"""python-control's servomechanism (a motor-driven arm) under a discrete PID, sampled exactly, batched over a
grid of torque limits and starting positions.

It follows python-control's servomechanism example, documented in python-control's user guide
(``doc/nlsys.rst``, "a simple model of a spring loaded arm driven by a motor") and in the notebook
``examples/cds110-L9_servomech-pid.ipynb`` ("PID control of a servomechanism", Murray, CDS 110; see
Åström & Murray, *Feedback Systems*, 2nd ed., Section 11.3 and Fig. 11.11): the arm
``J theta'' = -b theta' - k r sin(theta) + tau`` (J = 100, b = 10, k = 1, r = 1; the head at y = l theta,
l = 2; time in ms, distance in cm, the notebook's made-up constants) driven through the notebook's
actuator ``tau = alpha / (s + alpha) sat(u)`` (alpha = 10 1/ms, |u| <= umax = 5), under the notebook's
loop-shaping PID (kp = 150, Ti = 5 ms, Td = 1 ms, the derivative filtered by a s / (s + a), a = 10 / Td).

Here the plant is its linearisation about theta = 0 (sin theta ~ theta) with the actuator lag, one
continuous ``control.ss`` of three states, sampled exactly by ``mrcontrol.sampled(plant, DT)`` (zero-order
hold, ``control.c2d``) at DT = 0.02 ms; the PID is ``control.ss(control.c2d(C, DT, "tustin"))``; the error
is a ``control.summing_junction``; the actuator's saturation is a static ``control.nlsys`` with the
parameter ``umax``; the reference (a step of 0.1309 cm = theta_e / 2 at t = 1 ms, the notebook's step)
is a source ``control.nlsys``. The loop is wired by signal name with ``control.interconnect``.

What it shows: ``mrcontrol.batch_response`` runs a grid of torque limits umax (2 ... 20, and no limit)
and starting head positions (the arm at rest at y0 = -0.3 ... 0 cm, below the reference) in one call, every member equal
to ``control.input_output_response`` with its ``params`` (the largest relative difference is printed).
Without a limit the loop is linear and the run equals the discrete closed loop
``control.feedback(C_d P_d)`` stepped by ``control.forced_response`` (printed); with a tight limit the
PID, which has no anti-windup, winds up and overshoots the more the farther it has to go (the notebook's
"clipped" case); every member settles on the reference (integral action; the printed largest final
error).

Run:  python examples/gallery/dc_motor.py [--out dc_motor.png]
"""

import argparse
import time

import control
import matplotlib.pyplot as plt
import numpy as np

import mrcontrol as mr
from mrcontrol.plotting import show_or_save

#: Controller period, ms.
DT = 0.02
#: Sample times, ms: 60 ms.
T = np.arange(3001) * DT
#: The notebook's servomechanism parameters (J, b, k, r, l) and actuator bandwidth alpha (1/ms).
SERVO = {"J": 100.0, "b": 10.0, "k": 1.0, "r": 1.0, "l": 2.0, "alpha": 10.0}
#: The notebook's loop-shaping PID: kp, Ti (ms), Td (ms); derivative filter a = 10 / Td (1/ms).
KP, TI, TD = 150.0, 5.0, 1.0
#: Reference step (cm; the notebook's theta_e / 2 with theta_e = 15 degrees) and its time (ms).
STEP, T_STEP = np.radians(15.0) / 2, 1.0
#: The default grid: torque limits umax and starting head positions y0 (cm).
UMAXES = np.array([2.0, 5.0, 10.0, 20.0, np.inf])
Y0S = np.array([-0.3, -0.2, -0.1, 0.0])


def plant_ss(servo=SERVO):
    """The arm linearised about theta = 0, behind the actuator lag: a continuous ``control.ss``.

    Parameters
    ----------
    servo : dict
        J, b, k, r, l, alpha (the notebook's units: ms, cm).

    Returns
    -------
    control.StateSpace
        Continuous; input ``tau_c`` (the saturated command), output ``y`` (head position, cm);
        states ``tau`` (actuator torque), ``theta`` (rad), ``thdot`` (rad/ms).
    """
    J, b, k, r, ell, alpha = (servo[n] for n in ("J", "b", "k", "r", "l", "alpha"))
    A = [[-alpha, 0.0, 0.0], [0.0, 0.0, 1.0], [1.0 / J, -k * r / J, -b / J]]
    return control.ss(A, [[alpha], [0.0], [0.0]], [[0.0, ell, 0.0]], [[0.0]], inputs="tau_c", outputs="y",
                      states=["tau", "theta", "thdot"], name="plant")


def pid_ss(kp=KP, ti=TI, td=TD):
    """The notebook's PID with a filtered derivative, ``kp + ki / s + kd a s / (s + a)``, ki = kp / Ti,
    kd = kp Td, a = 10 / Td, in parallel form (an integrator state ``z`` and a filter state ``xi``:
    ``kd a s / (s + a) = kd a - kd a^2 / (s + a)``), which keeps the two states apart (the realisation
    ``control.ss`` makes of the transfer function subtracts two large states).

    Returns
    -------
    control.StateSpace
        Continuous, input ``e`` (cm), output ``u``, states ``z``, ``xi``.
    """
    a, ki, kd = 10.0 / td, kp / ti, kp * td
    return control.ss([[0.0, 0.0], [0.0, -a]], [[1.0], [1.0]], [[ki, -kd * a * a]], [[kp + kd * a]],
                      inputs="e", outputs="u", states=["z", "xi"], name="pid")


def build_loop(dt=DT):
    """The closed loop: reference source, summing junction, discrete PID, saturation, sampled plant.

    Parameters
    ----------
    dt : float
        Period, ms.

    Returns
    -------
    control.InterconnectedSystem
        Outputs ``y`` (cm), ``r`` (cm), ``u`` (command), ``tau_c`` (saturated command); params
        ``umax`` (saturation) and ``step``, ``t_step`` (reference).
    """
    ref = control.nlsys(None, lambda t, x, u, p: np.array([p["step"] * (t >= p["t_step"])]), inputs=0,
                        outputs=["r"], params={"step": STEP, "t_step": T_STEP}, dt=dt, name="ref")
    err = control.summing_junction(inputs=["r", "-y"], output="e", name="err")
    pid = control.ss(control.c2d(pid_ss(), dt, "tustin"), name="pid")
    sat = control.nlsys(None, lambda t, x, u, p: np.clip(u, -p["umax"], p["umax"]), inputs=["u"],
                        outputs=["tau_c"], params={"umax": 5.0}, dt=dt, name="sat")
    plant = mr.sampled(plant_ss(), dt)
    return control.interconnect([ref, err, pid, sat, plant], inplist=[],
                                outlist=["plant.y", "ref.r", "pid.u", "sat.tau_c"],
                                outputs=["y", "r", "u", "tau_c"], name="servo")


def grid_params(umaxes=UMAXES, y0s=Y0S, loop=None):
    """The members of the umax x y0 grid and their initial states (the arm at rest at y0, PID at 0).

    Parameters
    ----------
    umaxes : array_like
        Torque limits.
    y0s : array_like
        Starting head positions, cm.
    loop : control.InterconnectedSystem, optional
        :func:`build_loop`'s loop (for its state order; default: built).

    Returns
    -------
    params : dict
        ``{"umax": [...]}``, one value per member (umax varies slowest).
    X0 : ndarray, shape (loop.nstates, B)
    """
    loop = build_loop() if loop is None else loop
    umax, y0 = (a.ravel() for a in np.meshgrid(np.asarray(umaxes, float), np.asarray(y0s, float), indexing="ij"))
    X0 = np.zeros((loop.nstates, umax.size))
    X0[loop.state_labels.index("plant_theta")] = y0 / SERVO["l"]
    return {"umax": umax.tolist()}, X0


def linear_closed_loop_step(dt=DT, t=T):
    """The unsaturated loop's response from rest by python-control alone: ``control.feedback(C_d P_d)`` of
    ``control.c2d`` of the plant and the PID, stepped by ``control.forced_response``.

    Returns
    -------
    ndarray, shape (len(t),)
        Head position y, cm.
    """
    loop_tf = control.c2d(pid_ss(), dt, "tustin") * control.c2d(plant_ss(), dt, "zoh")
    r = STEP * (t >= T_STEP)
    return control.forced_response(control.feedback(loop_tf), t, r).outputs


def max_relative_difference(loop, res, X0, params, members, t=T):
    """The largest |batch - input_output_response| / scale over ``members`` and every output.

    The scale is the signal's max |value| in that member's run; for ``tau_c = sat(u)`` it is that of
    ``u``: a rounding in ``u`` (amplified by the PID's direct gain kp + kd a = 1650) passes to ``tau_c``
    as it is, however small the limit.
    """
    worst = 0.0
    for m in members:
        ref = control.input_output_response(loop, t, 0, X0[:, m], params={k: v[m] for k, v in params.items()})
        scales = np.max(np.abs(ref.outputs), axis=1)
        scales[3] = scales[2]
        for i, name in enumerate(("y", "r", "u", "tau_c")):
            worst = max(worst, float(np.max(np.abs(res.signals[name][0, m] - ref.outputs[i])) / scales[i]))
    return worst


def figure(res, umaxes=UMAXES, y0s=Y0S):
    """Head position and actuator command of the grid's members, the overshoot map, the block diagram.

    Parameters
    ----------
    res : BatchResult
        :func:`mrcontrol.batch_response` of :func:`build_loop` over :func:`grid_params`.
    umaxes, y0s : array_like
        The grid.

    Returns
    -------
    matplotlib.figure.Figure
    """
    umaxes, y0s = np.asarray(umaxes), np.asarray(y0s)
    y, tau, t = res.signals["y"][0], res.signals["tau_c"][0], res.time
    fig = plt.figure(figsize=(16, 8), layout="constrained")
    grid = fig.add_gridspec(2, 3, height_ratios=(3, 2))
    ax_y, ax_u, ax_o = (fig.add_subplot(grid[0, i]) for i in range(3))
    j0 = int(np.argmin(np.abs(y0s)))
    colors = plt.cm.viridis(np.linspace(0, 0.9, len(umaxes)))
    for i, c in enumerate(colors):
        k = i * len(y0s) + j0
        label = "no limit" if np.isinf(umaxes[i]) else f"umax = {umaxes[i]:.3g}"
        ax_y.plot(t, y[k], color=c, lw=1.2, label=label)
        ax_u.plot(t, tau[k], color=c, lw=1.2, label=label)
    ax_y.plot(t, res.signals["r"][0, 0], "k:", lw=1, label="reference r")
    ax_y.set(xlabel="time t (ms)", ylabel="head position y (cm)",
             title=f"step from y0 = {y0s[j0]:.3g} cm (first 30 of {t[-1]:.3g} ms)")
    ax_y.legend(fontsize=8, loc="lower right")
    ax_u.set(xlabel="time t (ms)", ylabel="saturated command sat(u) (torque units)",
             title="actuator command (no limit: peaks beyond the axis)", ylim=(-25, 25))
    ax_u.legend(fontsize=8, loc="upper right")
    over = 100 * (np.max(y, axis=1) - STEP) / (STEP - res.signals["y"][0, :, 0])
    mesh = ax_o.pcolormesh(np.arange(len(y0s)), np.arange(len(umaxes)), over.reshape(len(umaxes), len(y0s)),
                           shading="nearest", cmap="magma")
    ax_o.set_xticks(np.arange(len(y0s)), [f"{v:.3g}" for v in y0s])
    ax_o.set_yticks(np.arange(len(umaxes)), ["none" if np.isinf(v) else f"{v:.3g}" for v in umaxes])
    fig.colorbar(mesh, ax=ax_o, label="overshoot (% of the distance r - y0)")
    ax_o.set(xlabel="starting head position y0 (cm)", ylabel="torque limit umax",
             title=f"overshoot, {y.shape[0]} members")
    for ax in (ax_y, ax_u):
        ax.grid(True, alpha=0.3)
        ax.set_xlim(0, 30)
    mr.draw_diagram(build_loop(), ax=fig.add_subplot(grid[1, :]))
    fig.suptitle("python-control's servomechanism (doc/nlsys.rst, cds110-L9_servomech-pid.ipynb): "
                 f"discrete PID, plant sampled exactly (ZOH) at {DT:g} ms")
    return fig


def main(argv=None):
    """Run the grid batched, check it against python-control, print numbers, plot to ``--out``."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="dc_motor.png", help="PNG to write (default: %(default)s)")
    args = parser.parse_args(argv)

    loop = build_loop()
    params, X0 = grid_params(loop=loop)
    t0 = time.perf_counter()
    res = mr.batch_response(loop, T, X0, params=params)
    wall = time.perf_counter() - t0
    B = X0.shape[1]
    checked = [0, B - 1]                          # the tightest limit farthest away, and no limit at y0 = 0
    diff = max_relative_difference(loop, res, X0, params, checked)
    y = res.signals["y"][0]
    k_lin = int(np.flatnonzero(np.isinf(params["umax"]) & (X0[loop.state_labels.index("plant_theta")] == 0))[0])
    lin = linear_closed_loop_step()
    print(f"servomechanism: {B} members (umax {', '.join(f'{u:.3g}' for u in UMAXES)} x y0 {Y0S[0]:.3g} ... "
          f"{Y0S[-1]:.3g} cm), {len(T)} steps of {DT:g} ms: batch_response {wall:.4g} s; "
          f"member by member: {', '.join(res.member_by_member) or 'none'}")
    print(f"max relative difference batch vs input_output_response (members {checked}): {diff:.4g}")
    print(f"no limit, y0 = 0: max |y - y_linear| against control.feedback + forced_response: "
          f"{np.max(np.abs(y[k_lin] - lin)) / np.max(np.abs(lin)):.4g} (relative)")
    print(f"final error: max |y(t = {T[-1]:.4g} ms) - r| = {np.max(np.abs(y[:, -1] - STEP)):.4g} cm "
          f"(step {STEP:.4g} cm)")
    for i, umax in enumerate(UMAXES):
        k = i * len(Y0S) + int(np.argmin(np.abs(Y0S)))
        print(f"  umax = {umax:.4g}, y0 = 0: overshoot {100 * (y[k].max() - STEP) / STEP:.4g} %")
    show_or_save(figure(res), args.out)


if __name__ == "__main__":
    main()
