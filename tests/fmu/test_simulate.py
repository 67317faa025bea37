"""`workbench simulate --plant fmu:PATH [--map MAP]` gives the RMS of the midr:3 plant."""

from __future__ import annotations

import json

import numpy as np
import pytest

from workbench.cli import main

TRIALS = "3"


def _simulate(capsys, tmp_path, name, *plant_args):
    args = ["simulate", *plant_args, "--trials", TRIALS, "--json", "--out", str(tmp_path / name)]
    assert main(args) == 0
    return json.loads(capsys.readouterr().out)


@pytest.fixture(scope="module")
def internal(tmp_path_factory):
    import contextlib
    import io

    out = io.StringIO()
    tmp = tmp_path_factory.mktemp("sim")
    args = ["simulate", "--plant", "midr:3", "--trials", TRIALS, "--json", "--out", str(tmp / "m")]
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(io.StringIO()):
        assert main(args) == 0
    return json.loads(out.getvalue())


def test_cs_fmu_gives_the_rms_of_midr3(cs3_fmu, internal, capsys, tmp_path):
    doc = _simulate(capsys, tmp_path, "fmu", "--plant", f"fmu:{cs3_fmu}")
    assert len(doc["rms"]) == int(TRIALS)
    assert np.max(np.abs(np.array(doc["rms"]) - internal["rms"])) < 1e-6
    assert doc["rms"][-1] < doc["rms"][0]


def test_vendor_fmu_through_its_map(vendor_fmu, vendor_map, internal, capsys, tmp_path):
    text = vendor_map.read_text().replace(", start = 60.0 }", " }")  # the paper's rod
    (tmp_path / "map.toml").write_text(text)
    doc = _simulate(
        capsys,
        tmp_path,
        "vendor",
        "--plant",
        f"fmu:{vendor_fmu}",
        "--map",
        str(tmp_path / "map.toml"),
    )
    assert np.max(np.abs(np.array(doc["rms"]) - internal["rms"])) < 1e-6


def test_map_without_fmu_plant_is_refused(capsys, vendor_map):
    assert main(["simulate", "--plant", "midr:3", "--map", str(vendor_map)]) == 2
    assert "--map must be given only with --plant fmu:PATH" in capsys.readouterr().err
