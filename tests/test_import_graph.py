"""The package's import graph has no cycle: no two modules import each other, directly or through
others, counting the imports inside functions (a lazy import hides a cycle; it does not remove it).

The graph is read with :mod:`ast` from the source files (nothing is imported): an edge A → B for each
``import`` or ``from ... import`` in A that names module B of the package (``from . import x`` names
the submodule ``x`` when there is one). A submodule's implicit import of its package is not an edge.

A few edges outside the batched runner still close cycles; they are listed in :data:`KNOWN_EDGES`,
each with the cycle it closes, and left out of the check until their owners remove them. The
runner's own modules are in no cycle at all (:func:`test_the_runner_is_in_no_cycle`).
"""

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parent.parent / "mrcontrol"

#: (importer, imported) → why it is still there. Each closes a cycle; remove an entry with its edge.
KNOWN_EDGES = {
}

def _modules(package=PACKAGE):
    """Dotted module name → (path, whether it is a package's ``__init__``)."""
    out = {}
    for path in package.rglob("*.py"):
        parts = list(path.relative_to(package.parent).with_suffix("").parts)
        init = parts[-1] == "__init__"
        out[".".join(parts[:-1] if init else parts)] = (path, init)
    return out


def _edges(modules):
    """Module → {module it imports: first line number}, imports inside functions included."""
    edges = {}
    for name, (path, init) in modules.items():
        base = name.split(".") if init else name.split(".")[:-1]
        found = edges.setdefault(name, {})
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                stem = ".".join(base[:len(base) - node.level + 1] + [node.module or ""]).strip(".") \
                    if node.level else node.module or ""
                targets = [f"{stem}.{a.name}" if f"{stem}.{a.name}" in modules else stem for a in node.names]
            else:
                continue
            for target in targets:
                while target and target not in modules:       # mrcontrol.x.name → mrcontrol.x
                    target = target.rpartition(".")[0]
                if target and target != name:
                    found.setdefault(target, node.lineno)
    return edges


def cycles(edges):
    """The strongly connected components of more than one module, each sorted (Tarjan's algorithm,
    iterative)."""
    index, low, stack, on_stack, out = {}, {}, [], set(), []
    for root in sorted(edges):
        if root in index:
            continue
        work = [(root, iter(sorted(edges[root])))]
        index[root] = low[root] = len(index)
        stack.append(root)
        on_stack.add(root)
        while work:
            v, children = work[-1]
            w = next(children, None)
            if w is not None:
                if w not in index:
                    index[w] = low[w] = len(index)
                    stack.append(w)
                    on_stack.add(w)
                    work.append((w, iter(sorted(edges.get(w, ())))))
                elif w in on_stack:
                    low[v] = min(low[v], index[w])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[v])
            if low[v] == index[v]:
                comp = []
                while True:
                    w = stack.pop()
                    on_stack.discard(w)
                    comp.append(w)
                    if w == v:
                        break
                if len(comp) > 1:
                    out.append(sorted(comp))
    return sorted(out)


def _describe(comp, edges, modules):
    lines = []
    for a in comp:
        for b, line in sorted(edges[a].items()):
            if b in comp:
                lines.append(f"  {a} → {b} ({modules[a][0].relative_to(PACKAGE.parent)}:{line})")
    return "\n".join(lines)


def _without_known(edges):
    return {a: {b: n for b, n in bs.items() if (a, b) not in KNOWN_EDGES} for a, bs in edges.items()}


MODULES = _modules()
EDGES = _edges(MODULES)


def test_no_module_is_in_an_import_cycle_but_through_a_known_edge():
    found = cycles(_without_known(EDGES))
    assert not found, "import cycles (break one edge of each, or list it in KNOWN_EDGES):\n" + "\n".join(
        _describe(c, EDGES, MODULES) for c in found)


#: The batched runner's modules.
RUNNER = ("mrcontrol.engine", "mrcontrol.members", "mrcontrol.records", "mrcontrol.scheduling",
          "mrcontrol.batch", "mrcontrol.single_run")


def _reaches(edges, start):
    seen, todo = set(), [start]
    while todo:
        for b in edges[todo.pop()]:
            if b not in seen:
                seen.add(b)
                todo.append(b)
    return seen


@pytest.mark.parametrize("module", RUNNER)
def test_the_runner_is_in_no_cycle(module):
    # known edges or not: no module the runner's module imports (directly or not) imports it back,
    # but through the package itself (mrcontrol/__init__.py imports batch; diagram → mrcontrol is known)
    edges = {a: {b for b in bs if b != "mrcontrol"} for a, bs in EDGES.items()}
    back = sorted(m for m in _reaches(edges, module) if module in _reaches(edges, m))
    assert not back, f"{module} is in a cycle with {back}"


def test_single_run_and_batch_do_not_import_each_other():
    # the cycle of issue 23: simulation (now single_run) imported batch.loop_response in a function, batch it
    assert "mrcontrol.batch" not in EDGES["mrcontrol.single_run"]
    assert {"mrcontrol.engine", "mrcontrol.single_run"} <= set(EDGES["mrcontrol.batch"])
    assert "mrcontrol.engine" in EDGES["mrcontrol.single_run"]


@pytest.mark.parametrize("module", ["mrcontrol.engine", "mrcontrol.members", "mrcontrol.records",
                                    "mrcontrol.scheduling"])
def test_the_engine_imports_neither_of_its_front_ends(module):
    assert not {"mrcontrol.batch", "mrcontrol.single_run"} & set(EDGES[module]), EDGES[module]


@pytest.mark.parametrize(("sources", "want"), [
    ({"a": ["b"], "b": ["a"], "c": ["a"]}, [["a", "b"]]),
    ({"a": ["b"], "b": ["c"], "c": ["a"], "d": []}, [["a", "b", "c"]]),
    ({"a": ["b"], "b": [], "c": ["b"]}, []),
    ({"a": ["b"], "b": ["a"], "c": ["d"], "d": ["c"]}, [["a", "b"], ["c", "d"]]),
])
def test_the_cycle_finder_finds_cycles_and_nothing_else(sources, want):
    assert cycles({k: dict.fromkeys(v, 1) for k, v in sources.items()}) == want


def test_a_lazy_import_is_an_edge(tmp_path):
    pkg = tmp_path / "mrcontrol"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "a.py").write_text("from .b import f\n")
    (pkg / "b.py").write_text("def f():\n    from . import a\n    from .a import g\n")
    modules = _modules(pkg)
    edges = _edges(modules)
    assert edges["mrcontrol.b"] == {"mrcontrol.a": 2} and cycles(edges) == [["mrcontrol.a", "mrcontrol.b"]]
