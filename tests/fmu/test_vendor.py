"""A vendor-style FMU (other names, degC, percent duty, mm, FMI 2 CS) through a map file."""

from __future__ import annotations

import fmpy
import numpy as np
import pytest

from workbench.fmi.errors import FmuError
from workbench.fmi.mapping import load_map
from workbench.fmi.plant import FmuPlant
from workbench.fmu.validate import validate_fmu
from workbench.model.rod import Rod
from workbench.plants import make_plant


def test_vendor_fmu_speaks_its_own_language(vendor_fmu):
    md = fmpy.read_model_description(str(vendor_fmu))
    assert md.fmiVersion == "2.0" and md.coSimulation is not None
    by = {v.name: v for v in md.modelVariables}
    assert by["T_sensor1"].unit == "degC" and by["Peltier1_duty"].unit == "%"
    assert by["L_rod"].unit == "mm" and float(by["L_rod"].start) == pytest.approx(320.0)
    assert float(by["T_ambient"].start) == 21.5
    assert "Qdot_1" not in by and "theta_mid_1" not in by


def test_vendor_fmu_validates_through_its_map(vendor_fmu, vendor_map):
    report = validate_fmu(vendor_fmu, vendor_map)
    assert report.problems == []
    assert report.fmi_version == "2.0" and report.kind == "cs"
    # the map's start value of k_rod (60 W/(m K)) reaches the FMU and the reference rod
    assert report.parameters["conductivity"] == 60.0
    assert report.max_abs_error < 1e-6


def test_conversions_against_fmpy_and_the_internal_model(vendor_fmu, vendor_map):
    """Independent of the map code: fmpy drives the vendor FMU in its own units."""
    result = fmpy.simulate_fmu(
        str(vendor_fmu), stop_time=600.0, output_interval=1.0,
        start_values={"Peltier1_duty": 50.0, "T_ambient": 21.5},
    )  # fmt: skip
    ref = make_plant("midr:3", Rod.paper(), 1.0)
    ref.reset()
    y_ref = np.array([ref.step(np.array([6.0, 0, 0, 0, 0])) for _ in range(600)])
    # 50 % of 12 W is 6 W; degC absolute minus the 21.5 degC start is K relative
    assert np.max(np.abs(result["T_sensor1"][1:] - 21.5 - y_ref[:, 0])) < 1e-9
    # and the same through the plant with the map (conductivity 55 as exported)
    entries = load_map(vendor_map)
    plain = type(entries)(
        entries.inputs,
        entries.outputs,
        tuple(m for m in entries.parameters if m.signal != "conductivity"),
        entries.source,
    )
    with FmuPlant(vendor_fmu, fmu_map=plain) as plant:
        plant.reset()
        y = np.array([plant.step(np.array([6.0, 0, 0, 0, 0])) for _ in range(600)])
    assert np.max(np.abs(y - y_ref)) < 1e-9


def test_exported_vendor_fmu_is_understood_without_a_map(vendor_fmu):
    """The exporter records the interface in the FMU, so its own FMUs need no map."""
    report = validate_fmu(vendor_fmu)
    assert report.problems == [] and report.max_abs_error < 1e-6
    assert report.parameters["conductivity"] == 55.0  # as exported: no map, no override


def test_foreign_fmu_without_map_is_refused(vendor_fmu, tmp_path):
    """Without the workbench's record (a true vendor FMU) the names must come from a map."""
    import zipfile

    foreign = tmp_path / "foreign.fmu"
    with zipfile.ZipFile(vendor_fmu) as zin, zipfile.ZipFile(foreign, "w") as zout:
        for name in zin.namelist():
            if name != "resources/workbench.json":
                zout.writestr(name, zin.read(name))
    with pytest.raises(FmuError, match="has no input 'Qdot_1'.*--map") as err:
        FmuPlant(foreign)
    assert err.value.fmu == "foreign.fmu"
