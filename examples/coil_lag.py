"""A gradient-coil lag of one's own inserted into the Fig. 3-1 loop, run on the Fig. 3-5b scenario.

The thesis's actuator applies the commanded gradient u* at once. A real coil driver follows it with a
first-order lag ``tau du_c/dt = u* - u_c`` (tau = 5 ms here, the parameter ``coil.tau``). This script
writes that lag as a block of its own (a :class:`mrcontrol.Kernel` wrapped by :func:`mrcontrol.io_block`),
inserts it on the wire ``sat.u_sat -> plant.u`` with :func:`mrcontrol.insert_block`, and runs the loop
of Fig. 3-5b (``mrcontrol.Scenario()``, Gbar = 0.001, K_tsm = 120) three ways:

1. ``mrcontrol.simulate`` without the lag;
2. ``control.input_output_response`` of the lagged loop (tau = 5 ms);
3. ``mrcontrol.batch_response`` of the lagged loop for 100 values of tau from 1 ms to 10 ms.

It prints the Fig. 3-5b transient peak |e| without and with the lag, the peak against tau, and the
largest difference between runs 2 and 3 for tau = 5 ms, and plots the error (mm), the gradient
(mT/m) and the peak against tau.

The lag is discretised exactly: the command u* is held over each controller period L (the loop is a
sampled-data loop), so ``u_c[k+1] = a u_c[k] + (1 - a) u*[k]`` with ``a = exp(-L / tau)``. The block's
output is its state u_c[k] (no direct feedthrough), so even a vanishing tau leaves one period of delay.

What it shows: the time-delay controller is sensitive to actuator dynamics it does not model. With the
lag the Fig. 3-5b loop no longer settles: it keeps oscillating (period about 40 ms) with an amplitude
that grows with tau and passes the 0.7 mm wall room even for tau = 1 ms.

Run:  python examples/coil_lag.py [--out coil_lag.png]
"""

import argparse
from numbers import Real

import control
import matplotlib.pyplot as plt
import numpy as np

import mrcontrol as mr
from mrcontrol.plotting import show_or_save
from mrcontrol.single_run import scenario_metrics

#: Default coil time constant, s.
TAU = 0.005
#: The sweep: 100 time constants from 1 ms to 10 ms, s (index 44 is 5 ms, made exact below).
TAUS = np.linspace(0.001, 0.010, 100)
TAUS[np.argmin(np.abs(TAUS - TAU))] = TAU


def coil_lag_factor(tau, dt):
    """The zero-order-hold discretisation factor ``a = exp(-L / tau)`` of the lag.

    Parameters
    ----------
    tau : float or array_like, shape batch
        Coil time constant, s (> 0).
    dt : float
        Controller period L, s.

    Returns
    -------
    float or ndarray
        a, dimensionless, in [0, 1).

    Examples
    --------
    >>> round(float(coil_lag_factor(0.005, 0.002)), 6)
    0.67032
    """
    return np.exp(-dt / np.asarray(tau, dtype=float))


@mr.jitable                  # the compiled engine may call it from the kernel (docs/compiled-engine.md)
def coil_lag_step(u_c, u, a):
    """One period of the lag: ``u_c[k+1] = a u_c[k] + (1 - a) u*[k]``.

    Parameters
    ----------
    u_c : ndarray, shape (n_axes, B)
        Coil gradient at sample k, T/m.
    u : ndarray, shape (n_axes, B)
        Command u* held over the period, T/m.
    a : float or ndarray, shape (B,)
        :func:`coil_lag_factor`, one per member (broadcast along the trailing batch axis).

    Returns
    -------
    ndarray, shape (n_axes, B)
        The coil gradient at sample k + 1, T/m.
    """
    return a * u_c + (1.0 - a) * u


def check_tau(tau):
    """``coil.tau`` as a float, or :class:`mrcontrol.ParameterError` naming it, its value and the range.

    Parameters
    ----------
    tau : float
        Coil time constant, s.

    Raises
    ------
    ParameterError
        If tau is not a finite real number > 0.
    """
    if isinstance(tau, bool) or not isinstance(tau, Real) or not np.isfinite(tau) or not tau > 0:
        raise mr.ParameterError(f"coil.tau = {tau!r}: must be a finite real number > 0 (s)")
    return float(tau)


def coil_lag_kernel(n_axes, dt, tau=TAU):
    """The :class:`mrcontrol.Kernel` of the coil lag; its parameter is ``coil.tau``.

    Parameters
    ----------
    n_axes : int
        Number of modelled axes.
    dt : float
        Controller period L, s.
    tau : float
        Coil time constant, s (> 0): the parameter's default.

    Returns
    -------
    Kernel
        Inputs ``u[i]`` (the command u*, T/m), outputs and states ``u_c[i]`` (the coil's gradient, T/m),
        no direct feedthrough; ``p`` is the factor a of :func:`coil_lag_factor`.
    """
    check_tau(tau)

    def prepare(values):
        return float(coil_lag_factor(check_tau(values["coil.tau"]), dt))

    def output(t, x, u, p):
        return x                                   # the coil's gradient at sample k

    def update(t, x, u, p):
        return coil_lag_step(x, u, p)

    labels = tuple(mr.vector_labels("u_c", n_axes))
    return mr.Kernel(inputs=tuple(mr.vector_labels("u", n_axes)), outputs=labels, states=labels,
                     output=output, update=update, direct=(), params={"coil.tau": tau}, prepare=prepare)


def coil_lag_block(n_axes, dt, tau=TAU, *, name="coil"):
    """First-order gradient-coil lag ``tau du_c/dt = u* - u_c``, sampled exactly at the period L.

    Parameters
    ----------
    n_axes : int
        Number of modelled axes.
    dt : float
        Controller period L, s.
    tau : float
        Coil time constant, s (> 0), the default of the parameter ``coil.tau``.
    name : str
        System name.

    Returns
    -------
    control.NonlinearIOSystem
        Discrete-time (``dt = L``); inputs ``u[i]``, outputs ``u_c[i]``, T/m.
    """
    return mr.io_block(coil_lag_kernel(n_axes, dt, tau), name=name, dt=dt)


def lagged_loop(sc, tau=TAU):
    """The scenario's Fig. 3-1 loop with the coil lag on ``sat.u_sat -> plant.u``, and its initial state.

    The coil starts at 0 T/m. The loop's own initial state has the controller's previous commands at 0
    and its first command u*[0] is 0 (the bead first sinks under its weight), so a coil at 0 is at
    rest with that command: at t = 0 the lagged and unlagged loops are in the same state, and any
    difference between them is the lag's. Starting it at the hover command would instead hand the
    lagged loop a trim force the unlagged one does not have at t = 0.

    Parameters
    ----------
    sc : Scenario
    tau : float
        Coil time constant, s.

    Returns
    -------
    loop : control.InterconnectedSystem
    x0 : ndarray, shape (loop.nstates,)
    """
    n, L = sc.n_axes, sc.simulation.sample_time
    loop = mr.insert_block(mr.build_loop(sc), coil_lag_block(n, L, tau), "sat.u_sat", "plant.u")
    return loop, mr.initial_state(sc, loop, extra={"coil": np.zeros(n)})


def run_metrics(sc, t, p_d, p, u_sat):
    """mrcontrol's Fig. 3-5b metrics of one run or a batch (:func:`mrcontrol.single_run.scenario_metrics`).

    Parameters
    ----------
    sc : Scenario
    t : ndarray, shape (n_t,)
        Sample times, s.
    p_d, p, u_sat : ndarray, shape (n_axes, n_t) or (n_axes, B, n_t)
        Desired and true positions (m) and the saturated command (T/m).

    Returns
    -------
    dict
        As :func:`mrcontrol.compute_metrics`: errors in mm (``transient_peak_mm``, ``hold_min_mm``, …),
        floats for one run, arrays of shape (B,) for a batch.
    """
    scs = sc if np.ndim(p) == 2 else [sc] * np.shape(p)[1]
    return scenario_metrics(scs, t, p_d, p, u_sat)


def response_metrics(sc, resp):
    """:func:`run_metrics` of a ``control.TimeResponseData`` of the loop (outputs ``p``, ``p_d``, ``u_sat``).

    Parameters
    ----------
    sc : Scenario
    resp : control.TimeResponseData

    Returns
    -------
    dict
        Metric name → float (errors in mm).
    """
    return run_metrics(sc, resp.time, *(mr.signal(resp, k) for k in ("p_d", "p", "u_sat")))


def run(sc, taus=TAUS):
    """The three runs: no lag, the lag through python-control, the lag swept over ``taus`` batched.

    Parameters
    ----------
    sc : Scenario
        The scenario (the default is Fig. 3-5b's).
    taus : array_like
        The batched members' coil time constants, s.

    Returns
    -------
    dict
        ``ref`` (SimulationResult), ``resp`` (TimeResponseData, tau = 5 ms), ``batch`` (BatchResult).
    """
    loop, x0 = lagged_loop(sc)
    t = sc.simulation.times
    return {"ref": mr.simulate(sc), "resp": control.input_output_response(loop, t, 0, x0),
            "batch": mr.batch_response(loop, t, x0, params={"coil.tau": list(taus)})}


def plot(runs, peaks, peak_ref, taus=TAUS):
    """Error (mm) and gradient (mT/m) without and with the 5 ms lag, and the transient peak (mm) against tau.

    Parameters
    ----------
    runs : dict
        What :func:`run` returns.
    peaks : ndarray, shape (len(taus),)
        Transient peak |e| of each batched member, mm.
    peak_ref : float
        Transient peak |e| without the lag, mm.
    taus : ndarray
        The members' tau, s.

    Returns
    -------
    matplotlib.figure.Figure
    """
    ref, resp = runs["ref"].response, runs["resp"]
    fig, (ax_e, ax_u, ax_p) = plt.subplots(1, 3, figsize=(15, 4), layout="constrained")
    for r, lab, c in ((resp, f"coil lag τ = {TAU * 1e3:g} ms", "C1"), (ref, "no lag", "C0")):  # no lag on top
        ax_e.plot(r.time, mr.signal(r, "e")[0] * 1e3, color=c, lw=0.8, label=lab)
        ax_u.plot(r.time, mr.signal(r, "u_sat")[0] * 1e3, color=c, lw=0.8, label=lab)
    ax_e.set(xlabel="time (s)", ylabel="position error e = p_d - p (mm)", title="position error")
    ax_u.set(xlabel="time (s)", ylabel="field gradient u* (mT/m)", title="magnetic field gradient (command)")
    ax_p.plot(taus * 1e3, peaks, lw=1.2, label="with the lag (batched)")
    ax_p.axhline(peak_ref, color="k", ls=":", label="no lag")
    ax_p.set(xlabel="coil time constant τ (ms)", ylabel="transient peak |e| (mm)", title="peak against τ")
    for ax in (ax_e, ax_u, ax_p):
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle("Fig. 3-1 with a first-order coil lag on sat → plant; Fig. 3-5b scenario (Ḡ = 0.001, K_tsm = 120)")
    return fig


def main(argv=None):
    """Run the three cases, print the peaks and the agreement, and plot them to ``--out``."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="coil_lag.png", help="PNG to write (default: %(default)s)")
    args = parser.parse_args(argv)

    sc = mr.Scenario()                                          # the Fig. 3-5b run
    runs = run(sc)
    ref, resp, batch = runs["ref"], runs["resp"], runs["batch"]
    s = batch.signals
    m_ref, m_lag = response_metrics(sc, ref.response), response_metrics(sc, resp)
    peak_ref, peak_lag = m_ref["transient_peak_mm"], m_lag["transient_peak_mm"]
    peaks = run_metrics(sc, batch.time, s["p_d"], s["p"], s["u_sat"])["transient_peak_mm"]
    i5 = int(np.flatnonzero(TAUS == TAU)[0])
    diff = np.max(np.abs(mr.signal(resp, "p") - s["p"][:, i5]))
    print(f"Fig. 3-5b transient peak |e| without the lag: {peak_ref:#.4g} mm")
    print(f"Fig. 3-5b transient peak |e| with the coil lag (tau = {TAU * 1e3:g} ms): {peak_lag:#.4g} mm "
          f"({peak_lag - peak_ref:+#.4g} mm, {100 * (peak_lag / peak_ref - 1):+#.4g} %)")
    for label, m in (("without the lag", m_ref), ("with the lag", m_lag)):
        print(f"hold band {label}: {m['hold_min_mm']:#.4g} ... {m['hold_max_mm']:#.4g} mm, "
              f"wall contact {m['wall_contact']}")
    print(f"transient peak vs tau ({len(TAUS)} batched members, {TAUS[0] * 1e3:g} ... {TAUS[-1] * 1e3:g} ms):")
    for i in sorted({*range(0, len(TAUS), 11), i5, len(TAUS) - 1}):
        print(f"  tau = {TAUS[i] * 1e3:#.4g} ms: peak {peaks[i]:#.4g} mm")
    print(f"max |p_input_output_response - p_batch| at tau = {TAU * 1e3:g} ms = {diff:#.4g} m")
    fig = plot(runs, peaks, peak_ref)
    show_or_save(fig, args.out)


if __name__ == "__main__":
    main()
