"""Scenario files that are not UTF-8 TOML, paths that are not file names, and user text in plot titles.

``load_scenario`` reads at most MAX_SCENARIO_BYTES of UTF-8 (a leading byte-order mark skipped) and
refuses anything else in one line naming the file and what is wrong; ``simulate``, ``diagram`` and
``analyze`` turn that into one ``mrcontrol: error:`` line and exit 2. ``scenario_toml`` writes only
TOML that reads back to what it was given. A file name or label shown in a figure is text, never
mathtext.
"""

import math
import os
import re
import threading
import time
import tomllib

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from matplotlib.text import Text

import mrcontrol as mc
from mrcontrol.cli import main
from mrcontrol.errors import MrcontrolError, ParameterError, ScenarioFileError, UnknownKeyError
from mrcontrol.limits import MAX_KEY_PARTS, MAX_SCENARIO_BYTES
from mrcontrol.plotting import literal_text, plot_run
from mrcontrol.scenario import load_scenario
from mrcontrol.toml_text import default_scenario_toml, scenario_toml

SHORT = "[simulation]\nduration = 0.02\n"
LATIN1 = ("# réglée\n" + SHORT).encode("latin-1")
BINARY = bytes(np.random.default_rng(0).integers(0x80, 0x100, 200, dtype=np.uint8))   # no NUL, not UTF-8
DOTTED = ("a" + ".a" * 100_000 + " = 1\n").encode()            # tomllib would take hours on it


def _show(text):
    """What matplotlib draws for ``text``: (the characters shown, whether it is mathtext)."""
    return Text(text=text)._preprocess_math(text)


# ------------------------------------------------------------------------------ contents refused
REFUSED = [
    # id, bytes, the message (a regular expression)
    ("utf-16 with BOM", SHORT.encode("utf-16"), r"looks like UTF-16 text; save it as UTF-8"),
    ("utf-16-le with BOM", b"\xff\xfe" + SHORT.encode("utf-16-le"), r"looks like UTF-16 text; save it as UTF-8"),
    ("utf-16-be with BOM", b"\xfe\xff" + SHORT.encode("utf-16-be"), r"looks like UTF-16 text; save it as UTF-8"),
    ("utf-16-le without BOM", SHORT.encode("utf-16-le"), r"looks like UTF-16 text; save it as UTF-8"),
    ("utf-16-be without BOM", SHORT.encode("utf-16-be"), r"looks like UTF-16 text; save it as UTF-8"),
    ("utf-32", SHORT.encode("utf-32"), r"looks like UTF-32 text; save it as UTF-8"),
    ("latin-1 é", LATIN1, r"is not UTF-8 text: byte 0xe9 at offset 3 \(line 1\); save it as UTF-8"),
    ("latin-1 after a BOM", b"\xef\xbb\xbf" + LATIN1, r"is not UTF-8 text: byte 0xe9 at offset 6 \(line 1\)"),
    ("latin-1 on line 3", SHORT.encode() + b"# \xe9\n", rf"byte 0xe9 at offset {len(SHORT) + 2} \(line 3\)"),
    ("random binary", BINARY, rf"is not UTF-8 text: byte 0x{BINARY[0]:02x} at offset 0 \(line 1\)"),
    ("binary with NUL", bytes(range(256)), r"is not text: a NUL byte at offset 0"),
    ("NUL after a value", b"[simulation]\nduration = 0.02\x00\n", r"is not text: a NUL byte at offset 28"),
    ("only NULs", b"\x00" * 64, r"is not text: a NUL byte at offset 0"),
    ("over the size limit", b"#" + b"x" * MAX_SCENARIO_BYTES + b"\n",
     rf"is larger than {MAX_SCENARIO_BYTES} bytes, the most read \(mrcontrol.limits.MAX_SCENARIO_BYTES\)"),
    ("a dotted key of 100 001 parts", DOTTED,
     rf"a dotted key or table name of more than {MAX_KEY_PARTS} parts \(a\.a\.a.*\), the most read"),
    ("a table name of 33 parts", ("[a" + ".a" * MAX_KEY_PARTS + "]\n").encode(), rf"more than {MAX_KEY_PARTS} parts"),
    ("an inline table's long key", ("x = {" + "b." * 50_000 + "c = 1}\n").encode(),
     rf"more than {MAX_KEY_PARTS} parts"),
    ("quoted parts", ("a" + '."q"' * 50_000 + " = 1\n").encode(), rf"more than {MAX_KEY_PARTS} parts"),
    ("1e400", b"[simulation]\nduration = 1e400\n",
     r"the number 1e400 is beyond the largest float \(1\.798e\+308\); write inf if infinity is meant"),
    ("a 5000-digit integer", b"[simulation]\nseed = " + b"9" * 5000 + b"\n",
     r"is not valid TOML: Exceeds the limit \(4300 digits\) for integer string conversion"),
    ("arrays nested too deeply", b"a = " + b"[" * 100_000, r"values nested too deeply to read"),
    ("a duplicate key", b"[simulation]\nduration = 1\nduration = 2\n", r"is not valid TOML: Cannot overwrite a value"),
    ("two BOMs", b"\xef\xbb\xbf" * 2 + SHORT.encode(), r"is not valid TOML: Invalid statement \(at line 1, column 1\)"),
    ("an escape character", b"[simulation]\nduration = 0.02 # \x1b[31m\n",
     r"is not valid TOML: Found invalid character"),
]


@pytest.mark.parametrize("content, message", [r[1:] for r in REFUSED], ids=[r[0] for r in REFUSED])
def test_load_scenario_refuses_contents_in_one_line(tmp_path, content, message):
    path = tmp_path / "s.toml"
    path.write_bytes(content)
    t0 = time.perf_counter()
    with pytest.raises(ScenarioFileError, match=rf"^(cannot read )?scenario file '.*s\.toml'.*{message}") as info:
        load_scenario(path)
    assert "\n" not in str(info.value)
    assert time.perf_counter() - t0 < 10                        # never the hours of a quadratic read


@pytest.mark.skipif(not os.path.exists("/dev/zero"), reason="no /dev/zero")
def test_dev_zero_is_refused_at_the_size_limit():
    with pytest.raises(ScenarioFileError, match=rf"'/dev/zero' is larger than {MAX_SCENARIO_BYTES} bytes"):
        load_scenario("/dev/zero")


# ------------------------------------------------------------------------------ contents honoured
ACCEPTED = [
    ("UTF-8 BOM + TOML", b"\xef\xbb\xbf" + SHORT.encode(), 0.02),
    ("only a BOM", b"\xef\xbb\xbf", mc.Scenario().simulation.duration),
    ("empty", b"", mc.Scenario().simulation.duration),
    ("CRLF line ends", SHORT.replace("\n", "\r\n").encode(), 0.02),
    ("non-ASCII UTF-8 comment", ("# réglée, 中文 😀\n" + SHORT).encode(), 0.02),
    ("a long dotted comment", (SHORT + "# " + "a." * 100_000 + "\n").encode(), 0.02),
    ("a long comment line", (SHORT + "#" + "x" * 500_000 + "\n").encode(), 0.02),
    ("the limit exactly", (SHORT + "#" + "x" * (MAX_SCENARIO_BYTES - len(SHORT) - 2) + "\n").encode(), 0.02),
]


@pytest.mark.parametrize("content, duration", [r[1:] for r in ACCEPTED], ids=[r[0] for r in ACCEPTED])
def test_load_scenario_reads_utf8_toml(tmp_path, content, duration):
    path = tmp_path / "s.toml"
    path.write_bytes(content)
    assert len(content) <= MAX_SCENARIO_BYTES
    assert load_scenario(path).simulation.duration == duration


def test_a_key_of_the_most_parts_is_read(tmp_path):
    # MAX_KEY_PARTS parts pass the guard (and are then an unknown section, as any other).
    path = tmp_path / "s.toml"
    path.write_text("a" + ".a" * (MAX_KEY_PARTS - 1) + " = 1\n")
    with pytest.raises(UnknownKeyError, match=r"unknown section \[a\]"):
        load_scenario(path)


@pytest.mark.parametrize("value", ['"' + "a." * 100_000 + '"', "'" + "a." * 100_000 + "'",
                                   '"""\n' + "a." * 100_000 + '"""', "'''\n" + "a." * 100_000 + "'''"],
                         ids=["basic", "literal", "multi-line basic", "multi-line literal"])
def test_dots_in_a_string_are_not_a_key(tmp_path, value):
    # The guard against long keys skips strings: the file is read, and refused only for its unknown key.
    path = tmp_path / "s.toml"
    path.write_text(f"x = {value}\n")
    with pytest.raises(UnknownKeyError, match=r"unknown section \[x\]"):
        load_scenario(path)


def test_default_scenario_with_bom_and_crlf_reads_back_exactly(tmp_path):
    path = tmp_path / "defaults.toml"
    path.write_bytes(b"\xef\xbb\xbf" + default_scenario_toml().replace("\n", "\r\n").encode())
    assert load_scenario(path) == mc.Scenario()


# ------------------------------------------------------------------------------ what a path may be
class _BadPath:
    def __fspath__(self):
        return 3


@pytest.mark.parametrize("path, shown, why", [
    (None, "None", "got type NoneType"), (False, "False", "got type bool"), (True, "True", "got type bool"),
    (0, "0", "got type int"), (3, "3", "got type int"), (1.5, "1.5", "got type float"),
    (["s.toml"], r"\['s.toml'\]", "got type list"),
    (_BadPath(), "<.*>", r"expected _BadPath.__fspath__\(\) to return str or bytes, not int"),
])
def test_load_scenario_takes_only_file_names(path, shown, why):
    # open(False) would read standard input and close it; open(3) would read file descriptor 3.
    with pytest.raises(ParameterError,
                       match=rf"^path = {shown}: must be a file name: a str, bytes or os.PathLike \({why}\)$"):
        load_scenario(path)


@pytest.mark.parametrize("path", ["s\0.toml", b"s\0.toml"], ids=["str", "bytes"])
def test_a_path_with_a_nul_byte_is_refused(path):
    with pytest.raises(ScenarioFileError, match=r"scenario file name 's\\x00.toml' contains a NUL byte"):
        load_scenario(path)


def test_paths_that_are_not_regular_files(tmp_path):
    with pytest.raises(ScenarioFileError, match=r"cannot read scenario file '.*': Is a directory"):
        load_scenario(tmp_path)
    (tmp_path / "a").symlink_to(tmp_path / "b")
    (tmp_path / "b").symlink_to(tmp_path / "a")
    with pytest.raises(ScenarioFileError, match=r"cannot read scenario file '.*a': Too many levels of symbolic links"):
        load_scenario(tmp_path / "a")


def test_a_name_that_is_not_utf8(tmp_path):
    name = os.path.join(os.fsencode(tmp_path), b"caf\xe9.toml")
    with pytest.raises(ScenarioFileError, match="cannot read scenario file '.*caf\ufffd.toml': No such file"):
        load_scenario(name)
    with open(name, "w") as fh:
        fh.write(SHORT)
    assert load_scenario(name).simulation.duration == 0.02                   # bytes
    assert load_scenario(os.fsdecode(name)).simulation.duration == 0.02      # str, with a surrogate


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="no FIFOs")
def test_a_fifo_is_read_like_a_file(tmp_path):
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)

    def write():
        with open(fifo, "w") as fh:
            fh.write(SHORT)
    writer = threading.Thread(target=write, daemon=True)
    writer.start()
    assert load_scenario(fifo).simulation.duration == 0.02
    writer.join(5)


# ------------------------------------------------------------------------------ through the command line
CLI_REFUSED = [r for r in REFUSED if r[0] in {
    "utf-16 with BOM", "utf-16-le without BOM", "latin-1 é", "random binary", "binary with NUL", "over the size limit",
    "a dotted key of 100 001 parts", "1e400"}]


def _one_line_exit_2(capsys, argv, out, message):
    status = main(argv)
    err = capsys.readouterr().err
    assert status == 2, err
    assert err.startswith("mrcontrol: error: ") and err.count("\n") == 1, err
    assert "Traceback" not in err
    assert message in err or re.search(message, err), err
    assert not os.path.exists(out)


@pytest.mark.parametrize("command", ["simulate", "diagram", "analyze"])
@pytest.mark.parametrize("content, message", [r[1:] for r in CLI_REFUSED], ids=[r[0] for r in CLI_REFUSED])
def test_commands_refuse_hostile_files_in_one_line(tmp_path, capsys, command, content, message):
    path = tmp_path / "s.toml"
    path.write_bytes(content)
    out = tmp_path / "out"
    _one_line_exit_2(capsys, [command, str(path), "--out", str(out)], out, message)


@pytest.mark.parametrize("command", ["simulate", "diagram", "analyze"])
@pytest.mark.parametrize("path, message", [
    ("/dev/zero", "is larger than"), (".", "Is a directory"), ("missing.toml", "No such file or directory"),
    ("s\0.toml", "contains a NUL byte"),
], ids=["dev-zero", "directory", "missing", "NUL"])
def test_commands_refuse_paths_that_are_not_scenario_files(tmp_path, capsys, command, path, message):
    if path == "/dev/zero" and not os.path.exists(path):
        pytest.skip("no /dev/zero")
    out = tmp_path / "out"
    _one_line_exit_2(capsys, [command, path, "--out", str(out)], out, message)


# ------------------------------------------------------------------------------ user text in figures
NAMES = ["a$b$c_^.toml", "a$\\frac$.toml", "$", "x^2_y.toml", "$\\frac{1}{0}$", "a\\$b$", "trailing\\", "é 中 😀"]


@pytest.mark.parametrize("name", NAMES)
def test_literal_text_is_shown_as_written(name):
    assert _show(literal_text(name)) == (name, False)


@settings(max_examples=200, deadline=None, derandomize=True, database=None)
@given(st.text(alphabet=st.sampled_from(list("$\\^_{}ab é%#\"'")), max_size=30))
def test_any_printable_text_is_shown_as_written(text):
    assert _show(literal_text(text)) == (text, False)


@pytest.mark.parametrize("text, shown", [
    ("caf\udce9.toml", "caf\ufffd.toml"),       # an undecodable byte of a file name: matplotlib cannot draw it
    ("a\x1bb", "a\\x1bb"), ("a\nb", "a\\nb"), ("\u202eabc", "\\u202eabc"),
])
def test_characters_that_cannot_be_printed_are_shown_escaped(text, shown):
    assert _show(literal_text(text)) == (shown, False)


@pytest.fixture(scope="module")
def short_run():
    return mc.simulate(mc.Scenario().updated({"simulation.duration": 0.02}))


@pytest.mark.parametrize("kind", ["error", "trajectory"])
@pytest.mark.parametrize("name", ["a$b$c_^.toml", "a$\\frac$.toml"])
def test_run_plot_title_is_the_file_name(short_run, tmp_path, kind, name):
    fig = plot_run(short_run, title=name, kind=kind)
    assert _show(fig._suptitle.get_text()) == (name, False)
    mc.plotting.save_figure(fig, tmp_path / "plot.png")                # no mathtext error while drawing
    assert (tmp_path / "plot.png").stat().st_size > 0


@pytest.mark.parametrize("name", ["a$b$c_^.toml", "a$\\frac$.toml", "lone$.toml"])
def test_simulate_with_a_mathtext_file_name(tmp_path, capsys, name):
    path = tmp_path / name
    path.write_text(SHORT)
    out = tmp_path / "out"
    status = main(["simulate", str(path), "--out", str(out)])
    assert status == 0, capsys.readouterr().err
    assert (out / "plot.png").stat().st_size > 0


def test_compare_filters_plot_shows_the_label_as_written():
    from mrcontrol.studies.filter_comparison import compare_filters, plot_comparison
    label = "c$\\frac$_^.toml"
    result = compare_filters(mc.Scenario().updated({"simulation.duration": 0.02}), seeds=1, label=label,
                             progress=False, placements=["none", "feedback"])
    fig = plot_comparison(result)
    ax = fig.axes[0]
    title, math = _show(ax.get_title())
    assert not math and f"scenario {label}," in title
    legend = [_show(t.get_text()) for t in ax.get_legend().get_texts()]
    assert (f"none (scenario {label})", False) in legend
    fig.canvas.draw()                                                   # no mathtext error while drawing
    import matplotlib.pyplot as plt
    plt.close(fig)


# ------------------------------------------------------------------------------ scenario_toml round trips
ROUND_TRIPS = [
    ("quotes and backslashes", {"s": {"a": 'q"uo\\te\'s'}}),
    ("newlines and tabs", {"s": {"a": "line\nbreak\r\ttab"}}),
    ("non-ASCII", {"s": {"a": "é ü 中 😀 \u2028 \x85"}}),
    ("control characters", {"s": {"a": "\x00\x01\x1b\x1f"}}),
    ("DEL", {"s": {"a": "del\x7f"}}),
    ("odd floats", {"s": {"a": 1e300, "b": -0.0, "c": math.inf, "d": -math.inf, "e": 5e-324, "f": -1e-300}}),
    ("64-bit integers", {"s": {"a": 2**63 - 1, "b": -2**63}}),
    ("odd keys", {"s": {"": 1, "a b": 2, "a\nb": 3, "a\x7fb": 4, "é": 5, "a.b": 6, '"': 7}}),
    ("odd table names", {"s\x7f": {"a": 1}, "x.y": {"b": {"c": 2}}}),
    ("nested arrays", {"s": {"a": [[1, 2], [3.5]], "b": []}}),
    ("arrays of tables", {"s": {"seg": [{"a": 1, "t": {"u": "v"}}, {"a": 2}]}}),
]


@pytest.mark.parametrize("data", [r[1] for r in ROUND_TRIPS], ids=[r[0] for r in ROUND_TRIPS])
def test_scenario_toml_round_trips(data):
    back = tomllib.loads(scenario_toml(data))
    assert repr(back) == repr(data)                  # repr: -0.0 keeps its sign
    assert scenario_toml(data).encode("utf-8")       # writable as UTF-8


def test_nan_round_trips():
    assert math.isnan(tomllib.loads(scenario_toml({"s": {"a": math.nan}}))["s"]["a"])


_deep = [1]
for _ in range(5000):
    _deep = [_deep]


@pytest.mark.parametrize("data, kwargs, message", [
    ({"s": {"a": "\ud800"}}, {}, r"s\.a = '\\ud800': holds the lone surrogate U\+D800, which TOML cannot write"),
    ({"s": {"\udce9": 1}}, {}, r"key '\\udce9' in \[s\]: holds the lone surrogate U\+DCE9"),
    ({"s": {"a": 2**63}}, {}, r"s\.a = 9223372036854775808: beyond TOML's 64-bit integers"),
    ({"s": {"a": -2**63 - 1}}, {}, r"beyond TOML's 64-bit integers"),
    ({"s": {3: 1}}, {}, r"key 3 in \[s\]: a TOML key must be a str \(got type int\)"),
    ({None: {"a": 1}}, {}, r"key None in the top level: a TOML key must be a str \(got type NoneType\)"),
    ({"s": {"a": None, "b": {1, 2}}}, {}, r"s\.b = \{1, 2\}: cannot be written as TOML \(a set\)"),
    ({"s": {"a": _deep}}, {}, r"values nested too deeply to write as TOML"),
    ("[simulation]", {}, r"scenario = '\[simulation\]': must be a Scenario or a dict of its sections \(got type str\)"),
    (None, {}, r"scenario = None: must be a Scenario or a dict"),
    ({}, {"header": "a\x00b"}, r"header = 'a\\x00b': holds '\\x00' \(U\+0000\), which a TOML comment cannot hold"),
    ({}, {"header": "\x1b[31m"}, r"holds '\\x1b' \(U\+001B\)"),
    ({}, {"header": "del\x7f"}, r"holds '\\x7f' \(U\+007F\)"),
    ({}, {"header": None}, r"header = None: must be a str"),
])
def test_scenario_toml_refuses_what_toml_cannot_hold(data, kwargs, message):
    with pytest.raises(ParameterError, match=message):
        scenario_toml(data, **kwargs)


@pytest.mark.parametrize("header, lines", [
    ("", []), ("one", ["# one"]), ("a\nb", ["# a", "# b"]), ("a\r\nb\rc\n", ["# a", "# b", "# c"]),
    ("a\n\nb", ["# a", "#", "# b"]), ("tab\there, é \u2028", ["# tab\there, é \u2028"]),
])
def test_scenario_toml_header_lines(header, lines):
    text = scenario_toml({"s": {"a": 1}}, header=header)
    assert text.split("\n")[:len(lines)] == lines
    assert tomllib.loads(text) == {"s": {"a": 1}}


@pytest.mark.parametrize("changes", [
    {"controller.Gbar": 1e-3, "sensor.amplitude": -0.0},
    {"actuator.u_max": None},
    {"simulation.duration": 0.02, "simulation.seed": 2**63 - 1},
])
def test_scenario_round_trips_through_a_file(tmp_path, changes):
    sc = mc.Scenario().updated(changes)
    path = tmp_path / "s.toml"
    path.write_text(scenario_toml(sc, header="é $x$ \"quoted\""), encoding="utf-8")
    assert load_scenario(path) == sc


def test_every_refusal_is_a_mrcontrol_error():
    assert issubclass(ScenarioFileError, MrcontrolError) and issubclass(ParameterError, MrcontrolError)


def test_compare_filters_with_a_name_that_is_not_utf8(tmp_path, capsys):
    # The label (the file's name) goes into the report and the figure: an undecodable byte shows as U+FFFD.
    path = os.path.join(os.fsencode(tmp_path), b"c$\\frac$_\xe9.toml")
    with open(path, "w") as fh:
        fh.write(SHORT)
    out = tmp_path / "out"
    status = main(["compare-filters", os.fsdecode(path), "--seeds", "1", "--quiet", "--out", str(out)])
    assert status == 0, capsys.readouterr().err
    assert "scenario c$\\frac$_\ufffd.toml" in next(out.glob("*.md")).read_text(encoding="utf-8")
