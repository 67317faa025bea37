"""Faults give one clear message naming the FMU and the variable."""

from __future__ import annotations

import os
import shutil
import zipfile

import fmpy
import numpy as np
import pytest

from workbench.cli import main
from workbench.fmi.errors import FmuError, FmuRuntimeError
from workbench.fmi.mapping import FmuMap, MappedVariable, load_map
from workbench.fmi.plant import FmuPlant


def _rewrite(src, dst, rename=None, drop=None, replace=None):
    """Copy an FMU archive, renaming, dropping or rewriting members."""
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for item in zin.infolist():
            name = item.filename
            if drop and drop(name):
                continue
            data = zin.read(name)
            if replace and name in replace:
                data = replace[name](data)
            zout.writestr(rename(name) if rename else name, data)
    return dst


def test_missing_file(tmp_path):
    with pytest.raises(FmuError, match="no such FMU file"):
        FmuPlant(tmp_path / "nothing.fmu")


def test_not_a_zip(tmp_path):
    bad = tmp_path / "bad.fmu"
    bad.write_text("not an archive")
    with pytest.raises(FmuError, match=r"^bad\.fmu: is not an FMU \(not a zip archive\)$"):
        FmuPlant(bad)


def test_no_model_description(cs3_fmu, tmp_path):
    dst = _rewrite(cs3_fmu, tmp_path / "nomd.fmu", drop=lambda n: n == "modelDescription.xml")
    with pytest.raises(FmuError, match="no modelDescription.xml"):
        FmuPlant(dst)


def test_corrupt_model_description(cs3_fmu, tmp_path):
    dst = _rewrite(
        cs3_fmu, tmp_path / "xml.fmu", replace={"modelDescription.xml": lambda d: d[: len(d) // 2]}
    )
    with pytest.raises(FmuError, match="xml.fmu: has an invalid modelDescription.xml"):
        FmuPlant(dst)


def test_no_binary_for_this_platform(cs3_fmu, tmp_path):
    here = f"binaries/{fmpy.platform_tuple}/"
    dst = _rewrite(
        cs3_fmu,
        tmp_path / "win.fmu",
        rename=lambda n: n.replace(here, "binaries/x86_64-windows/").replace(".so", ".dll"),
    )
    with pytest.raises(FmuError) as err:
        FmuPlant(dst)
    msg = str(err.value)
    assert msg.startswith("win.fmu: has no binary for this platform (x86_64-linux)")
    assert "x86_64-windows" in msg and "sources" in msg


def test_corrupt_binary(cs3_fmu, tmp_path, capsys):
    here = f"binaries/{fmpy.platform_tuple}/"
    dst = _rewrite(
        cs3_fmu,
        tmp_path / "junk.fmu",
        replace={n: (lambda d: b"not a shared library") for n in _members(cs3_fmu, here)},
    )
    cwd = os.getcwd()
    with pytest.raises(FmuError, match=r"^junk\.fmu: its binary cannot be loaded: "):
        FmuPlant(dst)
    assert os.getcwd() == cwd
    code = main(["fmu", "validate", str(dst)])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1
    assert "junk.fmu: its binary cannot be loaded" in err
    assert os.getcwd() == cwd
    code = main(["simulate", "--plant", f"fmu:{dst}", "--out", str(tmp_path / "run")])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "its binary cannot be loaded" in err
    assert not (tmp_path / "run").exists() and os.getcwd() == cwd


def _members(fmu, prefix):
    with zipfile.ZipFile(fmu) as zf:
        return [n for n in zf.namelist() if n.startswith(prefix) and not n.endswith("/")]


def test_mapped_variable_that_does_not_exist(cs3_fmu):
    fmap = FmuMap.default(4)
    wrong = FmuMap(
        fmap.inputs,
        fmap.outputs[:3] + (MappedVariable("theta_mid_4", "T_end", "K"),),
        fmap.parameters,
    )
    with pytest.raises(
        FmuError, match=r"cs3\.fmu: has no variable 'T_end' \(mapped to theta_mid_4\)"
    ) as err:
        FmuPlant(cs3_fmu, fmu_map=wrong)
    assert err.value.variable == "T_end"


def test_unit_mismatch_between_map_and_fmu(vendor_fmu, vendor_map, tmp_path):
    text = vendor_map.read_text().replace(
        'theta_mid_2 = { variable = "T_sensor2", unit = "degC" }',
        'theta_mid_2 = { variable = "T_sensor2", unit = "K" }',
    )
    (tmp_path / "m.toml").write_text(text)
    with pytest.raises(FmuError, match="variable 'T_sensor2' has unit 'degC' but the map says 'K'"):
        FmuPlant(vendor_fmu, tmp_path / "m.toml")


@pytest.mark.parametrize(
    ("old", "new", "message"),
    [
        ('unit = "%", full_scale = 12.0 }\nQdot_2', 'unit = "degC" }\nQdot_2', "does not measure"),
        ('unit = "%", full_scale = 12.0 }\nQdot_2', 'unit = "%" }\nQdot_2', "needs full_scale"),
        ('unit = "mm" }\nwidth', 'unit = "kg" }\nwidth', "unit 'kg'"),
        ("[outputs]", "[outputz]", "unknown table"),
        (
            'theta_mid_4 = { variable = "T_sensor4", unit = "degC" }\n',
            "",
            "one of each per segment",
        ),
        ("start = 21.5", "start = nan", "start must be a finite number"),
    ],
)
def test_bad_map_entries(vendor_map, tmp_path, old, new, message):
    text = vendor_map.read_text()
    assert old in text
    (tmp_path / "m.toml").write_text(text.replace(old, new, 1))
    with pytest.raises(FmuError, match=message) as err:
        load_map(tmp_path / "m.toml")
    assert str(err.value).startswith("m.toml: ")


def test_missing_map_file(cs3_fmu, tmp_path):
    with pytest.raises(FmuError, match="no such map file"):
        FmuPlant(cs3_fmu, tmp_path / "none.toml")


def test_failing_do_step_mid_trial(cs2_fmu):
    with FmuPlant(cs2_fmu) as plant:
        plant.reset()
        for _ in range(10):
            plant.step(np.array([1.0, 0, 0, 0, 0]))
        with pytest.raises(
            FmuRuntimeError, match=r"cs2\.fmu: fmi2DoStep returned Error at t = 10 s"
        ):
            plant.step(np.array([np.nan, 0, 0, 0, 0]))


def test_inf_input_mid_trial_stops_the_integration(me3_fmu):
    with FmuPlant(me3_fmu) as plant:
        plant.reset()
        plant.step(np.zeros(5))
        with pytest.raises(FmuRuntimeError) as err:
            plant.step(np.array([0, 0, np.inf, 0, 0]))
    assert isinstance(err.value, RuntimeError)
    assert str(err.value).startswith("me3.fmu: integration failed at t = 1 s")


def test_nan_output_mid_trial_names_the_variable(me3_fmu, monkeypatch):
    """An FMU that returns a non-finite output: the error names that output and the time."""
    with FmuPlant(me3_fmu) as plant:
        plant.reset()
        plant.step(np.zeros(5))
        driver = plant._driver
        real = driver.step

        def third_output_nan(dt):
            y = np.array(real(dt), dtype=float)
            y[2] = np.nan
            return y

        monkeypatch.setattr(driver, "step", third_output_nan)
        with pytest.raises(FmuRuntimeError) as err:
            plant.step(np.zeros(5))
    assert err.value.variable == "theta_mid_3"
    assert str(err.value).startswith("me3.fmu: output 'theta_mid_3' is nan at t = 2 s")


def test_parameter_that_breaks_the_model(vendor_fmu, vendor_map, tmp_path):
    """A zero height divides by zero in the FMU: refused at initialization or the first step."""
    text = vendor_map.read_text().replace(
        'height = { variable = "H_rod", unit = "mm" }',
        'height = { variable = "H_rod", unit = "mm", start = 0.0 }',
    )
    (tmp_path / "m.toml").write_text(text)
    with FmuPlant(vendor_fmu, tmp_path / "m.toml") as plant, pytest.raises(FmuRuntimeError) as err:
        plant.reset()
        plant.step(np.zeros(5))
    assert "vendor.fmu" in str(err.value)


def test_copy_is_independent(cs3_fmu, tmp_path):
    """Two plants on copies of one FMU run side by side (no shared state)."""
    other = shutil.copy(cs3_fmu, tmp_path / "copy.fmu")
    with FmuPlant(cs3_fmu) as a, FmuPlant(other) as b:
        a.reset()
        b.reset()
        ya = a.step(np.array([5.0, 0, 0, 0, 0]))
        yb = b.step(np.zeros(5))
        assert ya[0] > 0 and yb[0] == 0


def test_workbench_metadata_that_is_not_utf8(cs3_fmu, tmp_path):
    dst = _rewrite(
        cs3_fmu, tmp_path / "meta.fmu", replace={"resources/workbench.json": lambda d: b"\xff" + d}
    )
    with pytest.raises(
        FmuError, match=r"^meta\.fmu: has a resources/workbench.json that is not UTF-8 text"
    ):
        FmuPlant(dst)


def test_a_failed_validation_run_reports_no_errors_rather_than_zeros(cs3_fmu, monkeypatch):
    import json

    from workbench.fmu.validate import validate_fmu

    real = FmuPlant.step
    steps = []

    def fails_at_the_fourth(self, inputs):
        steps.append(1)
        if len(steps) == 4:
            raise FmuRuntimeError(self.describe().name, "fmi3DoStep returned Error at t = 3 s")
        return real(self, inputs)

    monkeypatch.setattr(FmuPlant, "step", fails_at_the_fourth)
    report = validate_fmu(cs3_fmu, duration=60.0)
    assert not report.passed and report.max_abs_error is None
    assert report.max_abs_error_per_output is None
    assert any("simulation failed" in p for p in report.problems)
    doc = json.loads(json.dumps(report.as_dict()))
    assert doc["max_abs_error"] is None and doc["max_abs_error_per_output"] is None


def test_fmi2_messages_reach_their_own_plant(cs2_fmu):
    """fmpy's message-formatting proxy keeps one logger for all FMI 2 instances."""
    first = FmuPlant(cs2_fmu)
    second = FmuPlant(cs2_fmu)
    try:
        first.reset()
        second.reset()
        with pytest.raises(FmuRuntimeError, match=r"\(FMU: .*not finite"):
            first.step(np.array([np.nan, 0, 0, 0, 0]))
        assert second._driver.messages == []
    finally:
        second.stop()
        first.stop()


def test_a_freed_fmi2_plant_leaves_no_dangling_logger(cs2_fmu):
    """Once a plant is gone, another FMI 2 instance can still log (no crash)."""
    import subprocess
    import sys

    code = (
        "import gc, numpy as np\n"
        "from workbench.fmi.plant import FmuPlant\n"
        "from workbench.fmi.errors import FmuRuntimeError\n"
        f"first = FmuPlant({str(cs2_fmu)!r}); first.reset()\n"
        f"second = FmuPlant({str(cs2_fmu)!r}); second.reset(); second.stop()\n"
        "del second; gc.collect()\n"
        "try:\n"
        "    first.step(np.array([np.nan, 0, 0, 0, 0]))\n"
        "except FmuRuntimeError as exc:\n"
        "    print(exc)\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr[-500:]
    assert "fmi2DoStep returned Error" in done.stdout and "(FMU: " in done.stdout
