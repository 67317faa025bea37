"""Every command imports what it needs when it needs it (issue 10).

``workbench --help`` builds every subcommand's parser: no subcommand module may
import a heavy library at module level (do it inside ``run``). ``workbench
model`` needs numpy, scipy.linalg, CasADi and Slycot, not python-control (which
pulls in scipy.signal and matplotlib), nor cvxpy or fmpy. Checked in a fresh
process, by the modules it has loaded (the timing is in benchmarks/bench_cli.py).
"""

import json
import subprocess
import sys

import pytest

HEAVY = ("control", "scipy.signal", "matplotlib", "cvxpy", "casadi", "fmpy", "h5py", "xarray")
HEAVY += ("dask", "distributed", "pymodbus", "scipy.stats", "scipy.optimize", "scipy.io")


def _loaded_after(code: str) -> set[str]:
    probe = f"import contextlib, io, json, sys\n{code}\nprint(json.dumps(sorted(sys.modules)))\n"
    out = subprocess.run(
        [sys.executable, "-c", probe], capture_output=True, text=True, timeout=120, check=True
    )
    return set(json.loads(out.stdout.strip().splitlines()[-1]))


def _heavy(modules: set[str], allowed: tuple[str, ...] = ()) -> list[str]:
    return sorted(m for m in HEAVY if m in modules and m not in allowed)


def test_help_and_every_parser_import_no_heavy_library():
    loaded = _loaded_after(
        "from workbench.cli import build_parser\n"
        "with contextlib.redirect_stdout(io.StringIO()):\n"
        "    try:\n"
        "        build_parser().parse_args(['--help'])\n"
        "    except SystemExit:\n"
        "        pass\n"
    )
    assert "workbench.cli.model" in loaded  # the parsers were built
    assert _heavy(loaded) == []


@pytest.mark.parametrize("command", ["model", "loop", "design", "simulate", "reproduce", "fmu"])
def test_each_subcommand_help_imports_no_heavy_library(command):
    loaded = _loaded_after(
        "from workbench.cli import main\n"
        "with contextlib.redirect_stdout(io.StringIO()):\n"
        "    try:\n"
        f"        main([{command!r}, '--help'])\n"
        "    except SystemExit:\n"
        "        pass\n"
    )
    assert _heavy(loaded) == []


def test_model_command_does_without_python_control():
    loaded = _loaded_after(
        "from workbench.cli import main\n"
        "with contextlib.redirect_stdout(io.StringIO()):\n"
        "    assert main(['model', '--json', '--freq', '0,0.01']) == 0\n"
    )
    assert "workbench.model.analysis" in loaded and "slycot" in loaded
    assert _heavy(loaded) == []


def test_import_workbench_is_light_and_names_still_resolve():
    loaded = _loaded_after("import workbench")
    assert _heavy(loaded) == [] and "numpy" not in loaded
    loaded = _loaded_after("from workbench import MIDR, Rod, design_model; MIDR(3)")
    assert "workbench.model.midr" in loaded and "control" not in loaded
