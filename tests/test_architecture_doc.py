"""docs/architecture.md names every module of the package, and every path it names exists."""

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
DOC = (ROOT / "docs" / "architecture.md").read_text(encoding="utf-8")


def test_every_path_the_map_names_exists():
    paths = set(re.findall(r"`(mrcontrol/[\w/]+\.py)`", DOC))
    assert len(paths) > 30
    missing = sorted(p for p in paths if not (ROOT / p).is_file())
    assert not missing, missing


def test_every_module_of_the_package_is_on_the_map():
    shims = {"mrcontrol/blocks/filters.py", "mrcontrol/studies/linear_analysis.py"}     # named as re-exports
    cited = re.findall(r"`([\w/]+\.py)`", DOC)
    named = set(cited) | {Path(c).name for c in cited}
    for path in sorted((ROOT / "mrcontrol").rglob("*.py")):
        rel = path.relative_to(ROOT).as_posix()
        if path.name == "__init__.py" or path.name == "__main__.py" or rel in shims:
            continue
        if path.name.startswith("_") and path.name != "_layout.py":
            continue                                  # private helpers: checks, formatting, pools, seeds
        assert rel in named or path.name in named, f"{rel} is not on docs/architecture.md's map"
    for shim in shims:
        assert Path(shim).stem in DOC
