"""The shape of the code, read from the source with `ast` (nothing is imported): the package
direction flightdefs <- trajectories <- sitl_plant <- gcs <- benchmarks, no import cycle among
gcs modules, and the size limits of gcs and sitl_plant (docs/architecture.md says why)."""

from __future__ import annotations

import ast
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
PACKAGES = ("flightdefs", "trajectories", "sitl_plant", "gcs", "benchmarks")
MAX_MODULE_LINES = 600
MAX_FUNCTION_LINES = 80
# functions over the limit that predate it, outside the flight core's area, with their length
# now as a ceiling (they may shrink, never grow; new code stays under MAX_FUNCTION_LINES)
LONG_FUNCTIONS = {
    ("gcs/commands/paper.py", "write_figures"): 112,
    ("gcs/flightlog/summary.py", "summarize"): 146,
    ("gcs/flightlog/synthetic.py", "synthetic_steps"): 93,
}
# gcs may import sitl_plant only lazily (inside a function), for the embedded emulator and the
# in-process simulation; and benchmarks only lazily, from `gcs bench`
LAZY_ONLY = {
    "sitl_plant": ("gcs.commands.fly", "gcs.commands.paper", "gcs.sim", "gcs.sweep"),
    "benchmarks": ("gcs.commands.bench",),
}


@dataclass(frozen=True)
class Import:
    importer: str  # dotted module name
    target: str  # dotted module name (a submodule when `from pkg import submodule`)
    lazy: bool  # inside a function body
    line: int


def module_name(path: Path) -> str:
    rel = path.relative_to(ROOT).with_suffix("")
    parts = rel.parts[:-1] if rel.name == "__init__" else rel.parts
    return ".".join(parts)


def modules() -> dict[str, Path]:
    out = {}
    for pkg in PACKAGES:
        for path in sorted((ROOT / pkg).rglob("*.py")):
            out[module_name(path)] = path
    return out


MODULES = modules()


def _is_type_checking(node: ast.If) -> bool:
    test = node.test
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"
    )


def _walk(node: ast.AST, lazy: bool) -> Iterator[tuple[ast.AST, bool]]:
    """Every node with whether it sits inside a function; TYPE_CHECKING blocks skipped (they
    are never imported at run time)."""
    for child in ast.iter_child_nodes(node):
        if isinstance(child, ast.If) and _is_type_checking(child):
            for sub in child.orelse:
                yield sub, lazy
                yield from _walk(sub, lazy)
            continue
        inner = lazy or isinstance(child, ast.FunctionDef | ast.AsyncFunctionDef | ast.Lambda)
        yield child, inner
        yield from _walk(child, inner)


def imports_of(name: str, path: Path) -> list[Import]:
    tree = ast.parse(path.read_text(), str(path))
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    out = []
    for node, lazy in _walk(tree, False):
        if isinstance(node, ast.Import):
            out += [Import(name, a.name, lazy, node.lineno) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join([*anchor, base] if base else anchor)
            for a in node.names:
                sub = f"{base}.{a.name}"
                out.append(Import(name, sub if sub in MODULES else base, lazy, node.lineno))
    return [i for i in out if i.target.split(".")[0] in PACKAGES]


ALL_IMPORTS = [i for name, path in MODULES.items() for i in imports_of(name, path)]


def top(module: str) -> str:
    return module.split(".")[0]


def test_package_direction() -> None:
    """flightdefs <- trajectories <- sitl_plant <- gcs <- benchmarks: nothing imports a package
    above it (flightdefs, the shared definitions, imports nothing of ours);
    gcs reaches sitl_plant and benchmarks only lazily, from the modules that need them."""
    rank = {pkg: i for i, pkg in enumerate(PACKAGES)}
    wrong = []
    for imp in ALL_IMPORTS:
        src, dst = top(imp.importer), top(imp.target)
        if rank[dst] <= rank[src]:
            continue
        allowed = LAZY_ONLY.get(dst, ()) if src == "gcs" else ()
        ok_module = any(imp.importer == m or imp.importer.startswith(m + ".") for m in allowed)
        if not (imp.lazy and ok_module):
            wrong.append(f"{imp.importer}:{imp.line} imports {imp.target}")
    assert not wrong, "\n".join(wrong)


def test_gcs_bench_reaches_the_suite_lazily() -> None:
    bench = [i for i in ALL_IMPORTS if i.importer == "gcs.commands.bench"]
    assert any(top(i.target) == "benchmarks" for i in bench)
    assert all(i.lazy for i in bench if top(i.target) == "benchmarks")


def _cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One cycle of `graph`, or None (iterative depth-first search)."""
    state: dict[str, int] = {}  # 1 on the stack, 2 done
    for root in sorted(graph):
        if state.get(root):
            continue
        stack: list[tuple[str, Iterator[str]]] = [(root, iter(sorted(graph[root])))]
        path = [root]
        state[root] = 1
        while stack:
            node, it = stack[-1]
            nxt = next(it, None)
            if nxt is None:
                stack.pop()
                path.pop()
                state[node] = 2
            elif state.get(nxt) == 1:
                return [*path[path.index(nxt) :], nxt]
            elif not state.get(nxt):
                state[nxt] = 1
                path.append(nxt)
                stack.append((nxt, iter(sorted(graph.get(nxt, ())))))
    return None


def test_no_import_cycle_among_gcs_modules() -> None:
    """Lazy imports count too: a cycle through a function body is still a circle of
    responsibilities (the old MAVSDK backend <-> `gcs fly` one was)."""
    graph: dict[str, set[str]] = {m: set() for m in MODULES if top(m) == "gcs"}
    for imp in ALL_IMPORTS:
        inside = top(imp.importer) == "gcs" and top(imp.target) == "gcs"
        if inside and imp.target in MODULES and imp.target != imp.importer:
            graph[imp.importer].add(imp.target)
    # a package's __init__ re-exporting its submodules is not a cycle with them
    for m in graph:
        graph[m] = {t for t in graph[m] if not m.startswith(t + ".")}
    cycle = _cycle(graph)
    assert cycle is None, " -> ".join(cycle or [])


def test_cycle_finder_finds_one() -> None:
    assert _cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert _cycle({"a": {"b"}, "b": set()}) is None


def _assert_sizes(path: Path, ceilings: dict[tuple[str, str], int]) -> None:
    """No module over MAX_MODULE_LINES, no function over MAX_FUNCTION_LINES (or its ceiling)."""
    source = path.read_text()
    assert len(source.splitlines()) <= MAX_MODULE_LINES, f"{path}: over {MAX_MODULE_LINES} lines"
    rel = str(path.relative_to(ROOT))
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
            assert node.end_lineno is not None
            length = node.end_lineno - node.lineno + 1
            limit = ceilings.get((rel, node.name), MAX_FUNCTION_LINES)
            assert length <= limit, f"{rel}:{node.lineno} {node.name} is {length} lines"


@pytest.mark.parametrize("name", sorted(m for m in MODULES if top(m) == "gcs"))
def test_gcs_module_and_function_sizes(name: str) -> None:
    _assert_sizes(MODULES[name], LONG_FUNCTIONS)


# sitl_plant's functions over MAX_FUNCTION_LINES, with their length as a ceiling: the RK4 core is
# hand-unrolled on purpose (it runs at physics rate; see its docstring)
SITL_LONG_FUNCTIONS = {("sitl_plant/physics.py", "rk4_step_f"): 146}


@pytest.mark.parametrize("name", sorted(m for m in MODULES if top(m) == "sitl_plant"))
def test_sitl_plant_module_and_function_sizes(name: str) -> None:
    """The emulator keeps gcs's limits too (issue 13)."""
    _assert_sizes(MODULES[name], SITL_LONG_FUNCTIONS)
