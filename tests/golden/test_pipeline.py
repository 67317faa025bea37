"""The pipeline computes the figures it computed before the one-pipeline refactor.

See :mod:`tests.golden.pipeline` for what is recorded and how; the record is data, produced by
the code of its day, and the test compares today's code with it.
"""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

HERE = Path(__file__).resolve().parent
_spec = importlib.util.spec_from_file_location("golden_pipeline", HERE / "pipeline.py")
assert _spec is not None and _spec.loader is not None
pipeline = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(pipeline)

RECORDED = json.loads(pipeline.RECORD.read_text())


@pytest.fixture(scope="module")
def now():
    return pipeline.figures()


def _flat(x, prefix=""):
    if isinstance(x, dict):
        for k, v in x.items():
            yield from _flat(v, f"{prefix}/{k}")
    elif isinstance(x, list) and x and isinstance(x[0], (list, dict)):
        for i, v in enumerate(x):
            yield from _flat(v, f"{prefix}[{i}]")
    else:
        yield prefix, x


def _numbers(x):
    return np.array([float.fromhex(v) if isinstance(v, str) else v for v in x], dtype=float)


def test_the_same_figures_to_1e_9(now):
    want = dict(_flat(RECORDED["figures"]))
    got = dict(_flat(now))
    assert sorted(got) == sorted(want)
    for key, value in want.items():
        if "trial_rms" in key:
            continue
        if isinstance(value, list):
            a, b = _numbers(got[key]), _numbers(value)
            assert a.shape == b.shape, key
            # taps of design (i) are of order 1e7 and ill-determined in their last digits:
            # compare them relative to the largest tap
            scale = np.maximum(np.abs(b), np.abs(b).max() if "taps" in key else 0.0)
            assert np.all(np.abs(a - b) <= 1e-9 * scale + 1e-15), key
        elif isinstance(value, float):
            assert got[key] == pytest.approx(value, rel=1e-9, abs=1e-15), key
        else:
            assert got[key] == value, key


def test_trial_rms_bit_for_bit(now):
    same_machine = pipeline.machine() == RECORDED["machine"]
    want = dict(_flat(RECORDED["figures"]))
    got = dict(_flat(now))
    for key, value in want.items():
        if "trial_rms" not in key:
            continue
        if same_machine:
            assert got[key] == value, key  # the hex of every float
        else:
            np.testing.assert_allclose(_numbers(got[key]), _numbers(value), rtol=1e-12)
