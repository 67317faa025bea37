"""``workbench fmu export`` and ``workbench fmu validate`` on the command line."""

from __future__ import annotations

import json

from workbench.cli import main


def test_export_then_validate_json(tmp_path, capsys):
    out = tmp_path / "build" / "rod.fmu"
    out.parent.mkdir()  # an output file's folder must exist (issue 17)
    assert main(["fmu", "export", "--kind", "cs", "--fmi", "2", "--out", str(out), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["fmi_version"] == "2.0" and info["kind"] == "cs" and out.is_file()
    assert main(["fmu", "validate", str(out), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert {"problems", "max_abs_error", "fmi_version", "kind"} <= set(doc)
    assert doc["problems"] == [] and doc["max_abs_error"] < 1e-6
    assert doc["fmi_version"] == "2.0" and doc["kind"] == "cs"


def test_validate_human_output_with_map(vendor_fmu, vendor_map, capsys):
    assert main(["fmu", "validate", str(vendor_fmu), "--map", str(vendor_map)]) == 0
    text = capsys.readouterr().out
    assert "fmpy: no problems" in text and text.rstrip().endswith("PASSED")


def test_me_fmi2_is_one_line_and_exit_2(tmp_path, capsys):
    code = main(["fmu", "export", "--kind", "me", "--fmi", "2", "--out", str(tmp_path / "x.fmu")])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1
    assert "--fmi must be 3 with --kind me" in err and "--kind cs offers FMI 2 and 3" in err
    assert not (tmp_path / "x.fmu").exists()


def test_bad_file_and_bad_map_are_one_line_and_exit_2(tmp_path, cs3_fmu, capsys):
    assert main(["fmu", "validate", str(tmp_path / "none.fmu")]) == 2
    assert capsys.readouterr().err.strip().endswith("none.fmu: no such FMU file")
    (tmp_path / "m.toml").write_text("[inputs]\nQdot_1 = 3\n")
    assert main(["fmu", "validate", str(cs3_fmu), "--map", str(tmp_path / "m.toml")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "m.toml: inputs.Qdot_1 must be" in err


def test_bad_order_is_an_option_error(tmp_path, capsys):
    assert main(["fmu", "export", "--order", "0", "--out", str(tmp_path / "x.fmu")]) == 2
    assert "--order must be an integer >= 1" in capsys.readouterr().err


def test_an_out_that_cannot_be_written_is_one_line_and_exit_2(tmp_path, capsys):
    (tmp_path / "file").write_text("")
    for out, allowed in [
        (tmp_path / "file" / "x.fmu", "a file in a folder that exists"),
        (tmp_path / "none" / "x.fmu", "a file in a folder that exists"),
        (tmp_path, "a file name ending in .fmu, not a folder"),
        (f"{tmp_path}/", "a file name ending in .fmu, not a folder"),
        (tmp_path / "x.zip", "a file name ending in .fmu"),
    ]:
        assert main(["fmu", "export", "--out", str(out)]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and f"--out must be {allowed}" in err
