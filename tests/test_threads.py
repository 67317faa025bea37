"""The BLAS threading policy: applied by every command, through threadpoolctl."""

import json
import os
import subprocess
import sys

from workbench.core import defaults, threads


def test_policy_is_applied_to_every_loaded_blas_library():
    threads.apply()
    import scipy.linalg  # noqa: F401

    found = threads.blas_threads()
    assert found, "threadpoolctl finds no BLAS library"
    assert set(found.values()) == {defaults.BLAS_THREADS}


def test_limited_restores_what_was_there():
    before = threads.blas_threads()
    with threads.limited(2):
        inside = threads.blas_threads()
    # numpy's and scipy's OpenBLAS take 2 (a library built single-threaded stays at 1)
    ours = [name for name in inside if name.startswith("libscipy_openblas")]
    assert ours and all(inside[name] == 2 for name in ours)
    assert threads.blas_threads() == before


def _command_threads(env: dict[str, str]) -> dict[str, int]:
    """Threads of the BLAS libraries a command leaves behind, in a fresh process."""
    code = (
        "import contextlib, io, json, sys\n"
        "from workbench.cli import main\n"
        "with contextlib.redirect_stdout(io.StringIO()):\n"
        "    main(['model', '--json'])\n"
        "from workbench.core.threads import blas_threads\n"
        "print(json.dumps(blas_threads()))\n"
    )
    clean = {k: v for k, v in os.environ.items() if k not in threads.USER_VARIABLES}
    out = subprocess.run(
        [sys.executable, "-c", code],
        env={**clean, **env},
        capture_output=True,
        text=True,
        timeout=120,
        check=True,
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_a_command_runs_with_the_policy_including_libraries_loaded_late():
    found = _command_threads({})
    # numpy's, scipy's and Slycot's OpenBLAS (Slycot loads after the policy is set)
    assert len(found) >= 2
    assert set(found.values()) == {defaults.BLAS_THREADS}


def test_the_users_own_thread_count_wins():
    found = _command_threads({"OPENBLAS_NUM_THREADS": "2"})
    assert set(found.values()) == {2}
