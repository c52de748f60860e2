"""docs/thesis-readings.md is the one place the project explains how it reads the thesis.

Pure text checks, no imports of the package:

* every citation "reading N" / "readings N, M and K" in the package, the README, the docs, the examples,
  the benchmarks and the tests names a reading that docs/thesis-readings.md defines with a heading
  ``## Reading N: <title>``;
* no file points a reader to documents outside the repository (the thesis's errata and results files
  that the project was built from, or a sibling ``shared`` folder);
* the headings are numbered 1, 2, 3, … without gaps or repeats.

The forbidden spellings are assembled from pieces below, so this file does not match itself.
"""

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
READINGS = ROOT / "docs" / "thesis-readings.md"
THIS_FILE = Path(__file__).resolve()

# Files that may cite readings (and must not cite outside documents).
CITING_GLOBS = (
    ("mrcontrol", "**/*.py"),
    ("mrcontrol/data", "*.json"),
    (".", "README.md"),
    ("docs", "*.md"),
    ("examples", "**/*.py"),
    ("benchmarks", "**/*.py"),
    ("tests", "**/*.py"),
)

HEADING = re.compile(r"^## Reading (\d+): \S")
# Anything that looks like a reading heading at all, to catch malformed ones ("## Reading 3 -", "### Reading").
HEADING_LIKE = re.compile(r"^#+\s*readings?\b", re.IGNORECASE)

# A reading number: digits not continued by more digits, or by "-3", ".5" (an equation or a value).
_NUM = r"\d+(?!\d|[-–.]\d)"
CITATION = re.compile(
    rf"\breadings?\s+({_NUM}(?:\s*,\s*(?:and\s+)?{_NUM}|\s+and\s+{_NUM})*)", re.IGNORECASE)
NUMBER = re.compile(r"\d+")
# "reading 6-8" is not an accepted form (it reads like an equation number): list the readings instead.
RANGE = re.compile(r"\breadings?\s+\d+\s*[-–]\s*\d+", re.IGNORECASE)

# Pointers to documents a reader of the repository cannot open.
_MD = "." + "md"
FORBIDDEN = (
    ("the errata file", re.compile(re.escape("ERRATA" + _MD), re.IGNORECASE)),
    ("the reported-results file", re.compile(re.escape("reported" + "-" + "results" + _MD), re.IGNORECASE)),
    ("an errata number", re.compile(r"\b" + "err" + r"ata\s+\d", re.IGNORECASE)),
    ("a sibling shared folder", re.compile(re.escape(".." + "/" + "shared"))),
    ("the shared thesis folder", re.compile(re.escape("shared" + "/" + "thesis"))),
)


def _files():
    seen = set()
    for folder, pattern in CITING_GLOBS:
        base = ROOT / folder
        if not base.is_dir():
            continue
        for path in sorted(base.glob(pattern)):
            parts = set(path.relative_to(ROOT).parts)
            if not path.is_file() or "__pycache__" in parts or any(p.endswith(".egg-info") for p in parts):
                continue
            resolved = path.resolve()
            if resolved == THIS_FILE or resolved in seen:
                continue
            seen.add(resolved)
            yield path


def _lines(path):
    for number, line in enumerate(path.read_text(encoding="utf-8").splitlines(), start=1):
        yield number, line


def _where(path, number, line):
    return f"{path.relative_to(ROOT)}:{number}: {line.strip()}"


def _headings():
    """[(reading number, line number)] of docs/thesis-readings.md, and its malformed heading lines."""
    found, malformed = [], []
    for number, line in _lines(READINGS):
        m = HEADING.match(line)
        if m:
            found.append((int(m.group(1)), number))
        elif HEADING_LIKE.match(line):
            malformed.append(_where(READINGS, number, line))
    return found, malformed


def test_readings_document_exists():
    assert READINGS.is_file(), f"{READINGS.relative_to(ROOT)} is missing"


def test_every_cited_reading_is_defined():
    defined = {n for n, _ in _headings()[0]}
    bad = []
    for path in _files():
        for number, line in _lines(path):
            for m in RANGE.finditer(line):
                bad.append(f"{_where(path, number, line)}  <- {m.group(0)!r}: a range is not accepted, "
                           "list the readings (\"readings 6, 7 and 8\")")
            for m in CITATION.finditer(line):
                missing = [int(n) for n in NUMBER.findall(m.group(1)) if int(n) not in defined]
                if missing:
                    bad.append(f"{_where(path, number, line)}  <- reading {', '.join(map(str, missing))} "
                               f"is not defined in {READINGS.relative_to(ROOT)}")
    assert not bad, "citations of undefined readings:\n" + "\n".join(bad)


def test_no_citation_of_documents_outside_the_repository():
    bad = []
    for path in _files():
        for number, line in _lines(path):
            for what, pattern in FORBIDDEN:
                if pattern.search(line):
                    bad.append(f"{_where(path, number, line)}  <- {what}")
    assert not bad, ("these lines point to documents outside the repository; cite docs/thesis-readings.md "
                     "(\"reading N\") instead:\n" + "\n".join(bad))


def test_headings_are_numbered_without_gaps_or_repeats():
    found, malformed = _headings()
    assert not malformed, "headings must read '## Reading N: <title>':\n" + "\n".join(malformed)
    numbers = [n for n, _ in found]
    assert numbers, "no '## Reading N: <title>' heading found"
    assert numbers == list(range(1, len(numbers) + 1)), (
        "readings must be numbered 1, 2, 3, ... in order, without gaps or repeats; found "
        + ", ".join(f"{n} (line {line})" for n, line in found))


@pytest.mark.parametrize("text, cited", [
    ("(reading 6)", [6]),
    ("Reading 12: the TDC anti-windup", [12]),
    ("readings 4, 6, 7, 9, 11, 12", [4, 6, 7, 9, 11, 12]),
    ("readings 3 and 18", [3, 18]),
    ("readings 1, 2, and 3", [1, 2, 3]),
    ("READINGS 10, 11 and 12.", [10, 11, 12]),
    ("the reading that reproduces", []),
    ("reading 5, eq. 3-13", [5]),
])
def test_citation_forms(text, cited):
    got = [int(n) for m in CITATION.finditer(text) for n in NUMBER.findall(m.group(1))]
    assert got == cited


def test_range_form_is_flagged():
    assert RANGE.search("readings 6-8") and RANGE.search("reading 3 – 5")
    assert not RANGE.search("readings 6, 7 and 8")


def test_forbidden_patterns_match_what_they_should():
    samples = {
        "the errata file": "read with " + "ERRATA" + ".md",
        "the reported-results file": "see reported" + "-results.md",
        "an errata number": "(Err" + "ata 8)",
        "a sibling shared folder": "../" + "shared/thesis",
        "the shared thesis folder": "/elsewhere/" + "shared/thesis/x",
    }
    for what, pattern in FORBIDDEN:
        assert pattern.search(samples[what]), what
    assert not any(p.search("read with the readings; errata_1 is a name") for _, p in FORBIDDEN[2:3])
