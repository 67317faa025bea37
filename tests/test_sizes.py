"""No module of ``workbench/`` over 700 lines, no function over 120 (docstrings not counted).

A module or function that is longer is listed in :data:`LONGER` with the reason that
docs/explanation/layout.md (the README's "layout" link) gives; the list may only shrink (an
entry that is no longer needed fails the test too, so that it is removed).
"""

from __future__ import annotations

import ast
from pathlib import Path

import workbench

ROOT = Path(workbench.__file__).resolve().parent
MODULE_LINES, FUNCTION_LINES = 700, 120

#: path (relative to workbench/) or "path:function" -> why it is longer (the README's words)
LONGER: dict[str, str] = {
    "cli/_trials.py:add_trial_options": "one option block for simulate and run (issue 19)",
    "core/figstyle.py": "the one figure style (702 lines): split when it next grows",
    "rig/modbus/plant.py": "one device, one lock for every request: the keep-alive beside the loop",
    "runner/trials.py:run_trials": "the trial runner's one entry: split with it",
}


def _body_lines(node: ast.FunctionDef | ast.AsyncFunctionDef) -> int:
    lines = (node.end_lineno or node.lineno) - node.lineno + 1
    first = node.body[0] if node.body else None
    if (
        isinstance(first, ast.Expr)
        and isinstance(first.value, ast.Constant)
        and isinstance(first.value.value, str)
    ):
        lines -= (first.end_lineno or first.lineno) - first.lineno + 1
    return lines


def _too_long() -> dict[str, int]:
    found = {}
    for path in sorted(ROOT.rglob("*.py")):
        rel = path.relative_to(ROOT).as_posix()
        src = path.read_text()
        n = len(src.splitlines())
        if n > MODULE_LINES:
            found[rel] = n
        for node in ast.walk(ast.parse(src)):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                k = _body_lines(node)
                if k > FUNCTION_LINES:
                    found[f"{rel}:{node.name}"] = k
    return found


def test_no_module_or_function_is_longer_than_its_limit():
    over = {k: n for k, n in _too_long().items() if k not in LONGER}
    assert not over, (
        f"over {MODULE_LINES} lines (module) or {FUNCTION_LINES} (function, without its "
        f"docstring): {over}; split it, or list it in LONGER with the README's reason"
    )


def test_every_listed_exception_is_still_needed():
    stale = sorted(set(LONGER) - set(_too_long()))
    assert not stale, f"no longer over the limit, remove from LONGER: {stale}"


def test_the_counter_counts_a_function_without_its_docstring():
    src = 'def f():\n    """Doc.\n\n    More.\n    """\n    a = 1\n    return a\n'
    node = ast.parse(src).body[0]
    assert isinstance(node, ast.FunctionDef) and _body_lines(node) == 3
