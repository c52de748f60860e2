"""A fuzzer over the scenario schema, through ``mrcontrol simulate``.

Each example starts from a short valid scenario (10 periods) and replaces one to three keys, known or
not, with hostile values: wrong types, NaN and inf, huge, tiny and negative numbers, empty and
wrong-length lists, tables in wrong places. Every example must end in one of two ways:

- exit status 0, with ``metrics.json`` written whole and every metric finite, or ``diverged`` true;
- exit status 2, with exactly one line on stderr.

Never a traceback, never a hang (hypothesis derandomised, 200 examples, each under a time limit).
"""

import contextlib
import io
import json
import math
import signal
import tempfile
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mrcontrol.cli import main
from mrcontrol.scenario import Scenario

#: Every key of the schema, plus a few that do not exist, as (section path, key).
KEYS = [
    (("simulation",), k) for k in ("duration", "sample_time", "seed", "axes", "substeps")
] + [
    (("bead",), k) for k in ("radius", "density", "magnetization")
] + [
    (("blood",), k) for k in ("viscosity", "density", "drag_scale", "flow")
] + [
    (("blood", "flow"), k) for k in ("mean", "amplitude", "frequency")
] + [
    (("trajectory",), k) for k in ("preset", "start", "segments")
] + [
    (("controller",), k) for k in ("law", "Gbar", "Kd", "Kp", "Ktsm", "gamma", "lam", "Kaw",
                                   "tdc_antiwindup", "acceleration_estimate")
] + [
    (("actuator",), k) for k in ("u_max", "limit")
] + [
    (("disturbance",), k) for k in ("force", "start")
] + [
    (("sensor",), k) for k in ("noise", "amplitude")
] + [
    (("filter",), k) for k in ("placement", "time_constant", "measurement_variance", "process_noise",
                               "initial_covariance")
] + [
    (("vessel",), k) for k in ("radius", "direction", "point")
] + [(("controller",), "Gbr"), (("nosuchsection",), "x"), (("simulation",), "axis")]

SPECIAL = [0, -1, 1, 2, 0.0, -0.0, 1e-300, 5e-324, 1e-12, 1e-20, 1e300, 1e9, -1e10, 9223372036854775807,
           -9223372036854775808, math.nan, math.inf, -math.inf, True, False, "", "x", "z", "none",
           "thesis-2d", "kalman", "norm", "gaussian", "tdc", "central"]

#: Numbers of every size, mostly plausible: a mantissa times a power of ten.
magnitudes = st.builds(lambda m, e: m * 10.0**e, st.floats(-10, 10), st.integers(-12, 12))
scalars = st.one_of(
    st.sampled_from(SPECIAL),
    magnitudes,
    magnitudes,
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(min_value=-(2**63), max_value=2**63 - 1),
    st.booleans(),
    st.text(max_size=5),
)
values = st.recursive(
    scalars,
    lambda inner: st.one_of(st.lists(inner, max_size=4), st.dictionaries(st.sampled_from(["to", "duration", "a"]),
                                                                          inner, max_size=3)),
    max_leaves=8,
)
segment_lists = st.lists(st.fixed_dictionaries({"to": st.lists(scalars, max_size=3), "duration": scalars}),
                         max_size=3)


def toml_value(v):
    """A TOML literal for a value drawn above (tables become inline tables)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf") if math.isinf(v) else repr(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    return "{" + ", ".join(f"{k} = {toml_value(x)}" for k, x in v.items()) + "}"


def toml_text(tables):
    lines = []
    for section, body in tables.items():
        lines.append(f"[{section}]")
        lines += [f"{k} = {toml_value(v)}" for k, v in body.items()]
    return "\n".join(lines) + "\n"


#: Default values of the keys that to_dict leaves out when unset, for plausible draws.
OPTIONAL = {"u_max": 0.07, "measurement_variance": 3e-9, "initial_covariance": [3e-9, 1e-4, 1e2],
            "direction": [1.0], "point": [0.0]}
DEFAULTS = Scenario().to_dict()


def _default(path, key):
    node = DEFAULTS
    for p in path:
        node = node.get(p, {})
    return node.get(key, OPTIONAL.get(key))


def plausible(default):
    """A value of the default's type and shape, of any size: a sane value in the wrong place."""
    if isinstance(default, bool):
        return st.booleans()
    if isinstance(default, int):
        return st.integers(-3, 200)
    if isinstance(default, float):
        return st.one_of(magnitudes, st.builds(lambda e: default * 10.0**e, st.integers(-6, 6)))
    if isinstance(default, str):
        return st.sampled_from([s for s in SPECIAL if isinstance(s, str)] + [default])
    if isinstance(default, list) and default and not isinstance(default[0], dict):
        return st.lists(magnitudes, min_size=len(default), max_size=len(default))
    return values


@st.composite
def scenarios(draw):
    tables = {"simulation": {"duration": 0.02}}
    for path, key in draw(st.lists(st.sampled_from(KEYS), min_size=1, max_size=3, unique=True)):
        if key == "segments":
            strategy = segment_lists
        elif draw(st.integers(0, 3)):
            strategy = plausible(_default(path, key))
        else:
            strategy = values
        value = draw(strategy)
        if path == ("blood", "flow"):
            tables.setdefault("blood", {}).setdefault("flow", {})
            if isinstance(tables["blood"]["flow"], dict):
                tables["blood"]["flow"][key] = value
            continue
        tables.setdefault(path[0], {})[key] = value
    return tables


@contextlib.contextmanager
def time_limit(seconds):
    def fail(signum, frame):
        raise TimeoutError(f"an example ran for more than {seconds} s")
    old = signal.signal(signal.SIGALRM, fail)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)


def run_cli(text):
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "fuzz.toml"
        path.write_text(text, encoding="utf-8", errors="surrogatepass")
        out, err = io.StringIO(), io.StringIO()
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err), time_limit(60):
            rc = main(["simulate", str(path), "--out", str(Path(tmp) / "out")])
        metrics = None
        if (Path(tmp) / "out" / "metrics.json").exists():
            metrics = json.loads((Path(tmp) / "out" / "metrics.json").read_text())
        return rc, err.getvalue(), metrics


COUNTS = {0: 0, 2: 0}
#: Metrics over a window that a short run may not reach (written as null).
WINDOWED = ("hold_min_mm", "hold_max_mm", "transient_peak_mm")


@pytest.mark.slow
@settings(max_examples=200, derandomize=True, deadline=None, database=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(scenarios())
def test_simulate_ends_cleanly_on_any_scenario(tables):
    text = toml_text(tables)
    rc, err, metrics = run_cli(text)
    assert rc in (0, 2), f"exit {rc} for\n{text}\nstderr: {err}"
    COUNTS[rc] += 1
    if rc == 2:
        lines = err.splitlines()
        assert len(lines) == 1 and lines[0].startswith("mrcontrol: error: "), f"{text}\nstderr: {err!r}"
        assert metrics is None
    else:
        assert metrics is not None, text
        if not metrics["diverged"]:
            bad = {k: v for k, v in metrics.items() if k not in WINDOWED
                   and (v is None or (isinstance(v, float) and not math.isfinite(v)))}
            assert not bad, f"non-finite metrics {bad} in a run not marked diverged:\n{text}"


@pytest.mark.slow                        # with the fuzzer it follows, which is marked slow
def test_the_fuzzer_reached_both_endings():
    # Runs after the fuzzer (pytest keeps the file's order): a fuzzer whose every example is refused at
    # the first key would prove nothing about the runs, so both endings must be common.
    if sum(COUNTS.values()) < 200:
        pytest.skip("the fuzzer did not run in this session (run the whole file)")
    print(f"fuzzer: {COUNTS[0]} runs ended with exit 0, {COUNTS[2]} with exit 2")
    assert COUNTS[0] >= 20 and COUNTS[2] >= 20, COUNTS
