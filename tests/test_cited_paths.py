"""Every file of the repository that the package's docstrings, the README or docs/ cite exists (a docstring
once cited ``tests/test_engines.py``, which never did)."""

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
CITED = re.compile(r"\b((?:tests|benchmarks|examples|mrcontrol|docs)/[\w/.-]+\.(?:py|md|toml|json|svg|ipynb|mmd))\b")
SOURCES = sorted([*(ROOT / "mrcontrol").rglob("*.py"), ROOT / "README.md", ROOT / "CHANGELOG.md",
                  *(ROOT / "docs").glob("*.md")])


@pytest.mark.parametrize("source", SOURCES, ids=lambda p: p.relative_to(ROOT).as_posix())
def test_every_cited_file_exists(source):
    cited = set(CITED.findall(source.read_text(encoding="utf-8")))
    missing = sorted(c for c in cited if not (ROOT / c).exists())
    assert not missing, f"{source.relative_to(ROOT)} cites {missing}"


def test_the_pattern_finds_a_citation():
    assert CITED.findall("checked by ``tests/test_engines.py`` and docs/fig-3-1.svg.") == [
        "tests/test_engines.py", "docs/fig-3-1.svg"]
