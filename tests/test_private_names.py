"""No module of the package imports another module's private name (``from .x import _y``): what crosses
modules has a public name. Private *modules* (``_io``, ``_validate``, ``studies._seeds``) are the package's
own helpers and may be imported; their public names are what others use."""

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parent.parent / "mrcontrol"
MODULES = {p.relative_to(PACKAGE.parent).with_suffix("").as_posix().replace("/", ".") for p in PACKAGE.rglob("*.py")}


def _private_imports(path, package=PACKAGE, modules=MODULES):
    base = path.relative_to(package.parent).with_suffix("").parts
    base = list(base if path.name == "__init__.py" else base[:-1])
    found = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if not isinstance(node, ast.ImportFrom) or not (node.level or (node.module or "").startswith("mrcontrol")):
            continue
        stem = ".".join(base[:len(base) - node.level + 1] + ([node.module] if node.module else [])) \
            if node.level else node.module
        for alias in node.names:
            private = alias.name.startswith("_") and not alias.name.startswith("__")
            if private and f"{stem}.{alias.name}" not in modules:         # a private name, not a submodule
                found.append(f"{path.relative_to(package.parent).as_posix()}:{node.lineno}: {stem}.{alias.name}")
    return found


def test_no_module_imports_a_private_name_of_another():
    found = [f for path in sorted(PACKAGE.rglob("*.py")) for f in _private_imports(path)]
    assert found == []


def test_the_check_sees_a_private_import(tmp_path):
    probe = tmp_path / "mrcontrol" / "blocks" / "plant.py"
    probe.parent.mkdir(parents=True)
    probe.write_text("from .physics import _hidden\nfrom . import kernel\nfrom .. import _io\n")
    modules = {"mrcontrol", "mrcontrol._io", "mrcontrol.blocks", "mrcontrol.blocks.kernel", "mrcontrol.blocks.physics",
               "mrcontrol.blocks.plant"}
    assert _private_imports(probe, tmp_path / "mrcontrol", modules) == [
        "mrcontrol/blocks/plant.py:1: mrcontrol.blocks.physics._hidden"]
