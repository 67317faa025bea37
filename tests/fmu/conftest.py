"""FMUs built once per test session (compiling with the C compiler takes seconds)."""

from __future__ import annotations

import tempfile
from pathlib import Path

import pytest

from workbench.fmu.export import ExportConfig, export_fmu, load_export_config

DATA = Path(__file__).resolve().parent / "data"


@pytest.fixture(scope="session")
def fmu_dir():
    """A folder of its own: pytest's numbered temporary folders are pruned when other
    sessions start, which other engineers' test runs on this machine do."""
    with tempfile.TemporaryDirectory(prefix="wb_test_fmus_") as tmp:
        yield Path(tmp)


def _lazy(name: str, make):
    @pytest.fixture(scope="session")
    def fixture(fmu_dir: Path) -> Path:
        return export_fmu(make(), fmu_dir / f"{name}.fmu")

    return fixture


cs3_fmu = _lazy("cs3", lambda: ExportConfig(kind="cs", fmi=3))
cs2_fmu = _lazy("cs2", lambda: ExportConfig(kind="cs", fmi=2))
me3_fmu = _lazy("me3", lambda: ExportConfig(kind="me", fmi=3))
vendor_fmu = _lazy("vendor", lambda: load_export_config(DATA / "vendor_export.toml"))


@pytest.fixture(scope="session")
def vendor_map() -> Path:
    return DATA / "vendor_map.toml"
