"""The package's shape: the limits docs/architecture.md promises, checked on
the code itself (module and function sizes, no import cycle, no module-level
mutable state, lazy imports, one id per random stream)."""

from __future__ import annotations

import ast
import importlib
import pkgutil
import subprocess
import sys
import types
from pathlib import Path

import numpy as np
import pytest

import mine_o3d
from mine_o3d.core import seeds

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "mine_o3d"
MAX_MODULE_LINES = 400
MAX_FUNCTION_LINES = 60
SINGLETONS = {("mine_o3d.sensors.render", "_RENDERER"),  # Open3D allows one renderer per process
              ("mine_o3d.dataset.writers.png", "_encoder")}  # one pool of PNG-encoding threads per process


def modules() -> dict[str, Path]:
    """Every module of the package by dotted name (a package by its own name)."""
    out = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        parts = list(path.relative_to(ROOT).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = path
    return out


def imports_of(name: str, path: Path, known: set[str]) -> set[str]:
    """The package's modules that ``name`` imports anywhere in its file (function-level imports included)."""
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names if a.name in known)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                up = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join(up + ([node.module] if node.module else []))
            if base in known:
                found.add(base)
            found.update(f"{base}.{a.name}" for a in node.names if f"{base}.{a.name}" in known)
    found.discard(name)
    return found


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components of more than one module (Tarjan)."""
    index, low, stack, on, out, counter = {}, {}, [], set(), [], [0]

    def visit(v: str) -> None:
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in sorted(graph[v]):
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


def test_no_module_is_over_the_line_limit():
    long = {n: len(p.read_text(encoding="utf-8").splitlines()) for n, p in modules().items()}
    assert {n: k for n, k in long.items() if k > MAX_MODULE_LINES} == {}


def test_no_function_is_over_the_line_limit():
    long = {}
    for name, path in modules().items():
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                n = node.end_lineno - node.lineno + 1
                if n > MAX_FUNCTION_LINES:
                    long[f"{name}.{node.name}"] = n
    assert long == {}


def test_the_import_graph_has_no_cycle():
    mods = modules()
    graph = {n: imports_of(n, p, set(mods)) for n, p in mods.items()}
    assert cycles(graph) == []


def test_the_cycle_finder_finds_a_cycle():
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]


def _mutable(value) -> bool:
    if isinstance(value, np.ndarray):
        return value.flags.writeable
    return isinstance(value, (list, dict, set, bytearray))


def test_no_module_level_mutable_state_but_the_process_singletons():
    found = []
    for name in modules():
        module = importlib.import_module(name)
        for key, value in vars(module).items():
            if key.startswith("__") or isinstance(value, types.ModuleType) or (name, key) in SINGLETONS:
                continue
            if _mutable(value):
                found.append(f"{name}.{key}")
    assert found == []


@pytest.mark.parametrize("leaf", ["mine_o3d.dataset.writers.png", "mine_o3d.core.geometry", "mine_o3d.core.seeds"])
def test_importing_a_leaf_loads_neither_pydantic_nor_open3d(leaf):
    code = f"import sys, {leaf}; print(sorted(m for m in ('pydantic', 'open3d') if m in sys.modules))"
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, check=True)
    assert r.stdout.strip() == "[]"


def test_the_public_api_is_there_without_importing_it_first():
    code = "import sys, mine_o3d; assert 'mine_o3d.config' not in sys.modules; print(mine_o3d.load_config.__name__)"
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 0 and r.stdout.strip() == "load_config", r.stderr
    with pytest.raises(AttributeError):
        mine_o3d.no_such_name  # noqa: B018


def test_no_two_random_streams_share_an_id():
    ids = seeds.streams()
    assert len(ids) >= 12 and len(set(ids.values())) == len(ids), ids
    assert seeds.RUN_STREAMS > 100000  # above every variation index: run keys never equal scene keys


def test_every_module_of_the_package_is_known_to_pkgutil():
    # a folder without __init__.py would be a namespace package that the checks above still read but tools miss
    found = {m.name for m in pkgutil.walk_packages(mine_o3d.__path__, "mine_o3d.")}
    assert set(modules()) - {"mine_o3d"} <= found
