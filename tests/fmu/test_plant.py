"""FmuPlant: the Plant protocol over CS and ME FMUs, against the internal midr:3 plant."""

from __future__ import annotations

import shutil

import numpy as np
import pytest

from workbench.fmi.plant import FmuPlant
from workbench.fmu.validate import standard_inputs
from workbench.model.rod import Rod
from workbench.plants import Plant, make_plant


def _run(plant, u):
    y0 = plant.reset()
    return y0, np.array([plant.step(row) for row in u])


@pytest.fixture(scope="module")
def inputs():
    return standard_inputs(4, 1.0, 600.0)


@pytest.fixture(scope="module")
def reference(inputs):
    ref = make_plant("midr:3", Rod.paper(), 1.0)
    try:
        return _run(ref, inputs)[1]
    finally:
        ref.stop()


@pytest.mark.parametrize("name", ["cs3_fmu", "cs2_fmu", "me3_fmu"])
def test_protocol_and_agreement(name, request, inputs, reference):
    with FmuPlant(request.getfixturevalue(name)) as plant:
        assert isinstance(plant, Plant)
        info = plant.describe()
        assert info.sample_time == 1.0
        assert [s.name for s in info.inputs] == ["Qdot_1", "Qdot_2", "Qdot_3", "Qdot_4", "theta_a"]
        assert [s.unit for s in info.outputs] == ["K"] * 4
        assert info.details["kind"] == name[:2]
        y0, y = _run(plant, inputs)
        assert np.array_equal(y0, np.zeros(4))
        assert np.max(np.abs(y - reference)) < 1e-6
        # a second trial from reset is the same trial
        _, again = _run(plant, inputs)
        assert np.array_equal(again, y)


def test_factory_builds_the_fmu_plant(cs3_fmu):
    plant = make_plant(f"fmu:{cs3_fmu}", sample_time=1.0)
    try:
        assert isinstance(plant, FmuPlant)
        assert plant.describe().name == f"fmu:{cs3_fmu.name}"
    finally:
        plant.stop()


def test_parameters_override_matches_a_changed_rod(cs2_fmu, inputs):
    rod = Rod.paper().with_params({"conductivity": 80.0, "convection": 100.0})
    ref = make_plant("midr:3", rod, 1.0)
    with FmuPlant(cs2_fmu, parameters={"conductivity": 80.0, "convection": 100.0}) as plant:
        assert plant.parameters["conductivity"] == 80.0
        y = _run(plant, inputs)[1]
    y_ref = _run(ref, inputs)[1]
    ref.stop()
    y_paper = _run(make_plant("midr:3", Rod.paper(), 1.0), inputs)[1]
    assert np.max(np.abs(y - y_ref)) < 1e-9
    assert np.max(np.abs(y - y_paper)) > 1e-2  # the override did something


def test_other_sample_time(cs3_fmu):
    u = standard_inputs(4, 2.5, 500.0)
    ref = make_plant("midr:3", Rod.paper(), 2.5)
    with FmuPlant(cs3_fmu, sample_time=2.5) as plant:
        assert np.max(np.abs(_run(plant, u)[1] - _run(ref, u)[1])) < 1e-9


def test_misuse_is_refused(cs3_fmu):
    plant = FmuPlant(cs3_fmu)
    with pytest.raises(RuntimeError, match="before reset"):
        plant.step(np.zeros(5))
    plant.reset()
    with pytest.raises(ValueError, match="shape"):
        plant.step(np.zeros(4))
    plant.stop()
    plant.stop()  # idempotent
    with pytest.raises(RuntimeError, match="stopped"):
        plant.reset()


def test_variable_communication_step_sizes(cs3_fmu):
    """The CS FMU re-discretises when the step size changes (fmpy's own slave, no FmuPlant)."""
    import fmpy
    from fmpy.fmi3 import FMU3Slave

    from workbench.model.midr import MIDR
    from workbench.plants import zoh

    md = fmpy.read_model_description(str(cs3_fmu))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    unzip = fmpy.extract(str(cs3_fmu))
    fmu = FMU3Slave(
        guid=md.guid,
        unzipDirectory=unzip,
        modelIdentifier=md.coSimulation.modelIdentifier,
        instanceName="steps",
    )
    fmu.instantiate()
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    a, b, c = MIDR(3).build(4).matrices(Rod.paper())
    x, t = np.zeros(a.shape[0]), 0.0
    u = np.array([5.0, 0.0, 2.0, 0.0, 1.0])
    fmu.setFloat64([vr[f"Qdot_{i}"] for i in range(1, 5)] + [vr["theta_a"]], list(u))
    for h in (1.0, 2.0, 0.5, 0.5, 3.0, 1.0):
        fmu.doStep(currentCommunicationPoint=t, communicationStepSize=h)
        t += h
        ad, bd = zoh(a, b, h)
        x = ad @ x + bd @ u
        y = fmu.getFloat64([vr[f"theta_mid_{i}"] for i in range(1, 5)])
        assert np.max(np.abs(np.array(y) - c @ x)) < 1e-12
    fmu.terminate()
    fmu.freeInstance()
    fmu.freeLibrary()
    shutil.rmtree(unzip, ignore_errors=True)


@pytest.mark.parametrize("version", ["2", "3"])
def test_initialization_mode_is_kept_in_order(version, cs2_fmu, cs3_fmu):
    """Both interfaces share one state machine (cs_core.h): enter, exit, then no parameters."""
    import fmpy
    from fmpy.fmi1 import FMICallException
    from fmpy.fmi2 import FMU2Slave
    from fmpy.fmi3 import FMU3Slave

    path = cs2_fmu if version == "2" else cs3_fmu
    md = fmpy.read_model_description(str(path))
    length = next(v.valueReference for v in md.modelVariables if v.name == "length")
    unzip = fmpy.extract(str(path))
    cls = FMU2Slave if version == "2" else FMU3Slave
    fmu = cls(
        guid=md.guid,
        unzipDirectory=unzip,
        modelIdentifier=md.coSimulation.modelIdentifier,
        instanceName="modes",
    )
    set_real = fmu.setReal if version == "2" else fmu.setFloat64
    try:
        fmu.instantiate()
        if version == "2":
            fmu.setupExperiment(startTime=0.0)
        with pytest.raises(FMICallException, match="error"):
            fmu.exitInitializationMode()  # not entered
        set_real([length], [0.3])  # parameters may be set before initialization
        fmu.enterInitializationMode()
        with pytest.raises(FMICallException, match="error"):
            fmu.enterInitializationMode()  # twice
        fmu.exitInitializationMode()
        with pytest.raises(FMICallException, match="error"):
            set_real([length], [0.4])  # and not after it
        fmu.doStep(currentCommunicationPoint=0.0, communicationStepSize=1.0)
        fmu.terminate()
    finally:
        fmu.freeInstance()
        fmu.freeLibrary()
        shutil.rmtree(unzip, ignore_errors=True)
