"""A fuzzer over files: scenario files of any bytes, and output folders of every awkward kind.

Scenario files. Hypothesis draws bytes and text (written as UTF-8, UTF-16 or Latin-1), and a list of
crafted contents adds what a user meets (a UTF-16 file from an editor, Latin-1, a byte-order mark, NUL
bytes, a line of a megabyte, nesting too deep, a number too long). Each is read by ``load_scenario``
(a Scenario or a MrcontrolError) and by ``mrcontrol simulate``, ``diagram`` and ``analyze`` in this
process: exit 0 with every output written, or exit 2 with exactly one stderr line starting
``mrcontrol: error: `` and no output folder. ``analyze`` costs about 30 s on a valid scenario, so it
is run on the files that are refused (the hostile ones); a file that loads is run by ``simulate`` if it
is short (else by ``diagram``).

Output folders. ``--out`` as an existing file, a folder holding a folder named like an output
(``plot.png/``), a dangling symlink, a symlink loop, a read-only folder, a path under a file, a name that
is not UTF-8, a missing chain of parents. After each run either every output is there and new (exit 0),
or none is and the place is as it was (exit 2); never a ``.tmp-*`` left, never a parent folder made for a
refused scenario.
"""

import contextlib
import io
import os
import shutil
import stat
import tempfile
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from test_fuzz_scenario import time_limit

import mrcontrol as mc
from mrcontrol.cli import main

FUZZ = settings(derandomize=True, deadline=None, database=None, max_examples=30, report_multiple_bugs=False,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                       HealthCheck.function_scoped_fixture])
SECONDS = 60
OUTPUTS = {"simulate": {"metrics.json", "plot.png", "timeseries.csv"},
           "diagram": {"diagram.dot", "diagram.mmd", "diagram.svg"},
           "analyze": {"analysis.json", "analysis.md", "bode.png", "desired_dynamics.png", "noise_paths.png",
                       "stability.png"}}
SHORT = "[simulation]\nduration = 0.02\n"


def cli(*argv):
    """``main(argv)`` in this process: (exit status, stdout, stderr). Standard output and error are
    strict UTF-8 streams, as on a UTF-8 terminal (a name that is not UTF-8 must still print)."""
    out = io.TextIOWrapper(io.BytesIO(), encoding="utf-8", write_through=True)
    err = io.TextIOWrapper(io.BytesIO(), encoding="utf-8", write_through=True)
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err), time_limit(SECONDS):
        rc = main([os.fsdecode(a) if isinstance(a, bytes) else str(a) for a in argv])
    return rc, out.buffer.getvalue().decode("utf-8"), err.buffer.getvalue().decode("utf-8")


def one_error_line(err):
    lines = err.splitlines()
    return len(lines) == 1 and lines[0].startswith("mrcontrol: error: ")


def stray_temporaries(root):
    return [os.path.join(d, n) for d, dirs, files in os.walk(root) for n in dirs + files if n.startswith(".tmp-")]


def load(path):
    try:
        return mc.load_scenario(path)
    except mc.MrcontrolError as exc:
        assert "\n" not in str(exc).strip(), repr(exc)
        return None


def check_command(command, scenario, root, *extra):
    """Run ``command scenario --out root/out``; check the one-or-the-other ending. Returns the status."""
    out = Path(root) / "out"
    rc, stdout, err = cli(command, scenario, "--out", out, *extra)
    assert rc in (0, 2), f"{command}: exit {rc}\nstderr: {err}"
    if rc == 2:
        assert one_error_line(err), f"{command}: stderr {err!r}"
        assert not out.exists(), f"{command}: refused, but made {sorted(os.listdir(out))}"
    else:
        assert err == "" or "Warning" in err, f"{command}: exit 0 with stderr {err!r}"
        assert set(os.listdir(out)) == OUTPUTS[command], f"{command}: {sorted(os.listdir(out))}"
    assert not stray_temporaries(root), stray_temporaries(root)
    return rc


def check_file(content, root, name="scenario.toml"):
    """Write ``content`` (bytes) as a scenario file and read it every way."""
    path = os.path.join(os.fsencode(root), os.fsencode(name))
    with open(path, "wb") as f:
        f.write(content)
    scenario = load(path)
    assert scenario is None or isinstance(scenario, mc.Scenario)
    if scenario is None:
        for command, extra in (("simulate", ()), ("diagram", ()), ("analyze", ("--seeds", "1", "--quiet"))):
            assert check_command(command, path, root, *extra) == 2, f"{command} ran a file load_scenario refused"
            shutil_rmtree(Path(root) / "out")
        return None
    command = "simulate" if scenario.simulation.n_steps <= 50 else "diagram"     # a run of a few periods
    assert check_command(command, path, root) == 0, f"{command} refused a file load_scenario read"
    shutil_rmtree(Path(root) / "out")
    return scenario


def shutil_rmtree(path):
    shutil.rmtree(path, ignore_errors=True)


# ------------------------------------------------------------------------------------ scenario files
ENCODINGS = ["utf-8", "utf-16", "utf-16-le", "utf-16-be", "utf-32", "latin-1", "utf-8-sig", "cp1252"]
toml_ish = st.text(alphabet=st.sampled_from(list("[]{}=.,\"'#\n \t0123456789eE+-_abcdinfnatrue") +
                                            ["é", "\x00", "\ufeff", "\udcff", "ÿ", "\u2028"]), max_size=60)


@st.composite
def file_contents(draw):
    kind = draw(st.integers(0, 3))
    if kind == 0:
        return draw(st.binary(max_size=200))
    text = draw(st.one_of(toml_ish, st.text(max_size=40), st.just(SHORT)))
    if kind == 1:
        text = SHORT + text if draw(st.booleans()) else text + "\n" + SHORT
    encoding = draw(st.sampled_from(ENCODINGS))
    return text.encode(encoding, errors="surrogateescape" if encoding == "utf-8" else "replace")


COUNTS = {"loaded": 0, "refused": 0}


@FUZZ
@given(file_contents())
def test_any_bytes_as_a_scenario_file(content):
    with tempfile.TemporaryDirectory() as root:
        COUNTS["refused" if check_file(content, root) is None else "loaded"] += 1


CRAFTED = {
    "utf-16 with BOM": SHORT.encode("utf-16"),
    "utf-16-be without BOM": SHORT.encode("utf-16-be"),
    "utf-32": SHORT.encode("utf-32"),
    "latin-1 comment": ("# vitesse du fluide, réglée\n" + SHORT).encode("latin-1"),
    "cp1252 quotes": ("# \u201cthesis\u201d\n" + SHORT).encode("cp1252"),
    "utf-8 BOM": b"\xef\xbb\xbf" + SHORT.encode(),
    "two BOMs": b"\xef\xbb\xbf\xef\xbb\xbf" + SHORT.encode(),
    "NUL in a table name": b"[simulation\x00]\nduration = 0.02\n",
    "NUL after a value": b"[simulation]\nduration = 0.02\x00\n",
    "only NULs": b"\x00" * 64,
    "a line over the size limit": b"#" + b"x" * (2**20 + 10) + b"\n",
    "a long comment line within the limit": SHORT.encode() + b"#" + b"x" * 500_000 + b"\n",
    "nesting too deep": b"a = " + b"[" * 100_000,
    "inline tables too deep": b"a = " + b"{b = " * 50_000,
    "a number of 5000 digits": b"[simulation]\nseed = " + b"9" * 5000 + b"\n",
    "1e400": b"[simulation]\nduration = 1e400\n",
    "a lone surrogate's bytes": b"[simulation]\n# \xed\xa0\x80\nduration = 0.02\n",
    "overlong UTF-8": b"[simulation]\n# \xc0\xaf\nduration = 0.02\n",
    "CR line ends": SHORT.replace("\n", "\r").encode(),
    "CRLF line ends": SHORT.replace("\n", "\r\n").encode(),
    "a PNG header": b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR",
    "gzip": b"\x1f\x8b\x08\x00" + bytes(range(40)),
    "empty": b"",
    "whitespace": b" \n\t\n",
}


@pytest.mark.parametrize("content", list(CRAFTED.values()), ids=list(CRAFTED))
def test_crafted_scenario_files(content, tmp_path):
    check_file(content, tmp_path)


@pytest.mark.parametrize("name", ["plot$x^2$.toml", "a$.toml", "$\\frac{1}{0}$.toml", "under_score%%.toml",
                                  b"caf\xe9.toml", "tab\tname.toml", "new\nline.toml"],
                         ids=["mathtext", "one-dollar", "frac", "percent", "latin-1-name", "tab", "newline"])
def test_scenario_file_names_that_are_not_plain(name, tmp_path):
    # The file's name goes into the plot's title and the printed line.
    assert check_file(SHORT.encode(), tmp_path, name) is not None


@pytest.mark.parametrize("path", [os.devnull, "/dev/zero", "/", "/proc/self/mem", "/nonexistent/s.toml", ""],
                         ids=["devnull", "zero", "root", "mem", "missing", "empty-name"])
def test_scenario_paths_that_are_not_files(path, tmp_path):
    got = load(path)
    assert got is None or isinstance(got, mc.Scenario)
    if got is None:
        for command in ("simulate", "diagram"):
            assert check_command(command, path, tmp_path) == 2


def test_the_file_fuzzer_reached_both_endings():
    # Runs after the fuzzer (pytest keeps the file's order): both kinds of file must have been drawn.
    if sum(COUNTS.values()) < FUZZ.max_examples:
        pytest.skip("the fuzzer did not run in this session (run the whole file)")
    print(f"file fuzzer: {COUNTS['loaded']} files loaded, {COUNTS['refused']} refused")
    assert COUNTS["loaded"] >= 3 and COUNTS["refused"] >= 10, COUNTS


# ------------------------------------------------------------------------------------- output folders
def snapshot(root):
    """Every entry under ``root`` (links not followed): relative path → (kind, content or target, mode)."""
    out = {}
    root = os.fsencode(root)
    for d, dirs, files in os.walk(root, followlinks=False):
        for n in dirs + files:
            p = os.path.join(d, n)
            info = os.lstat(p)
            rel = os.path.relpath(p, root)
            if stat.S_ISLNK(info.st_mode):
                out[rel] = ("link", os.readlink(p), None)
            elif stat.S_ISDIR(info.st_mode):
                out[rel] = ("dir", None, stat.S_IMODE(info.st_mode))
            else:
                with open(p, "rb") as f:
                    out[rel] = ("file", f.read(), stat.S_IMODE(info.st_mode))
    return out


def _existing_file(root):
    (root / "plot.png").write_bytes(b"OLD")
    return root / "plot.png"


def _folder_with_output_named_folder(root):
    out = root / "run"
    out.mkdir()
    for name in OUTPUTS["simulate"] - {"plot.png"}:
        (out / name).write_bytes(b"OLD")
    (out / "plot.png").mkdir()
    (out / "plot.png" / "keep.txt").write_bytes(b"OLD")
    return out


def _old_outputs(root):
    out = root / "run"
    out.mkdir()
    for name in OUTPUTS["simulate"]:
        (out / name).write_bytes(b"OLD")
    (out / "notes.txt").write_bytes(b"mine")
    return out


def _dangling_symlink(root):
    (root / "run").symlink_to(root / "gone" / "target")
    return root / "run"


def _dangling_symlink_to_a_sibling(root):
    (root / "run").symlink_to("target")
    return root / "run"


def _symlink_loop(root):
    (root / "a").symlink_to(root / "b")
    (root / "b").symlink_to(root / "a")
    return root / "a"


def _symlink_to_a_file(root):
    (root / "file.txt").write_bytes(b"OLD")
    (root / "run").symlink_to(root / "file.txt")
    return root / "run"


def _read_only_folder(root):
    out = root / "ro"
    out.mkdir()
    (out / "metrics.json").write_bytes(b"OLD")
    out.chmod(0o555)
    return out


def _under_a_read_only_folder(root):
    (root / "ro").mkdir()
    (root / "ro").chmod(0o555)
    return root / "ro" / "run"


def _under_a_file(root):
    (root / "file.txt").write_bytes(b"OLD")
    return root / "file.txt" / "run"


def _not_utf8_name(root):
    return os.path.join(os.fsencode(root), b"run-\xff\xfe")


def _missing_parents(root):
    return root / "a" / "b" / "c"


def _name_too_long(root):
    return root / ("x" * 300)


OUT_CASES = {
    "an existing file": _existing_file,
    "a folder holding plot.png/": _folder_with_output_named_folder,
    "old outputs": _old_outputs,
    "a dangling symlink": _dangling_symlink,
    "a dangling relative symlink": _dangling_symlink_to_a_sibling,
    "a symlink loop": _symlink_loop,
    "a symlink to a file": _symlink_to_a_file,
    "a read-only folder": _read_only_folder,
    "under a read-only folder": _under_a_read_only_folder,
    "under a file": _under_a_file,
    "a name that is not UTF-8": _not_utf8_name,
    "missing parents": _missing_parents,
    "a name too long": _name_too_long,
}


@pytest.fixture
def place(tmp_path):
    root = tmp_path / "place"
    root.mkdir()
    yield root
    for d, dirs, _ in os.walk(root):                      # let pytest remove what the case made read-only
        for n in dirs:
            if not os.path.islink(os.path.join(d, n)):
                os.chmod(os.path.join(d, n), 0o755)


@pytest.mark.parametrize("make", list(OUT_CASES.values()), ids=list(OUT_CASES))
def test_output_folder_cases(make, place, tmp_path):
    scenario = tmp_path / "short.toml"
    scenario.write_text(SHORT, encoding="utf-8")
    out = make(place)
    before = snapshot(place)
    rc, stdout, err = cli("simulate", scenario, "--out", out)
    assert rc in (0, 2), f"exit {rc}: {err}"
    assert not stray_temporaries(place), stray_temporaries(place)
    if rc == 2:
        assert one_error_line(err), repr(err)
        assert snapshot(place) == before, "refused, but the place changed"
        return
    assert err == "", repr(err)
    real = os.fsdecode(os.path.realpath(out))      # a bytes --out (a name that is not UTF-8) lists as str
    assert OUTPUTS["simulate"] <= set(os.listdir(real)), sorted(os.listdir(real))
    for name in OUTPUTS["simulate"]:
        with open(os.path.join(real, name), "rb") as f:
            assert f.read() != b"OLD", f"{name} is the old file"
    assert "-> " in stdout


@pytest.mark.parametrize("make", list(OUT_CASES.values()), ids=list(OUT_CASES))
def test_a_refused_scenario_leaves_every_output_place_alone(make, place, tmp_path):
    scenario = tmp_path / "bad.toml"
    scenario.write_bytes(b"[simulation]\nduration = -1\n")
    out = make(place)
    before = snapshot(place)
    rc, _, err = cli("simulate", scenario, "--out", out)
    assert rc == 2 and one_error_line(err), (rc, err)
    assert snapshot(place) == before, "a refused scenario changed the output place"
