"""The fixtures of the trial tests (``tests/trials/conftest.py``), shared, not copied.

The learning laws run on the same inner loop, Q-filter, stand-in learning
filter and reference as the trial runner's tests: this conftest loads that one
definition (by path: the suite imports with ``--import-mode=importlib``, so
the test folders are no packages) and re-exports its fixtures.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

_path = Path(__file__).resolve().parents[1] / "trials" / "conftest.py"
_spec = importlib.util.spec_from_file_location("_trials_conftest_for_laws", _path)
assert _spec is not None and _spec.loader is not None
_trials = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(_trials)

loop = _trials.loop
qfilter = _trials.qfilter
learning = _trials.learning
reference = _trials.reference
