"""Noise paths: the closed loop with the sensor noise as an input, its linear transfers to the command
and the error, and the variance they predict (the H2 norm over the states the noise reaches and that
reach the output, so that no unused state, nor an estimator's covariance, puts a mode on the unit
circle into it).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import control
import numpy as np

from ...blocks.kalman import measurement_variance
from ...closed_loop import build_blocks
from .common import LINEARIZE_EPS, AnalysisError, loop_connections, tdc_only
from .operating_point import noise_off, operating_point

if TYPE_CHECKING:
    from ...scenario import Scenario

__all__ = ["noise_input_loop", "noise_path"]


def noise_input_loop(scenario: Scenario) -> tuple[control.InterconnectedSystem, np.ndarray]:
    """The closed loop with the sensor noise as an input ``n[i]`` (the noise block left out), and its
    hover operating point. Outputs ``u_sat[i]``, ``e[i]``, ``p[i]``. The TSM term is off, as in
    :func:`linearize_loop`.

    Parameters
    ----------
    scenario : Scenario
        A hover scenario; its sensor noise is switched off (the noise becomes the input).

    Returns
    -------
    sys : control.InterconnectedSystem
    xeq : ndarray
        The operating point with ``n = 0``.
    """
    sc = tdc_only(noise_off(scenario))
    _, xeq = operating_point(sc)
    blocks = build_blocks(sc)
    conns = [c for c in loop_connections(sc.filter.placement) if c[0] != "sensor.n"]
    n = sc.n_axes
    sys = control.interconnect(
        [b for name, b in blocks.items() if name != "noise"], connections=conns, inplist=["sensor.n"],
        inputs=[f"n[{i}]" for i in range(n)], outlist=["sat.u_sat", "err.e", "plant.p"],
        outputs=[f"{s}[{i}]" for s in ("u_sat", "e", "p") for i in range(n)], check_unused=False,
        name="noise_path")
    return sys, xeq


def noise_path(scenario: Scenario, axis: int = 0) -> dict[str, Any]:
    """Linear transfers from sensor noise ``n`` to the command ``u_sat`` and to the error ``e = p_d - p``.

    Each transfer is a channel to the command (error) of one axis, on the states that channel uses:
    those the noise reaches and that reach the output (:func:`_channel`). The
    rest of the loop — the other axes' filter states, an estimator's covariance, which no measurement
    moves, unused filter states with their eigenvalue 1 — is no part of the transfer and would only put
    a spurious mode on the unit circle into the H2 norm.

    Parameters
    ----------
    scenario : Scenario
        A hover scenario (see :func:`hover_scenario`). Its sensor's noise sets the variance.
    axis : int
        The axis whose noise and outputs are taken, 0 to ``n_axes - 1``.

    Returns
    -------
    dict
        ``to_u``, ``to_e``: discrete SISO StateSpace from that axis's noise to its command and error.
        ``var_u`` ((T/m)²), ``var_e`` (m²): the variance of that axis's command and error under
        independent white noise of the sensor's variance ``noise_variance`` (m²) on every axis, the
        H2 norm ``Σ_k ‖h_k‖²`` of the channel from all the noise inputs (with one axis, that of ``to_u``,
        ``to_e``; with more, the other axes' noise reaches this axis through the drag). It is inf only
        when a mode of the channel itself does not decay. The variance is
        :func:`~mrcontrol.blocks.kalman.measurement_variance` of the sensor
        (uniform ±a: a²/3, gaussian: a², no noise: its floor of 1e-12 m²), the value the Kalman filter's
        R defaults to.
    """
    n = scenario.n_axes
    if isinstance(axis, bool) or not isinstance(axis, (int, np.integer)) or not 0 <= axis < n:
        raise AnalysisError(f"axis = {axis!r}: must be an integer from 0 to {n - 1} (the scenario's axes "
                            f"{', '.join(scenario.axes)})")
    sys, xeq = noise_input_loop(scenario)
    lin = control.linearize(sys, xeq, np.zeros(n), eps=LINEARIZE_EPS)
    every = list(range(n))
    var = measurement_variance(scenario.sensor)
    return {"to_u": _channel(lin, axis, [axis]), "to_e": _channel(lin, n + axis, [axis]),
            "var_u": var * _h2(_channel(lin, axis, every)), "var_e": var * _h2(_channel(lin, n + axis, every)),
            "noise_variance": var}


def _channel(lin, out, inputs):
    """The channel from the inputs ``inputs`` (a list of indices) to output ``out`` of a linearisation, on
    the states it uses (:func:`_used_states`)."""
    A, B, C, D = (np.asarray(m, dtype=float) for m in (lin.A, lin.B, lin.C, lin.D))
    keep = _used_states(A, B[:, inputs], C[[out], :])
    ix = np.ix_(keep, keep)
    return control.ss(A[ix], B[keep][:, inputs], C[[out]][:, keep], D[[out]][:, inputs], lin.dt)


def _used_states(A, B, C):
    """Indices of the states that the input reaches and that reach the output, through the non-zero
    entries of ``A``, ``B`` (n × m) and ``C`` (p × n): the structurally controllable and observable part.

    A state outside it contributes nothing to the transfer, whatever its eigenvalue. The test is on
    exact zeros in the direction that matters: the covariance states of an estimator are moved by no
    state (their rows are zero), while their couplings into the gains are rounding (6e-18 in the 2-D
    observer loop), so they are dropped as unreachable even though they "reach" the output.
    """
    def closure(start, edges):
        seen = set(np.nonzero(start)[0].tolist())
        todo = list(seen)
        while todo:
            j = todo.pop()
            for i in np.nonzero(edges[:, j])[0].tolist():
                if i not in seen:
                    seen.add(i)
                    todo.append(i)
        return seen

    reached = closure(np.any(B != 0, axis=1), A != 0)              # j → i when x_i depends on x_j
    reaching = closure(np.any(C != 0, axis=0), (A != 0).T)
    return sorted(reached & reaching)


def _h2(sys, tol=1e-14):
    """Σ_k ‖h_k‖² of a discrete system with one output (its impulse responses' energy, summed over the
    inputs); inf if it does not decay."""
    A, B, C, D = (np.asarray(m, dtype=float) for m in (sys.A, sys.B, sys.C, sys.D))
    rho = float(np.max(np.abs(np.linalg.eigvals(A)))) if A.size else 0.0
    if rho >= 1.0:
        return float("inf")
    n = int(np.ceil(np.log(tol) / np.log(max(rho, 1e-3)))) + 10
    x, total = B.copy(), float(np.sum(D ** 2))
    for _ in range(n):
        total += float(np.sum((C @ x) ** 2))
        x = A @ x
    return total
