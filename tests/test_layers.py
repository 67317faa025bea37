"""The package's layers, checked over every import (also those inside functions).

``workbench/`` is grouped into packages by layer (README, "Layout"). A module may import
modules of its own package and of lower layers only: never a higher layer, never a sibling on
the same layer, never another package's private names; and no import cycle, between
packages or between modules. An import inside a function or under ``TYPE_CHECKING`` is an edge
of the graph like any other: a lazy import hides a dependency from the reader, not from this
test. Every exception class the workbench defines derives from ``WorkbenchError``.
"""

from __future__ import annotations

import ast
import inspect
import pkgutil
from collections import defaultdict
from pathlib import Path

import pytest

import workbench
from workbench._aliases import MOVED
from workbench.core.errors import WorkbenchError

ROOT = Path(workbench.__file__).resolve().parent

#: The layers, lowest first; packages on one line are siblings (neither imports the other).
LAYERS: list[tuple[str, ...]] = [
    ("core",),
    ("systems", "signals"),
    ("model",),
    ("control",),
    ("design",),
    ("laws",),
    ("fmi", "runfolder"),
    ("plants",),
    ("rig",),
    ("runner",),
    ("fmu", "mimo"),
    ("sweep",),
    ("report", "monitor"),
    ("api",),  # the Python API: every command as a call (the command line is a layer over it)
    ("cli",),
    ("",),  # the package itself: its public names and the old import paths
]
LAYER = {pkg: i for i, group in enumerate(LAYERS) for pkg in group}

#: Debts the one-pipeline work removes (issue 19): the MIMO copy and the trial runner's split.
#: Each entry must go; none may be added.
KNOWN_CYCLES: list[list[str]] = []
KNOWN_PRIVATE: set[str] = set()  # packages whose private imports are such a debt


def _modules() -> dict[str, Path]:
    out = {}
    for p in ROOT.rglob("*.py"):
        parts = ["workbench", *p.relative_to(ROOT).with_suffix("").parts]
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = p
    return out


MODULES = _modules()


def package(module: str) -> str:
    """The layer package of a module: ``workbench.runner.trials`` -> ``runner``."""
    parts = module.split(".")
    if len(parts) == 1 or (len(parts) == 2 and module not in _PACKAGES):
        return ""  # workbench itself, workbench._aliases
    return parts[1]


_PACKAGES = {m for m, p in MODULES.items() if p.name == "__init__.py"}


def _target(name: str) -> str:
    """The module an imported dotted name is, or lives in."""
    while name and name not in MODULES:
        name = name.rpartition(".")[0]
    return name


def imports(module: str) -> list[tuple[str, str, int]]:
    """(imported module, imported name or '', line) of every workbench import in ``module``."""
    path = MODULES[module]
    tree = ast.parse(path.read_text(), str(path))
    pkg = module if path.name == "__init__.py" else module.rpartition(".")[0]
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                if a.name.split(".")[0] == "workbench":
                    out.append((_target(a.name), "", node.lineno))
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = pkg.split(".")
                base = base[: len(base) - node.level + 1]
                name = ".".join(base + ([node.module] if node.module else []))
            else:
                name = node.module or ""
            if name.split(".")[0] != "workbench":
                continue
            for a in node.names:
                full = f"{name}.{a.name}"
                if full in MODULES:
                    out.append((full, "", node.lineno))
                else:
                    out.append((_target(name), a.name, node.lineno))
    return out


EDGES = {m: imports(m) for m in MODULES}


def _where(module: str, line: int) -> str:
    return f"{MODULES[module].relative_to(ROOT.parent)}:{line}"


def test_every_package_has_a_layer():
    missing = sorted({package(m) for m in MODULES} - set(LAYER))
    assert not missing, f"packages without a layer in LAYERS: {missing}"


def test_no_import_from_a_lower_layer_to_a_higher_one_or_a_sibling():
    bad = []
    for m, edges in EDGES.items():
        mine = package(m)
        for target, _name, line in edges:
            theirs = package(target)
            if theirs == mine:
                continue
            if LAYER[theirs] >= LAYER[mine]:
                how = "a sibling" if LAYER[theirs] == LAYER[mine] else "a higher layer"
                bad.append(f"{_where(m, line)}: {m} imports {target} ({how}: {theirs})")
    assert not bad, "\n".join(bad)


def test_no_private_name_of_another_package():
    bad = []
    for m, edges in EDGES.items():
        for target, name, line in edges:
            if package(target) == package(m):
                continue
            private_module = any(p.startswith("_") for p in target.split(".")[1:])
            if package(m) in KNOWN_PRIVATE:
                continue
            if (name.startswith("_") and not name.startswith("__")) or private_module:
                what = f"{target}.{name}" if name else target
                bad.append(f"{_where(m, line)}: {m} imports the private {what}")
    assert not bad, "\n".join(bad)


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one node (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []
    counter = 0

    def visit(v: str) -> None:
        nonlocal counter
        index[v] = low[v] = counter
        counter += 1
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


def test_no_import_cycle_between_modules():
    graph: dict[str, set[str]] = defaultdict(set)
    for m, edges in EDGES.items():
        for target, _name, _line in edges:
            if target != m:
                graph[m].add(target)
    cycles = [c for c in _cycles(graph) if c not in KNOWN_CYCLES]
    assert not cycles, "import cycles:\n" + "\n".join(" <-> ".join(c) for c in cycles)


def test_no_import_cycle_between_packages():
    graph: dict[str, set[str]] = defaultdict(set)
    for m, edges in EDGES.items():
        for target, _name, _line in edges:
            if package(target) != package(m):
                graph[package(m)].add(package(target))
    cycles = _cycles(graph)
    assert not cycles, f"package cycles: {cycles}"


def _exception_classes() -> list[type]:
    import importlib

    found = []
    for info in pkgutil.walk_packages(workbench.__path__, "workbench."):
        if info.name.startswith("workbench.cli.__main__"):
            continue
        mod = importlib.import_module(info.name)
        for _, obj in inspect.getmembers(mod, inspect.isclass):
            # warnings are categories of a message, not errors that are raised
            if (
                obj.__module__ == mod.__name__
                and issubclass(obj, BaseException)
                and not issubclass(obj, Warning)
            ):
                found.append(obj)
    return found


def test_every_exception_of_the_workbench_is_a_workbench_error():
    classes = _exception_classes()
    assert len(classes) > 5
    bad = [f"{c.__module__}.{c.__qualname__}" for c in classes if not issubclass(c, WorkbenchError)]
    assert not bad, f"exceptions outside WorkbenchError: {bad}"


@pytest.mark.parametrize("old", sorted(MOVED))
def test_old_module_paths_still_import(old):
    import importlib

    assert importlib.import_module(old) is importlib.import_module(MOVED[old])
