"""The corrections to CasADi's generated files: still needed, and still applying exactly.

If a CasADi release changes its FMU export, these tests fail first: either a
patch no longer finds what it corrects (ExportError), or a problem it corrects
is gone (then the patch can be dropped from workbench/fmu/casadi_patch.py).
"""

from __future__ import annotations

import zipfile

import pytest
from fmpy.validation import validate_fmu

from workbench.fmi.errors import ExportError
from workbench.fmu import casadi_patch
from workbench.fmu.me import dae_builder
from workbench.fmu.settings import ExportConfig

N_EQUATIONS = 13 + 4  # states and outputs of MIDR(3) on 4 segments


@pytest.fixture(scope="module")
def raw_export(tmp_path_factory):
    """CasADi's files as it writes them, unpatched, uncompiled."""
    work = tmp_path_factory.mktemp("raw")
    dae = dae_builder(ExportConfig(kind="me", fmi=3))
    with pytest.MonkeyPatch.context() as mp:
        mp.chdir(work)
        files = dae.export_fmu({"no_warning": True})
    return work, files


def _fmpy_problems(xml: str, tmp_path, name: str) -> list[str]:
    path = tmp_path / f"{name}.fmu"
    with zipfile.ZipFile(path, "w") as zf:
        zf.writestr("modelDescription.xml", xml)
    return validate_fmu(str(path))


def test_unpatched_description_has_the_known_problems(raw_export, tmp_path):
    work, _ = raw_export
    problems = _fmpy_problems((work / "modelDescription.xml").read_text(), tmp_path, "raw")
    assert any("__assign__" in p and "structured" in p for p in problems)
    assert any("is not defined" in p and "unit" in p for p in problems)


def test_patched_description_is_clean(raw_export, tmp_path):
    work, _ = raw_export
    xml = casadi_patch.patch_model_description(
        (work / "modelDescription.xml").read_text(), N_EQUATIONS
    )
    assert "__assign__" not in xml and "<UnitDefinitions>" in xml
    assert _fmpy_problems(xml, tmp_path, "patched") == []


def test_wrapper_patch_applies_once(raw_export):
    work, _ = raw_export
    source = (work / "rod_midr3x4_wrap.c").read_text()
    assert "return fmi3Fatal;\n#endif" in source  # the behaviour being corrected
    patched = casadi_patch.patch_wrapper(source)
    assert patched.count("return fmi3OK;\n#endif") == 1
    with pytest.raises(ExportError, match="casadi_patch.py"):
        casadi_patch.patch_wrapper(patched)  # nothing left to correct: refused, not ignored


def test_changed_output_is_refused(raw_export):
    work, _ = raw_export
    xml = (work / "modelDescription.xml").read_text()
    with pytest.raises(ExportError, match="17 __assign__ helper variables, expected 18"):
        casadi_patch.patch_model_description(xml, N_EQUATIONS + 1)
    with pytest.raises(ExportError, match="UnitDefinitions"):
        casadi_patch.patch_model_description(
            xml.replace("<ModelVariables>", "<UnitDefinitions/>\n    <ModelVariables>"),
            N_EQUATIONS,
        )


def test_exported_me_fmu_runs_with_fmpys_own_solvers(me3_fmu):
    """The event-indicator fix: fmpy's fixed-step Euler solver no longer stops."""
    import fmpy

    for solver in ("Euler", "CVode"):
        result = fmpy.simulate_fmu(
            str(me3_fmu), stop_time=10.0, step_size=0.01, output_interval=1.0, solver=solver,
            start_values={"Qdot_1": 5.0},
        )  # fmt: skip
        assert result["theta_mid_1"][-1] > 0.1
