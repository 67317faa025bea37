"""The documentation builds offline with every warning an error, and every example runs.

One build (module-scoped, into this test's temporary folder) executes every tutorial
notebook (two at a time into a jupyter-cache, which myst-nb then reads; a cell that raises
fails the build) and renders the API reference
from the docstrings and the command-line reference from the parser. The fenced
``python`` blocks of the other pages and of the README are run too, page by page, each
page's blocks in order in one fresh interpreter (a doctest of the prose); a block that
raises fails its page. Shell, TOML and MATLAB blocks are shown, not run, and the
``{code-block}`` sketches of files a user writes (a driver package) are not run either.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
DOCS = ROOT / "docs"

pytest.importorskip("sphinx")
pytest.importorskip("myst_nb")

#: The fenced Python blocks of a page (```python ... ```), in order.
BLOCK = re.compile(r"^```python[ \t]*\n(.*?)^```[ \t]*$", re.S | re.M)


def _notebook(page: Path) -> bool:
    return page.read_text().lstrip().startswith("---") and "mystnb" in page.read_text()[:300]


def pages_with_python() -> list[Path]:
    pages = [ROOT / "README.md"] + sorted(DOCS.rglob("*.md"))
    return [p for p in pages if "_build" not in p.parts and not _notebook(p)
            and BLOCK.search(p.read_text())]  # fmt: skip


def _env(tmp: Path) -> dict[str, str]:
    env = dict(os.environ, MPLBACKEND="Agg", HOME=str(tmp), PYTHONDONTWRITEBYTECODE="1")
    env.pop("WORKBENCH_DEBUG", None)
    return env


#: Execute the tutorials two at a time (jupyter-cache's parallel executor) into the cache the
#: build reads (argv: the cache, the pages); a notebook that fails here is not cached, so the
#: build executes it again and fails with its traceback.
PRE_EXECUTE = """
import sys
from jupyter_cache import get_cache
from jupyter_cache.executors import load_executor

cache = get_cache(sys.argv[1])
for page in sys.argv[2:]:
    cache.add_nb_to_project(page, read_data={"name": "myst_nb_md", "type": "plugin"})
load_executor("local-parallel", cache=cache).run_and_cache(timeout=600, allow_errors=False)
"""


@pytest.fixture(scope="module")
def built(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, str]:
    """The site built once: ``sphinx -W --keep-going -n``, the notebooks executed."""
    tmp = tmp_path_factory.mktemp("docs")
    out, cache = tmp / "html", tmp / "jupyter_cache"
    env = _env(tmp)
    pages = [str(p) for p in sorted((DOCS / "tutorials").glob("*.md"))]
    subprocess.run([sys.executable, "-c", PRE_EXECUTE, str(cache), *pages], cwd=tmp, env=env,
                   capture_output=True, text=True, timeout=900)  # fmt: skip
    env.update(WORKBENCH_DOCS_EXECUTE="cache", WORKBENCH_DOCS_CACHE=str(cache))
    cmd = [sys.executable, "-m", "sphinx", "-W", "--keep-going", "-n", "-q", "-b", "html",
           "-d", str(tmp / "doctrees"), str(DOCS), str(out)]  # fmt: skip
    proc = subprocess.run(cmd, cwd=tmp, env=env, capture_output=True, text=True, timeout=900)
    log = proc.stdout + proc.stderr
    assert proc.returncode == 0, f"the docs do not build without warnings:\n{log[-6000:]}"
    return out, log


def test_the_site_builds_with_every_warning_an_error(built: tuple[Path, str]) -> None:
    out, _ = built
    pages = (
        "index",
        "getting-started",
        "reference/api",
        "reference/cli",
        "tutorials/reproduce-the-paper",
        "howto/resume-a-run",
        "explanation/midr",
    )
    for page in pages:
        assert (out / f"{page}.html").is_file(), page


def test_every_tutorial_is_an_executed_notebook(built: tuple[Path, str]) -> None:
    out, _ = built
    tutorials = sorted((DOCS / "tutorials").glob("*.md"))
    assert len(tutorials) == 7 and all(_notebook(p) for p in tutorials)
    for page in tutorials:
        html = (out / "tutorials" / f"{page.stem}.html").read_text()
        cells = html.count('class="cell docutils container"')
        outputs = html.count('class="cell_output docutils container"')
        assert cells >= 1 and outputs >= 1, f"{page.name}: {cells} cells, {outputs} outputs"
        assert "Traceback" not in html, page.name
    # the figures of plot(): PNG images inside the executed paper tutorial
    paper = (out / "tutorials" / "reproduce-the-paper.html").read_text()
    assert paper.count("<img") >= 4


def test_the_references_come_from_the_docstrings_and_the_parser(built: tuple[Path, str]) -> None:
    out, _ = built
    cli = (out / "reference" / "cli.html").read_text()
    for text in (
        "simulate",
        "reproduce",
        "export",
        "validate",
        "--max-heat-flow",
        "--rig",
        "--uncertainty" if "--uncertainty" in _help("design") else "--omega-r",
    ):
        assert text in cli, text
    design = (out / "reference" / "generated" / "workbench.api.design.html").read_text()
    assert "backend" in design and "Returns" in design and "DesignOutcome" in design


def _help(command: str) -> str:
    from workbench.cli import build_parser
    from workbench.cli._parser import commands

    return next(p.format_help() for path, p in commands(build_parser()) if path == (command,))


@pytest.mark.parametrize("page", pages_with_python(), ids=lambda p: str(p.relative_to(ROOT)))
def test_the_python_blocks_of_a_page_run(page: Path, tmp_path: Path) -> None:
    blocks = BLOCK.findall(page.read_text())
    script = "\n\n".join(f"# -- block {k + 1}\n{code}" for k, code in enumerate(blocks))
    proc = subprocess.run(
        [sys.executable, "-c", script], cwd=tmp_path, env=_env(tmp_path),
        capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert proc.returncode == 0, f"{page.name}: a python block fails:\n{proc.stderr[-3000:]}"
