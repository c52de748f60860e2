"""The compiled engine (mrcontrol.compiled): the same schedule and kernels compiled by numba. It gives the
numpy engine's numbers, falls back to numpy naming the block numba does not compile, and without numba
refuses in one line naming the extra."""

import sys

import control
import numpy as np
import pytest

import mrcontrol as mr
from mrcontrol.errors import ParameterError

DT = 0.01
T = np.arange(120) * DT


def _lti_loop():
    plant = control.ss(control.c2d(control.tf([1.0], [0.5, 1.0]), DT), name="plant", inputs="u", outputs="y")
    ctrl = control.ss(control.c2d(control.tf([2.0, 4.0], [1.0, 0.0]), DT), name="ctrl", inputs="e", outputs="u")
    err = control.summing_junction(inputs=["r", "-y", "d"], output="e", name="err")
    return control.interconnect([plant, ctrl, err], inplist=["err.r", "err.d"], inputs=["r", "d"],
                                outlist=["plant.y", "ctrl.u", "err.e"], outputs=["y", "u", "e"])


@pytest.mark.slow
def test_an_lti_loop_with_inputs_per_member_gives_the_numpy_engines_numbers():
    pytest.importorskip("numba")
    loop = _lti_loop()
    rng = np.random.default_rng(3)
    U = rng.normal(size=(2, 5, len(T)))
    fast = mr.batch_response(loop, T, np.zeros(loop.nstates), inputs=U, engine="compiled")
    slow = mr.batch_response(loop, T, np.zeros(loop.nstates), inputs=U)
    assert fast.engine == "compiled" and slow.engine == "numpy"
    for name in ("y", "u", "e"):
        np.testing.assert_allclose(fast.signals[name], slow.signals[name], rtol=1e-12, atol=1e-300)
    assert "engine compiled" in repr(fast)


@pytest.mark.slow
def test_a_block_numba_does_not_compile_falls_back_to_numpy_naming_it():
    pytest.importorskip("numba")
    ref = control.nlsys(None, lambda t, x, u, p: [1.0], inputs=0, outputs="r", name="ref", dt=DT)
    hold = control.ss([[1.0]], [[DT]], [[1.0]], [[0.0]], dt=DT, name="hold", inputs="r", outputs="y")
    loop = control.interconnect([ref, hold], inplist=[], outlist=["y"], outputs=["y"])
    with pytest.warns(mr.CompiledFallbackWarning, match=r"^mrcontrol: ran numpy \(the compiled engine fell back: "
                                                         r"block 'ref': its output is a method"):
        res = mr.batch_response(loop, T, np.zeros(1), engine="compiled")
    assert res.engine.startswith("numpy (the compiled engine fell back: block 'ref': its output is a method")
    np.testing.assert_array_equal(res.signals["y"], mr.batch_response(loop, T, np.zeros(1)).signals["y"])


def test_without_numba_the_compiled_engine_is_refused_naming_the_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, "numba", None)          # import numba raises ImportError
    with pytest.raises(ParameterError, match=r"^engine='compiled' needs numba: pip install 'mrcontrol\[compiled\]'$"):
        mr.batch_response(_lti_loop(), T, np.zeros(2), engine="compiled")
    assert mr.compiled.numba_version() is None


def test_an_unknown_engine_is_refused():
    with pytest.raises(ParameterError, match=r"^engine = 'fast': must be one of 'numpy', 'compiled'$"):
        mr.batch_response(_lti_loop(), T, np.zeros(2), engine="fast")


def test_jitable_returns_the_function_itself():
    def f(x):
        return 2 * x
    assert mr.compiled.jitable(f) is f and f(3) == 6


def test_the_cli_without_numba_refuses_the_compiled_engine_in_one_line(monkeypatch, tmp_path, capsys):
    from mrcontrol.cli import main
    monkeypatch.setitem(sys.modules, "numba", None)
    (tmp_path / "s.toml").write_text("[simulation]\nduration = 0.01\n")
    assert main(["simulate", str(tmp_path / "s.toml"), "--engine", "compiled", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err == "mrcontrol: error: engine='compiled' needs numba: pip install 'mrcontrol[compiled]'\n"
    assert not (tmp_path / "o").exists()


def test_a_recorded_input_without_a_source_is_a_scalar_zero_in_the_member_loop():
    # the record lines run inside ``for m in range(B)``: every term is one member's number, and an input
    # nothing drives reads 0.0 (an array there would not compile)
    from types import SimpleNamespace

    from mrcontrol.compiled import _record_lines
    plan_ = SimpleNamespace(output_map=np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 2.0]]),
                            connect_map=np.array([[0.0, 1.0], [0.0, 0.0]]), n_outputs=2)
    assert _record_lines(plan_, [0, 1]) == ["for m in range(B):", "    R[k, 0, m] = Y[0, m]",
                                            "    R[k, 1, m] = (0.0) * 2.0"]
