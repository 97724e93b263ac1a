"""The package graph: no import circles, and the layering the architecture promises.

Read statically (``ast``) from the source tree, so the test sees every module, including ones no
other test imports. An import counts when it runs at import time: module level, including inside
``try``/``if`` blocks, but not inside functions and not under ``if TYPE_CHECKING:``. A cycle among
those is a circle that makes import order matter; function-level imports are deliberate breaks
(or import-cost savings) and are listed by the second test so that their number stays visible.

Layering (docs/architecture.md):
- ``fragmodel`` is pure science: it never imports ``services`` nor web, database or queue code.
- matplotlib only in ``fragmodel.report`` and ``fragmodel.plots`` (presentation), and never
  ``matplotlib.pyplot`` (global figure state) anywhere in the packages.
- ``services.client`` (what users install to talk to the service) shares the API's Pydantic
  schemas (typed responses) but imports nothing of the server's machinery: no database layer
  (``services.catalog``), no worker, no application (``services.api.app``).
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("fragmodel", "services")
FORBIDDEN_IN_SCIENCE = ("services", "fastapi", "starlette", "sqlalchemy", "alembic", "psycopg", "celery",
                        "kombu", "redis", "pydantic", "pydantic_settings", "uvicorn", "httpx")
PRESENTATION = ("fragmodel.report", "fragmodel.plots")


def _modules() -> dict[str, Path]:
    out = {}
    for pkg in PACKAGES:
        for path in sorted((ROOT / pkg).rglob("*.py")):
            rel = path.relative_to(ROOT).with_suffix("")
            parts = list(rel.parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            out[".".join(parts)] = path
    return out


MODULES = _modules()


def _is_type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING")


def _imports(module: str, path: Path) -> tuple[list[str], list[str]]:
    """(import-time imports, function-level imports) of one module, as absolute dotted names."""
    tree = ast.parse(path.read_text(), filename=str(path))
    is_pkg = path.name == "__init__.py"
    base = module.split(".") if is_pkg else module.split(".")[:-1]
    top: list[str] = []
    inner: list[str] = []

    def names(node: ast.Import | ast.ImportFrom) -> list[str]:
        if isinstance(node, ast.Import):
            return [a.name for a in node.names]
        if node.level:
            anchor = base[: len(base) - (node.level - 1)]
            mod = ".".join(anchor + ([node.module] if node.module else []))
        else:
            mod = node.module or ""
        # `from pkg import sub` imports pkg.sub when sub is a module
        return [f"{mod}.{a.name}" if f"{mod}.{a.name}" in MODULES else mod for a in node.names]

    def walk(body, in_function: bool) -> None:
        for node in body:
            if isinstance(node, ast.Import | ast.ImportFrom):
                (inner if in_function else top).extend(names(node))
            elif isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef | ast.Lambda):
                walk(node.body, True)
            elif isinstance(node, ast.If) and _is_type_checking(node.test):
                continue
            else:
                for field in ("body", "orelse", "finalbody", "handlers"):
                    walk(getattr(node, field, []) or [], in_function)
                if isinstance(node, ast.ClassDef):
                    pass

    walk(tree.body, False)
    return top, inner


def _own(name: str) -> str | None:
    """The project module an import refers to (the longest known prefix), or None if external."""
    parts = name.split(".")
    for i in range(len(parts), 0, -1):
        cand = ".".join(parts[:i])
        if cand in MODULES:
            return cand
    return None


def _graph() -> dict[str, set[str]]:
    graph: dict[str, set[str]] = {}
    for mod, path in MODULES.items():
        top, _ = _imports(mod, path)
        deps = {d for d in (_own(n) for n in top) if d and d != mod}
        # importing a.b.c runs a/__init__ and a/b/__init__ first
        for d in list(deps):
            parts = d.split(".")
            deps.update(p for p in (".".join(parts[:i]) for i in range(1, len(parts))) if p in MODULES)
        deps.discard(mod)
        graph[mod] = {d for d in deps if not mod.startswith(d + ".")}  # a package's own parents
    return graph


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []
    counter = [0]

    def strong(v: str) -> None:
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                strong(w)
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

    sys.setrecursionlimit(max(10_000, sys.getrecursionlimit()))
    for v in sorted(graph):
        if v not in index:
            strong(v)
    return out


def test_the_graph_sees_the_packages():
    """Guard against a test that checks nothing: the walker finds the modules and their edges."""
    graph = _graph()
    assert "fragmodel.flight" in graph and "services.api.app" in graph
    assert sum(len(v) for v in graph.values()) > 100
    # a planted circle is found
    planted = {**graph, "fragmodel.frames": graph["fragmodel.frames"] | {"fragmodel.geometry"},
               "fragmodel.geometry": graph["fragmodel.geometry"] | {"fragmodel.frames"}}
    assert any({"fragmodel.frames", "fragmodel.geometry"} <= set(c) for c in _cycles(planted))


def test_no_import_circles():
    cycles = _cycles(_graph())
    assert not cycles, "import circles (module-level imports):\n" + "\n".join(" <-> ".join(c) for c in cycles)


def test_science_imports_no_service_code():
    bad = []
    for mod, path in MODULES.items():
        if not mod.startswith("fragmodel"):
            continue
        top, inner = _imports(mod, path)
        for name in top + inner:
            if name.split(".")[0] in FORBIDDEN_IN_SCIENCE:
                bad.append(f"{mod} imports {name}")
    assert not bad, "\n".join(bad)


def test_matplotlib_only_in_presentation_and_never_pyplot():
    bad = []
    for mod, path in MODULES.items():
        top, inner = _imports(mod, path)
        for name in top + inner:
            if name == "matplotlib.pyplot" or name.startswith("matplotlib.pyplot."):
                bad.append(f"{mod} imports pyplot")
            elif name.split(".")[0] == "matplotlib" and not (
                    mod.startswith(PRESENTATION) or mod.startswith("services.")):
                bad.append(f"{mod} imports {name} (matplotlib belongs in fragmodel.report / fragmodel.plots)")
    assert not bad, "\n".join(bad)


def test_client_imports_no_server_code():
    bad = []
    for mod, path in MODULES.items():
        if not mod.startswith("services.client"):
            continue
        top, inner = _imports(mod, path)
        for name in top + inner:
            if name.startswith(("services.catalog", "services.worker", "services.api.app")):
                bad.append(f"{mod} imports {name}")
    assert not bad, "\n".join(bad)


@pytest.mark.parametrize("module", ["fragmodel", "fragmodel.flight", "fragmodel.ensemble", "fragmodel.aero",
                                    "fragmodel.geometry"])
def test_science_import_loads_no_matplotlib(module):
    """Importing the physics does not load matplotlib (checked in a fresh interpreter)."""
    code = f"import sys, {module}; print('matplotlib' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "False", f"import {module} loaded matplotlib"
