"""FMUs built once per test session (compiling with the C compiler takes seconds)."""

from __future__ import annotations

import tempfile
from pathlib import Path

import pytest

from workbench.fmu import ExportConfig, export_fmu, load_export_config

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


# -- FMUs that fail on purpose (tests/fmu/csrc/faulty_fmi2.c), each built once --------------

CSRC = Path(__file__).resolve().parent / "csrc"
#: Fault codes of faulty_fmi2.c.
FAULTS = {
    "ok": 0,
    "segv": 1,
    "abort": 2,
    "hang": 3,
    "exit": 4,
    "error": 5,
    "fatal": 6,
    "badstatus": 7,
    "strict": 8,
    "junk": 9,
}
FAULTY_GUID = "{8c4e810f-3df3-4a00-8276-176fa3c9ba97}"


def faulty_description(extra_root_attr: str = "", theta_a_vr: int = 5) -> str:
    """The FMI 2.0 model description of faulty_fmi2.c (workbench names and SI units)."""
    rows = [(f"Qdot_{i}", i, "input", "W", ' start="0.0"') for i in range(1, 5)]
    rows.append(("theta_a", theta_a_vr, "input", "K", ' start="0.0"'))
    rows += [(f"theta_mid_{i}", 5 + i, "output", "K", "") for i in range(1, 5)]
    variables = "\n".join(
        f'    <ScalarVariable name="{n}" valueReference="{vr}" causality="{c}" '
        f'variability="continuous"><Real unit="{u}"{start}/></ScalarVariable>'
        for n, vr, c, u, start in rows
    )
    outputs = "\n".join(f'      <Unknown index="{k}"/>' for k in range(6, 10))
    return f"""<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="faulty" guid="{FAULTY_GUID}"
  generationTool="workbench tests"{extra_root_attr} numberOfEventIndicators="0">
  <CoSimulation modelIdentifier="faulty" canHandleVariableCommunicationStepSize="true"/>
  <UnitDefinitions>
    <Unit name="W"><BaseUnit kg="1" m="2" s="-3"/></Unit>
    <Unit name="K"><BaseUnit K="1"/></Unit>
  </UnitDefinitions>
  <ModelVariables>
{variables}
  </ModelVariables>
  <ModelStructure>
    <Outputs>
{outputs}
    </Outputs>
  </ModelStructure>
</fmiModelDescription>
"""


def build_faulty(folder: Path, name: str, fault: int, description: str | None = None) -> Path:
    """Compile faulty_fmi2.c with FAULT = ``fault`` and pack it as ``folder/name.fmu``."""
    import shutil
    import subprocess
    import zipfile

    import fmpy

    cc = shutil.which("gcc") or shutil.which("cc")
    if cc is None:
        pytest.skip("no C compiler to build the faulty test FMUs")
    lib = folder / f"{name}.so"
    subprocess.run(
        [cc, "-shared", "-fPIC", "-O0", "-std=c99", "-D_DEFAULT_SOURCE", f"-DFAULT={fault}",
         "-I", str(Path(fmpy.__file__).parent / "c-code"), str(CSRC / "faulty_fmi2.c"),
         "-o", str(lib)],
        check=True, capture_output=True,
    )  # fmt: skip
    out = folder / f"{name}.fmu"
    with zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as zf:
        zf.writestr("modelDescription.xml", description or faulty_description())
        zf.write(lib, f"binaries/{fmpy.platform}/faulty{fmpy.sharedLibraryExtension}")
    return out


@pytest.fixture(scope="session")
def faulty(fmu_dir: Path):
    """``faulty(kind)``: the FMU of faulty_fmi2.c with that fault (see FAULTS), built once."""
    built: dict[str, Path] = {}
    folder = fmu_dir / "faulty"
    folder.mkdir(exist_ok=True)

    def get(kind: str) -> Path:
        if kind not in built:
            built[kind] = build_faulty(folder, kind, FAULTS[kind])
        return built[kind]

    return get


@pytest.fixture
def fmu_log(tmp_path, monkeypatch):
    """The call log of the faulty FMUs (environment variable WB_FMU_LOG), read as lines."""
    path = tmp_path / "calls.log"
    monkeypatch.setenv("WB_FMU_LOG", str(path))

    def lines() -> list[str]:
        return path.read_text().splitlines() if path.exists() else []

    return lines
