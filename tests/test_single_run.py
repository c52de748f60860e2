"""simulate(): its response is a control.TimeResponseData that python-control's own tools can use."""

import matplotlib
import pytest

import mrcontrol as mr

matplotlib.use("Agg")


@pytest.mark.parametrize("changes, n_outputs", [
    ({}, 7),                                                             # p v p_d e u u_sat y, on z
    ({"filter.placement": "kalman", "sensor.noise": "uniform"}, 10),     # + p_hat v_hat a_hat
    ({"trajectory.preset": "thesis-2d", "simulation.duration": 0.1}, 14),
])
@pytest.mark.filterwarnings("ignore:Tight layout not applied")      # python-control's layout of 14 rows
def test_response_plot_draws_every_loop_output(changes, n_outputs):
    import matplotlib.pyplot as plt
    sc = mr.Scenario().updated({"simulation.duration": 0.1, **changes})
    resp = mr.simulate(sc).response
    assert resp.ninputs == 0 and resp.noutputs == n_outputs
    cplt = resp.plot()
    lines = [ln for ax in cplt.axes.flat for ln in ax.get_lines() if len(ln.get_xdata()) == len(resp.time)]
    assert len(lines) == n_outputs
    plt.close("all")


def test_a_diverged_run_still_plots():
    import matplotlib.pyplot as plt
    sc = mr.Scenario().updated({"controller.Gbar": 1.0, "controller.Ktsm": 1e6, "simulation.duration": 0.5})
    result = mr.simulate(sc)
    assert result.metrics["diverged"] is True
    assert result.response.plot() is not None
    plt.close("all")


def test_repr_is_one_short_line():
    result = mr.simulate(mr.Scenario().updated({"simulation.duration": 0.1}))
    m = result.metrics
    text = repr(result)
    assert "\n" not in text and len(text) < 200
    assert text == (f"<SimulationResult 0.1 s on z (51 samples): peak |e| {m['peak_abs_error_mm']:.4g} mm, "
                    f"max |u| {m['max_abs_u'] * 1e3:.4g} mT/m, wall contact False, diverged False>")
