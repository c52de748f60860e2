"""A batch member equals its own single run to the bit, whatever else is in its batch.

The member's recorded outputs, its states and every metric are compared with ``np.array_equal`` and
``==`` (NaN with NaN) against ``mr.simulate(member)`` (the default engine) and against the member run
alone, for every filter placement, 1-, 2- and 3-axis scenarios, batch widths around the plant's
in-place threshold (``IN_PLACE_MEMBERS``), heterogeneous neighbours (Ḡ, seed, bead radius, noise type),
diverging members, and through ``mr.sweep`` with chunking and executors. Before this file, numpy's
pairwise sums over a strided time axis (``rms_u``, ``u_total_variation``) and einsum's sums in the
Kalman filter and the observer gave a member other last bits beside other members.
"""

import math
from concurrent.futures import ProcessPoolExecutor, ThreadPoolExecutor

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import mrcontrol as mr
from mrcontrol import batch, engine
from mrcontrol.blocks.filters import Filter, kalman_design, kalman_initial_state, kalman_kernel
from mrcontrol.blocks.observer import observer_initial_state, observer_kernel
from mrcontrol.blocks.plant import IN_PLACE_MEMBERS
from mrcontrol.closed_loop import scenario_params
from mrcontrol.metrics import METRIC_KEYS, compute_metrics

DURATION = 0.1            # 51 samples: long enough for every filter to move, short enough for 257 members


def _scenario(axes, placement):
    d = {"simulation": {"duration": DURATION}, "sensor": {"noise": "uniform", "amplitude": 1e-4},
         "actuator": {"u_max": 0.07}, "filter": {"placement": placement}}
    if axes > 1:
        names = ["y", "z"] if axes == 2 else ["x", "y", "z"]
        end = [0.003, 0.003] if axes == 2 else [0.002, 0.002, 0.004]
        d["simulation"]["axes"] = names
        d["trajectory"] = {"start": [0.0] * axes, "segments": [{"to": end, "duration": DURATION}]}
        d["vessel"] = {"direction": [1.0, 1.0] if axes == 2 else [1.0, 1.0, 2.0]}
    if placement == "observer":
        d["filter"]["process_noise"] = 0.1
    return mr.scenario_from_dict(d).updated({"controller.Gbar": 1e-3, "simulation.seed": 0})


def _neighbour(sc, i):
    """Member i of a heterogeneous batch: its own Ḡ, seed, bead radius and noise type."""
    return sc.updated({"controller.Gbar": 1e-3 * (1 + 0.1 * (i % 7)), "simulation.seed": i + 1,
                       "bead.radius": 3e-4 * (1 + 0.01 * (i % 3)),
                       "sensor.noise": ("gaussian", "none", "uniform")[i % 3]})


def _batch(scenarios):
    """Outputs (n_y, B, n_t), states (n_x, B, n_t) and metrics of a batch, as simulate_batch runs it."""
    loop = mr.build_loop(scenarios[0])
    plan_ = batch.plan(loop)
    members = [scenario_params(s, plan_.params) for s in scenarios]
    x0 = np.stack([mr.initial_state(s, loop) for s in scenarios], axis=1)
    t = scenarios[0].simulation.times
    take, states = engine._step(plan_, x0, t, list(range(len(plan_.output_labels))), members, states=True)
    names = sorted({lab.split("[")[0] for lab in plan_.output_labels})
    res = mr.simulate_batch(scenarios, record=names)
    return np.array(take(0)), states, res.metrics


def _same(a, b):
    return a == b or (isinstance(a, float) and math.isnan(a) and math.isnan(float(b)))


def _check_member(ref, scenarios, pos):
    """The member at ``pos`` of ``scenarios`` has the bits of ``ref`` (its simulate result)."""
    resp, metrics, _ = ref
    Y, X, M = _batch(scenarios)
    n = len(resp.time)                           # a diverged run is cut where simulate cuts it
    assert np.array_equal(np.asarray(resp.outputs), Y[:, pos, :n], equal_nan=True)
    assert np.array_equal(np.asarray(resp.states), X[:, pos, :n], equal_nan=True)
    for k in METRIC_KEYS:
        assert _same(metrics[k], M[k][pos]), (k, metrics[k], M[k][pos])


_SLOW = pytest.mark.slow
#: (placement, axes, batch composition: the number of members and where the member sits). The widths
#: around IN_PLACE_MEMBERS (the plant's RK4 in place from there on) run 2-3 s each: a few in the fast set.
CASES = ([(pl, axes, (2, 1)) for pl in mr.PLACEMENTS for axes in (1, 2, 3)]
         + [(pl, 1, (3, 1)) for pl in mr.PLACEMENTS]
         + [("none", 1, (IN_PLACE_MEMBERS + 1, 256)), ("kalman", 1, (IN_PLACE_MEMBERS, 128))]
         + [pytest.param(pl, axes, (B, pos), marks=_SLOW) for pl, axes, B, pos in [
             ("none", 1, IN_PLACE_MEMBERS - 1, 0), ("none", 1, IN_PLACE_MEMBERS, 128),
             ("kalman", 1, IN_PLACE_MEMBERS - 1, 254), ("kalman", 1, IN_PLACE_MEMBERS + 1, 0),
             ("observer", 1, IN_PLACE_MEMBERS - 1, 3), ("observer", 1, IN_PLACE_MEMBERS, 0),
             ("observer", 1, IN_PLACE_MEMBERS + 1, 256), ("feedback", 3, IN_PLACE_MEMBERS + 1, 100),
             ("none", 2, IN_PLACE_MEMBERS, 255)]])


@pytest.mark.parametrize("placement, axes, composition", CASES)
def test_a_member_has_the_bits_of_its_single_run(placement, axes, composition):
    sc = _scenario(axes, placement)
    ref = mr.simulate(sc)
    B, pos = composition
    scenarios = [_neighbour(sc, i) for i in range(B)]
    scenarios[pos] = sc
    _check_member(ref, [sc], 0)                 # alone
    _check_member(ref, scenarios, pos)          # beside others


@pytest.mark.parametrize("changes", [
    {"controller.Gbar": 0.05, "actuator.u_max": None},         # p turns non-finite after 13 samples
    {"controller.Kp": 1.7e308, "controller.Kd": 1.7e308, "controller.Ktsm": 1.7e308,    # u inf, u_sat at
     "actuator.u_max": 0.07},                                                               # the limit
])
def test_a_diverging_member_has_the_metrics_of_its_cut_single_run(changes):
    # simulate cuts a run at its first non-finite output, of any signal; the batch scores its member on
    # the same samples (the second case: u is infinite while u_sat stays at the limit)
    sc = mr.Scenario().updated({"simulation.duration": 0.2, **changes})
    ref = mr.simulate(sc)
    assert ref.metrics["diverged"]
    _check_member(ref, [sc, mr.Scenario().updated({"simulation.duration": 0.2})], 0)


@pytest.mark.slow
def test_the_reported_member_gets_its_single_runs_total_variation_beside_another():
    # the case: Ḡ 1e-3, seed 0, under the thesis's noise, 5 s
    sc = mr.presets.NOISE_SCENARIO.updated({"controller.Gbar": 1e-3, "simulation.seed": 0})
    _, alone, _ = mr.simulate(sc)
    pair = mr.simulate_batch([sc, sc.updated({"controller.Gbar": 2e-3, "simulation.seed": 1})]).metrics
    for k in METRIC_KEYS:
        assert _same(alone[k], pair[k][0]), k


@pytest.mark.parametrize("n_axes, B, n_t", [(1, 2, 9), (1, 3, 2501), (2, 5, 300), (3, 257, 129), (3, 1, 1)])
def test_metrics_of_a_strided_batch_equal_each_members_own(n_axes, B, n_t):
    # the time-major records are handed out as a (n_axes, B, n_t) view whose time axis is strided
    rng = np.random.default_rng(B)
    t = np.arange(n_t) * 0.002
    p, p_d, u = (np.ascontiguousarray(rng.standard_normal((n_t, n_axes, B)).transpose(1, 2, 0)) * 1e-4
                 for _ in range(3))
    u = np.asarray(rng.standard_normal((n_t, n_axes, B)).transpose(1, 2, 0) * 0.05)
    u[:, B // 2, n_t // 2:] = np.nan                  # a member that blows up half way
    bounds = [0.0, t[-1] / 2, t[-1]]
    batch_m = compute_metrics(t, p_d, p, u, bounds, 0.07)
    for b in range(B):
        cut = n_t if b != B // 2 else max(n_t // 2, 1)
        own = compute_metrics(t[:cut], np.array(p_d[:, b, :cut]), np.array(p[:, b, :cut]),
                              np.array(u[:, b, :cut]), bounds, 0.07)
        for k in ("rms_u", "u_total_variation", "saturated_fraction", "peak_abs_error_mm", "max_abs_u"):
            assert _same(own[k], batch_m[k][b]), (k, b)


@pytest.mark.parametrize("n_axes, B", [(2, 2), (2, 300), (3, 3), (3, 257)])
def test_the_wall_clearance_of_a_strided_batch_equals_each_members_own(n_axes, B):
    # the distance from the centre line was a tensordot (BLAS), whose sums follow the batch's layout
    rng = np.random.default_rng(n_axes * B)
    p = rng.standard_normal((400, n_axes, B)).transpose(1, 2, 0) * 1e-3        # time-major, as recorded
    p_d = np.zeros_like(p)
    point, unit = np.zeros(n_axes), np.arange(1.0, n_axes + 1) / np.linalg.norm(np.arange(1.0, n_axes + 1))
    together = mr.wall_clearance(p, p_d, 1e-3, 3e-4, point, unit)
    for b in range(B):
        alone = mr.wall_clearance(np.array(p[:, b]), np.array(p_d[:, b]), 1e-3, 3e-4, point, unit)
        assert np.array_equal(alone, together[b]), b


def _estimators():
    P0 = kalman_design(0.002, 1e-8, 3e5).P
    return {"kalman": (kalman_kernel(1, 0.002, 1e-8, 3e5), kalman_initial_state([0.0], P0)),
            "observer": (observer_kernel(1, 0.002, Filter(measurement_variance=1e-8, process_noise=0.1), Gbar=1e-3),
                         observer_initial_state([0.0], P0))}


@pytest.mark.parametrize("name", ["kalman", "observer"])
@pytest.mark.parametrize("B", [2, 3, 257])
def test_an_estimators_update_of_a_column_does_not_depend_on_the_batch_width(name, B):
    # einsum's sums (the Kalman filter's and the observer's F P Fᵀ and Joseph update) gave some columns
    # of a 257-wide batch other last bits than the same column run alone
    kernel, x0 = _estimators()[name]
    p = kernel.prepared(kernel.params)
    rng = np.random.default_rng(B)
    x = x0[:, None] * (1 + rng.random((1, B)))
    for _ in range(5):
        u = rng.standard_normal((len(kernel.inputs), B)) * 1e-4
        together = kernel.update(0.0, x, u, p)
        for b in range(B):
            alone = kernel.update(0.0, np.array(x[:, b:b + 1]), np.array(u[:, b:b + 1]), p)
            assert np.array_equal(alone[:, 0], together[:, b]), b
        x = together


def _sweep_matches_simulate(table, scenario):
    for row in table:
        sc = scenario.updated({"controller.Gbar": row["controller.Gbar"], "simulation.seed": row["seed"]})
        _, m, _ = mr.simulate(sc)
        for k in METRIC_KEYS:
            assert _same(m[k], row[k]), (k, row)


@pytest.mark.parametrize("batch_size, executor", [(1, None), (2, None), (250, None), (2, "thread")])
def test_sweep_members_have_their_single_runs_metrics_whatever_the_chunking(batch_size, executor):
    sc = _scenario(1, "kalman")
    grid = {"controller.Gbar": [1e-3, 2e-3, 5e-4]}
    if executor == "thread":
        with ThreadPoolExecutor(2) as ex:
            table = mr.sweep(sc, grid=grid, seeds=[0, 7], batch_size=batch_size, executor=ex)
    else:
        table = mr.sweep(sc, grid=grid, seeds=[0, 7], batch_size=batch_size)
    _sweep_matches_simulate(table, sc)


@pytest.mark.slow
def test_sweep_members_have_their_single_runs_metrics_on_a_process_pool():
    sc = _scenario(2, "observer")
    with ProcessPoolExecutor(2) as ex:
        table = mr.sweep(sc, grid={"controller.Gbar": [1e-3, 2e-3, 5e-4]}, seeds=[0, 7], batch_size=2, executor=ex)
    _sweep_matches_simulate(table, sc)


_PLACEMENT = st.sampled_from(mr.PLACEMENTS)


@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(placement=_PLACEMENT, neighbours=st.lists(st.integers(0, 20), min_size=0, max_size=5), data=st.data())
def test_any_batch_composition_keeps_a_members_bits(placement, neighbours, data):
    sc = _scenario(1, placement)
    others = [_neighbour(sc, i) for i in neighbours]
    pos = data.draw(st.integers(0, len(others)))
    scenarios = others[:pos] + [sc] + others[pos:]
    _, ref, _ = mr.simulate(sc)
    metrics = mr.simulate_batch(scenarios).metrics
    for k in METRIC_KEYS:
        assert _same(ref[k], metrics[k][pos]), k
