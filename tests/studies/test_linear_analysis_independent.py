"""Independent values for the linear analysis (issue 11): to 1e-4 relative, not within coarse bounds.

Nothing here uses ``control.linearize``, ``control.find_operating_point`` or the package's margin code
to produce the reference values. The one-period map ``x_{k+1} = F(x_k)`` of the hover loop (TSM off, as
:func:`~mrcontrol.studies.linear_analysis.linearize_loop` does) is stepped by the batched runner's own
plan: the blocks of :func:`mrcontrol.batch.plan` are called in its feedthrough order, exactly as
:func:`mrcontrol.batch.run_kernels` does for one sample, but here returning the next state (``run_kernels``
returns only outputs). Every perturbed state is one column of one batch, so a whole central-difference
Jacobian is one call.

- ρ: the central-difference Jacobian ``A`` at the operating point, step ``1e-7 max(|x_i|, scale_i)``
  per state; states no other state depends on are dropped (the matrix is then block triangular, so the
  remaining eigenvalues are unchanged, and each dropped state contributes its own diagonal entry — the
  test checks that this is what happens, including the integral's eigenvalue 1).
- critical Ḡ: ``brentq`` on ρ(Ḡ) − 1 with that Jacobian.
- margins: the loop broken at the plant's command input — the plant reads an injected ``u_in``
  instead of ``sat.u_sat`` — gives ``(A, B, C, D)`` by central differences in ``x`` and ``u_in``;
  ``L(z) = -(C (zI - A)^{-1} B + D)`` is evaluated with ``numpy.linalg.solve``, its crossovers found on a
  grid and refined with ``brentq``. The gain margin is also checked as Ḡ_crit / Ḡ.

The package's operating point is only used as the point to linearise at, after checking that it is a
fixed point of this map to 1e-12 of each state's scale.
"""

from dataclasses import replace

import numpy as np
import pytest
from scipy.optimize import brentq

import mrcontrol as mr
from mrcontrol.batch import plan
from mrcontrol.studies import linear_analysis as la

RTOL = 1e-4

# Scale of each state base name (SI): the step of the finite differences is 1e-7 max(|x|, scale).
SCALES = {"ctrl_y1": 1e-3, "ctrl_y2": 1e-3, "ctrl_y3": 1e-3, "ctrl_u1": 1e-2, "ctrl_us1": 1e-2,
          "ctrl_integral": 1e-2, "ctrl_zv": 1e-2, "ctrl_za": 1.0, "ctrl_a1": 1.0,
          "plant_p": 1e-3, "plant_v": 1e-2}
U_SCALE = 1e-2          # T/m


def _hover(gbar=0.001, estimate="delayed"):
    sc = mr.Scenario()
    sc = replace(sc, controller=replace(sc.controller, Gbar=gbar, acceleration_estimate=estimate))
    return la.hover_scenario(sc)


def _tsm_off(scenario):
    return replace(scenario, controller=replace(scenario.controller, Ktsm=0.0))


class Map:
    """The one-period map of a scenario's loop, stepped with the batched runner's plan.

    ``step(X, U)`` takes states ``X`` (n_states, B) and, when ``U`` (n_axes, B) is given, feeds ``U`` to
    the plant's command input instead of ``sat.u_sat`` (the loop broken at the actuator input). Returns
    ``(X_next, u_sat)``.
    """

    def __init__(self, scenario):
        self.scenario = scenario
        self.loop = mr.build_loop(scenario)
        self.plan = plan(self.loop)
        self.n = scenario.n_axes
        self.labels = list(self.loop.state_labels)
        self.scale = np.array([SCALES[lab.split("[")[0]] for lab in self.labels])
        names = [r.name for r in self.plan.blocks]
        self.plant = self.plan.blocks[names.index("plant")]
        self.sat = self.plan.blocks[names.index("sat")]
        # rows of the plant's inputs that read sat.u_sat
        cm = self.plan.connect_map[self.plant.inp]
        self.u_rows = np.nonzero(np.any(cm[:, self.sat.out] != 0, axis=1))[0]
        assert len(self.u_rows) == self.n

    def _inputs(self, rec, Y):
        return self.plan.connect_map[rec.inp] @ Y

    def step(self, X, U=None, t=0.0):
        X = np.asarray(X, dtype=float)
        B = X.shape[1]
        Y = np.zeros((self.plan.n_outputs, B))
        for rec in self.plan.blocks:
            u = self._inputs(rec, Y)
            if U is not None and rec is self.plant:
                u[self.u_rows] = U
            Y[rec.out] = rec.kernel.output(t, X[rec.state], u)
        Xn = np.empty_like(X)
        for rec in self.plan.blocks:
            if rec.kernel.update is None:
                continue
            u = self._inputs(rec, Y)
            if U is not None and rec is self.plant:
                u[self.u_rows] = U
            Xn[rec.state] = rec.kernel.update(t, X[rec.state], u)
        return Xn, Y[self.sat.out].copy()

    def jacobians(self, x0, u0=None):
        """Central differences of the map at ``x0`` (and the injected command ``u0``): A (and B, C, D)."""
        nx = len(x0)
        hx = 1e-7 * np.maximum(np.abs(x0), self.scale)
        if u0 is None:
            X = np.column_stack([x0 + s * hx[i] * np.eye(nx)[i] for i in range(nx) for s in (1.0, -1.0)])
            Xn, _ = self.step(X)
            return (Xn[:, 0::2] - Xn[:, 1::2]) / (2.0 * hx)
        nu = len(u0)
        hu = 1e-7 * np.maximum(np.abs(u0), U_SCALE)
        cols_x = [(x0 + s * hx[i] * np.eye(nx)[i], u0) for i in range(nx) for s in (1.0, -1.0)]
        cols_u = [(x0, u0 + s * hu[j] * np.eye(nu)[j]) for j in range(nu) for s in (1.0, -1.0)]
        X = np.column_stack([c[0] for c in cols_x + cols_u])
        U = np.column_stack([c[1] for c in cols_x + cols_u])
        Xn, Yn = self.step(X, U)
        dX = (Xn[:, 0::2] - Xn[:, 1::2]) / (2.0 * np.concatenate([hx, hu]))
        dY = (Yn[:, 0::2] - Yn[:, 1::2]) / (2.0 * np.concatenate([hx, hu]))
        return dX[:, :nx], dX[:, nx:], dY[:, :nx], dY[:, nx:]


def _live(A, tol=1e-9):
    """States some other live state depends on (removed repeatedly), on the Jacobian's own scale."""
    keep = list(range(A.shape[0]))
    big = np.max(np.abs(A))
    changed = True
    while changed:
        changed = False
        for i in list(keep):
            others = [j for j in keep if j != i]
            if np.max(np.abs(A[others, i]), initial=0.0) <= tol * big:
                keep.remove(i)
                changed = True
    return keep


_XEQ = {}


def _xeq(estimate):
    """The package's hover operating point (Ḡ does not change it), checked as a fixed point here."""
    if estimate not in _XEQ:
        _, xeq = la.operating_point(_tsm_off(_hover(0.001, estimate)))
        _XEQ[estimate] = xeq
    return _XEQ[estimate]


def independent_rho(gbar, estimate="delayed", details=False):
    m = Map(_tsm_off(_hover(gbar, estimate)))
    x0 = _xeq(estimate)
    xn, _ = m.step(x0[:, None])
    assert np.all(np.abs(xn[:, 0] - x0) <= 1e-12 * m.scale), "not a fixed point of the batched map"
    A = m.jacobians(x0)
    keep = _live(A)
    rho = float(np.max(np.abs(np.linalg.eigvals(A[np.ix_(keep, keep)]))))
    return (rho, A, keep, m) if details else rho


def independent_gbar_critical(estimate):
    # ρ(Ḡ) - 1 changes sign once on the bracket (checked at its ends and on a coarse grid)
    lo, hi = 1e-4, 2e-2
    grid = np.linspace(lo, hi, 21)
    r = np.array([independent_rho(g, estimate) for g in grid]) - 1.0
    i = int(np.nonzero(r >= 0)[0][0])
    assert np.all(r[:i] < 0)
    return brentq(lambda g: independent_rho(g, estimate) - 1.0, grid[i - 1], grid[i], xtol=1e-12, rtol=1e-12)


# --- ρ ---------------------------------------------------------------------------------------------

# control.linearize (python-control 0.10) takes forward differences with an absolute step eps, by default
# 1e-6 in every state: for the delayed measurements (metres, ~1e-3 scale) that is a large step, and the
# truncation error in the plant rows grew with Ḡ (relative 1e-5 at Ḡ = 0.001, 1.3e-4 at Ḡ = 0.003); the
# package now passes eps = LINEARIZE_EPS = 1e-9.


@pytest.mark.parametrize("gbar, readme", [
    (0.001, 0.986),
    (0.003, 0.983),
    (0.004, 1.040),
])
def test_spectral_radius_independent(gbar, readme):
    rho, A, keep, m = independent_rho(gbar, details=True)
    assert round(rho, 3) == readme                      # the README's three decimals
    # The dropped states leave the spectrum block triangular: eig(A) = eig(kept) ∪ diag(dropped).
    dropped = [i for i in range(len(A)) if i not in keep]
    full = np.sort_complex(np.linalg.eigvals(A))
    parts = np.sort_complex(np.concatenate([np.linalg.eigvals(A[np.ix_(keep, keep)]), np.diag(A)[dropped]]))
    np.testing.assert_allclose(full, parts, atol=1e-6)
    # the integral is among them with eigenvalue 1: that is why it must be left out of ρ
    i_int = m.labels.index("ctrl_integral[0]")
    assert i_int in dropped and A[i_int, i_int] == pytest.approx(1.0, abs=1e-9)
    # the same states as the package keeps
    assert [m.labels[i] for i in keep] == la.linearize_loop(_hover(gbar)).kept
    # the independent value has converged in the step (1e-6 … 1e-8 of each scale agree to 1e-8)
    x0 = _xeq("delayed")
    for f in (1e-6, 1e-8):
        h = f * np.maximum(np.abs(x0), m.scale)
        X = np.column_stack([x0 + s * h[i] * np.eye(len(x0))[i] for i in range(len(x0)) for s in (1.0, -1.0)])
        Af = (m.step(X)[0][:, 0::2] - m.step(X)[0][:, 1::2]) / (2.0 * h)
        assert np.max(np.abs(np.linalg.eigvals(Af[np.ix_(keep, keep)]))) == pytest.approx(rho, rel=1e-8)
    pkg = la.spectral_radius(_hover(gbar))
    assert rho == pytest.approx(pkg, rel=RTOL)


@pytest.mark.parametrize("gbar", [0.001, 0.003, 0.004])
def test_package_rho_is_a_forward_difference(gbar):
    # What the package computes: the same batched map, differenced as control.linearize does it
    # (forward, absolute eps = LINEARIZE_EPS), gives the package's ρ to 1e-10. (With python-control's
    # default eps = 1e-6 the package missed the independent ρ at Ḡ = 0.003 by 1.3e-4.)
    m = Map(_tsm_off(_hover(gbar)))
    x0, eps = _xeq("delayed"), la.LINEARIZE_EPS
    X = np.column_stack([x0] + [x0 + eps * e for e in np.eye(len(x0))])
    Xn, _ = m.step(X)
    A = (Xn[:, 1:] - Xn[:, [0]]) / eps
    keep = _live(A)
    rho_fwd = float(np.max(np.abs(np.linalg.eigvals(A[np.ix_(keep, keep)]))))
    # (to 1e-7: at a 1e-9 step the two maps' last-bit rounding differs, 1e-16 / 1e-9)
    assert rho_fwd == pytest.approx(la.spectral_radius(_hover(gbar)), rel=1e-7)


# --- critical Ḡ -------------------------------------------------------------------------------------

_GCRIT = {}


def _gcrit(estimate):
    if estimate not in _GCRIT:
        _GCRIT[estimate] = independent_gbar_critical(estimate)
    return _GCRIT[estimate]


@pytest.mark.parametrize("estimate", [
    "delayed",
    "central",
])
def test_gbar_critical_independent(estimate):
    assert _gcrit(estimate) == pytest.approx(la.gbar_critical(_hover(0.001, estimate)), rel=RTOL)


@pytest.mark.parametrize("estimate, readme", [
    ("delayed", 0.003570),                              # README: critical Ḡ 0.003570 delayed
    ("central", 0.008541),                              # README: 0.008541 central
])
def test_gbar_critical_readme_digits(estimate, readme):
    assert round(_gcrit(estimate), 6) == readme


# --- margins (1-D, Ḡ = 0.001) ------------------------------------------------------------------------

def _independent_margins(gbar=0.001):
    m = Map(_tsm_off(_hover(gbar)))
    x0 = _xeq("delayed")
    _, u_sat0 = m.step(x0[:, None])
    u0 = u_sat0[:, 0]
    xn, un = m.step(x0[:, None], u0[:, None])          # broken loop at the trim: still a fixed point
    assert np.all(np.abs(xn[:, 0] - x0) <= 1e-12 * m.scale) and np.allclose(un[:, 0], u0, rtol=1e-14)
    A, B, C, D = m.jacobians(x0, u0)
    Ts = m.scenario.simulation.sample_time
    eye = np.eye(len(A))

    def L(w):
        w = np.atleast_1d(w)
        z = np.exp(1j * w * Ts)
        return np.array([-(C @ np.linalg.solve(zi * eye - A, B) + D)[0, 0] for zi in z])

    w = np.logspace(-3, np.log10(np.pi / Ts), 4000)[:-1]

    def roots(f):
        v = f(w)
        idx = np.nonzero(np.sign(v[:-1]) * np.sign(v[1:]) < 0)[0]
        return [brentq(lambda x: float(f(x)[0]), w[i], w[i + 1], xtol=1e-12, rtol=1e-14) for i in idx]

    w180 = [x for x in roots(lambda x: L(x).imag) if L(x)[0].real < 0]
    if L(np.pi / Ts)[0].real < 0:
        w180.append(np.pi / Ts)
    gm = min(g for g in (1.0 / abs(L(x)[0]) for x in w180) if g > 1.0)
    pms = [(180.0 + np.degrees(np.angle(L(x)[0])), x) for x in roots(lambda x: np.abs(L(x)) - 1.0)]
    pm, wp = min(((p - 360.0 if p > 180.0 else p), x) for p, x in pms)
    return {"gain_margin": gm, "phase_margin": pm, "wp": wp, "L": L}


def test_margins_independent():
    ind = _independent_margins()
    pkg = la.loop_margins(_hover(0.001))
    multi = la.multiaxis_margins(_hover(0.001))["smallest"]
    assert ind["gain_margin"] == pytest.approx(pkg["gain_margin"], rel=RTOL)
    assert ind["phase_margin"] == pytest.approx(pkg["phase_margin"], rel=RTOL)
    assert ind["wp"] == pytest.approx(pkg["wp"], rel=RTOL)
    assert multi["gain_margin"] == pytest.approx(ind["gain_margin"], rel=RTOL)
    assert multi["phase_margin_deg"] == pytest.approx(ind["phase_margin"], rel=RTOL)
    assert round(ind["gain_margin"], 3) == 3.570 and round(ind["phase_margin"], 2) == 81.72
    # the package's own L(z), evaluated at a few frequencies, as a cross-check of the broken loop
    import control
    ws = np.array([1.0, 30.0, 115.0, 800.0])
    np.testing.assert_allclose(ind["L"](ws), np.squeeze(control.frequency_response(pkg["L"], ws).complex),
                               rtol=RTOL)


def test_gain_margin_is_gbar_critical_over_gbar():
    # Ḡ scales every command, so k Ḡ = Ḡ_crit is the gain margin: from the independent ρ alone
    gm = _gcrit("delayed") / 0.001
    assert gm == pytest.approx(_independent_margins()["gain_margin"], rel=1e-6)
    assert gm == pytest.approx(la.loop_margins(_hover(0.001))["gain_margin"], rel=RTOL)
