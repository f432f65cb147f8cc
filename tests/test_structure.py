"""The package's shape, read from its source with `ast` (nothing is imported or run):

- imports only point down the layers, model → solve → analysis → sweeps / optimise → plots
  → the package root → cli, with leaf modules (`version`, `files`, `warn`) that import nothing of
  jaxdrill; every import counts, also one inside a function;
- no import circles between modules;
- no function longer than `MAX_FUNCTION_LINES` lines (its docstring included).

A failure names the offending edge, circle or function.
"""

from __future__ import annotations

import ast
import pathlib

ROOT = pathlib.Path(__file__).resolve().parents[1] / "jaxdrill"
MAX_FUNCTION_LINES = 80

# Layer of each top-level part of the package: an import may go to the same or a lower
# number only, and never sideways between the two parts of layer 3.
LAYERS = {
    "version": 0, "files": 0, "warn": 0,
    "model": 1, "solve": 2, "analysis": 3, "sweeps": 4, "optimise": 4, "plots": 5,
    "": 6,  # the package root (jaxdrill/__init__.py): it re-exports the public API
    "cli": 7, "__main__": 8,
}


def _module_name(path: pathlib.Path) -> str:
    rel = path.relative_to(ROOT.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _modules() -> dict[str, pathlib.Path]:
    return {_module_name(p): p for p in ROOT.rglob("*.py")}


def _resolve(module: str, is_package: bool, node: ast.ImportFrom) -> str:
    """The absolute module of a `from ... import` (relative imports resolved)."""
    if node.level == 0:
        return node.module or ""
    base = module.split(".") if is_package else module.split(".")[:-1]
    base = base[: len(base) - (node.level - 1)]
    return ".".join(base + ([node.module] if node.module else []))


def import_graph() -> dict[str, set[str]]:
    """module -> the jaxdrill modules it imports (anywhere in its source)."""
    mods = _modules()
    graph: dict[str, set[str]] = {}
    for name, path in mods.items():
        tree = ast.parse(path.read_text(), filename=str(path))
        out = set()
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = _resolve(name, path.name == "__init__.py", node)
                # `from pkg import sub` imports the submodule pkg.sub where there is one
                targets = [f"{base}.{a.name}" if f"{base}.{a.name}" in mods else base for a in node.names]
            else:
                continue
            for t in targets:
                if t == "jaxdrill" or t.startswith("jaxdrill."):
                    while t not in mods:  # `import jaxdrill.x.y` names a module; attributes stop at it
                        t = t.rpartition(".")[0]
                    if t != name:
                        out.add(t)
        graph[name] = out
    return graph


def layer(module: str) -> int:
    parts = module.split(".")
    return LAYERS[parts[1] if len(parts) > 1 else ""]


def test_every_part_of_the_package_has_a_layer():
    missing = sorted({m.split(".")[1] for m in _modules() if "." in m} - set(LAYERS))
    assert not missing, f"give these parts of jaxdrill a layer in LAYERS: {missing}"


def test_imports_only_point_down():
    upward = []
    for src, targets in import_graph().items():
        for dst in sorted(targets):
            a, b = layer(src), layer(dst)
            sideways = a == b and src.split(".")[1:2] != dst.split(".")[1:2] and a not in (0,)
            if b > a or sideways:
                upward.append(f"{src} (layer {a}) imports {dst} (layer {b})")
    assert not upward, "imports that run up or sideways:\n" + "\n".join(upward)


def _circles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    index, low, stack, on, out = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_no_import_circles():
    circles = _circles(import_graph())
    assert not circles, "import circles:\n" + "\n".join(" -> ".join(c) for c in circles)


def test_the_checks_see_a_circle_and_an_upward_edge():
    # The graph reader itself: a made-up graph with one circle, and the real graph's edges
    # are found (the package root imports the model, the CLI imports the root).
    assert _circles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    g = import_graph()
    assert "jaxdrill.model.params" in g["jaxdrill"]
    assert layer("jaxdrill.cli.sweep") > layer("jaxdrill") > layer("jaxdrill.plots.maps")


def long_functions(source: str, limit: int = MAX_FUNCTION_LINES) -> list[tuple[str, int, int]]:
    """(name, first line, length) of every function of `source` longer than `limit` lines,
    counted from its `def` to its last line (docstring and nested functions included)."""
    out = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            n = node.end_lineno - node.lineno + 1
            if n > limit:
                out.append((node.name, node.lineno, n))
    return out


def test_no_function_is_longer_than_the_limit():
    long = [f"{path.relative_to(ROOT.parent)}:{line} {name}: {n} lines"
            for path in sorted(ROOT.rglob("*.py")) for name, line, n in long_functions(path.read_text())]
    assert not long, f"functions over {MAX_FUNCTION_LINES} lines (docstring included):\n" + "\n".join(long)


def test_the_length_check_counts_docstrings_and_nested_functions():
    body = "\n".join(f"    x{i} = {i}" for i in range(MAX_FUNCTION_LINES - 4))
    ok = f'def f():\n    """doc"""\n{body}\n    def g():\n        pass\n'  # exactly the limit
    assert long_functions(ok) == []
    assert long_functions(ok + "    return g\n") == [("f", 1, MAX_FUNCTION_LINES + 1)]
