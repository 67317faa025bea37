"""The package ships ``py.typed``: the type checker is part of the test command, and clean."""

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.slow
def test_mypy_reports_no_error():
    api = pytest.importorskip("mypy.api", reason="mypy is in the 'test' extra")
    assert (ROOT / "workbench" / "py.typed").exists()
    out, err, status = api.run(
        ["--config-file", str(ROOT / "pyproject.toml"), str(ROOT / "workbench")]
    )
    assert status == 0, out + err
    assert out.startswith("Success: no issues found")
