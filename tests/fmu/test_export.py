"""Export: both kinds validate clean in fmpy and match the internal model over an hour."""

from __future__ import annotations

import json
import zipfile

import fmpy
import numpy as np
import pytest

from workbench.core.errors import OptionError
from workbench.fmu import ExportConfig, Interface, load_export_config
from workbench.fmu.validate import standard_inputs, validate_fmu
from workbench.model.rod import PARAMETERS, Rod


@pytest.mark.parametrize("name", ["cs3_fmu", "cs2_fmu", "me3_fmu"])
def test_validates_clean_and_matches_internal_model_over_an_hour(name, request):
    path = request.getfixturevalue(name)
    report = validate_fmu(path)
    assert report.problems == []
    assert report.steps == 3600 and report.sample_time == 1.0
    assert report.max_abs_error < 1e-6
    assert report.passed
    assert report.kind == name[:2]
    assert report.fmi_version == f"{name[2]}.0"


@pytest.mark.parametrize("name", ["cs3_fmu", "cs2_fmu", "me3_fmu"])
def test_interface_inputs_outputs_parameters(name, request):
    md = fmpy.read_model_description(str(request.getfixturevalue(name)))
    by = {v.name: v for v in md.modelVariables}
    inputs = [v.name for v in md.modelVariables if v.causality == "input"]
    outputs = [v.name for v in md.modelVariables if v.causality == "output"]
    params = [v.name for v in md.modelVariables if v.causality == "parameter"]
    assert inputs == ["Qdot_1", "Qdot_2", "Qdot_3", "Qdot_4", "theta_a"]
    assert outputs == [f"theta_mid_{i}" for i in range(1, 5)]
    assert params == list(PARAMETERS)
    assert {by[n].unit for n in inputs[:4]} == {"W"} and by["theta_a"].unit == "K"
    assert {by[n].unit for n in outputs} == {"K"}
    rod = Rod.paper()
    for p, (_, unit, _) in PARAMETERS.items():
        assert by[p].unit == unit
        assert float(by[p].start) == pytest.approx(getattr(rod, p), rel=1e-15)


def test_co_simulation_binary_needs_no_python(cs3_fmu, cs2_fmu):
    for path in (cs3_fmu, cs2_fmu):
        with zipfile.ZipFile(path) as zf:
            names = zf.namelist()
            libs = [n for n in names if n.startswith("binaries/")]
            assert len(libs) == 1 and libs[0].endswith(fmpy.sharedLibraryExtension)
            assert not any(n.endswith(".py") for n in names)
            meta = json.loads(zf.read("resources/workbench.json"))
        assert meta["order"] == 3 and meta["segments"] == 4 and meta["kind"] == "cs"


def test_me_with_fmi2_is_refused_naming_what_is_available():
    with pytest.raises(OptionError) as err:
        ExportConfig(kind="me", fmi=2)
    assert err.value.option == "fmi"
    assert "--kind cs offers FMI 2 and 3" in str(err.value)


@pytest.mark.parametrize(
    ("changes", "option"),
    [
        ({"heat_flow_unit": "degC"}, "interface.heat_flow_unit"),
        ({"heat_flow_unit": "%"}, "interface.full_scale"),
        ({"full_scale": 10.0}, "interface.full_scale"),
        ({"temperature_unit": "W"}, "interface.temperature_unit"),
        ({"heat_flow": "Qdot"}, "interface.heat_flow"),
        ({"ambient": "theta a"}, "interface.ambient"),
        ({"model_identifier": "1rod"}, "interface.model_identifier"),
    ],
)
def test_interface_is_validated(changes, option):
    with pytest.raises(OptionError) as err:
        Interface(**changes)
    assert err.value.option == option


def test_recipe_in_fmu_folder_is_the_workbench_interface():
    config = load_export_config()
    assert (config.order, config.segments, config.kind, config.fmi) == (3, 4, "cs", 3)
    assert config.interface == Interface()
    assert load_export_config(kind="me", order=2).order == 2


def test_recipe_errors_name_the_key(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[model]\ncolour = 'red'\n")
    with pytest.raises(OptionError, match="colour"):
        load_export_config(bad)
    with pytest.raises(OptionError) as err:
        load_export_config(tmp_path / "missing.toml")
    assert err.value.option == "config"


def test_standard_inputs_step_every_channel():
    u = standard_inputs(4, 1.0, 3600.0, 5.0, 2.0)
    assert u.shape == (3600, 5)
    for j in range(5):
        steps = np.flatnonzero(np.diff(u[:, j]) != 0)
        assert steps.size >= 1, f"input {j} never steps"
    assert u[0].tolist() == [0.0] * 5 and u[:, 4].max() == 2.0 and u[:, :4].max() == 5.0


def test_export_higher_order_other_segments(fmu_dir):
    from workbench.fmu import export_fmu

    path = export_fmu(ExportConfig(order=2, segments=3, kind="cs", fmi=3), fmu_dir / "m2s3.fmu")
    report = validate_fmu(path, duration=600.0)
    assert report.order == 2 and report.segments == 3
    assert report.problems == [] and report.max_abs_error < 1e-9
