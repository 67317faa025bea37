"""Bad FMU archives, descriptions, maps and export recipes: one line naming the file and
what is wrong (exit 2 on the command line), before any binary is loaded."""

from __future__ import annotations

import errno
import stat
import zipfile
from pathlib import Path

import pytest

from workbench.cli import main
from workbench.core import defaults
from workbench.fmi.errors import ConfigFileError, ExportError, FmuError
from workbench.fmi.plant import FmuPlant
from workbench.fmu import ExportConfig, export_fmu, load_export_config

from .conftest import build_faulty, faulty_description


def _with_members(src: Path, dst: Path, members: list[tuple[zipfile.ZipInfo | str, bytes]]):
    """Copy an FMU and add members (name or ZipInfo, data)."""
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w", zipfile.ZIP_DEFLATED) as zout:
        for item in zin.infolist():
            zout.writestr(item, zin.read(item))
        for info, data in members:
            zout.writestr(info, data)
    return dst


def _one_line(capsys) -> str:
    err = capsys.readouterr().err
    assert err.count("\n") == 1, err
    return err


# -- the model description against the FMI schema, before the binary ----------------------


def test_a_description_that_fails_the_schema_is_refused_before_the_binary_loads(
    fmu_dir, fmu_log, capsys
):
    bad = build_faulty(fmu_dir, "schema", 0, faulty_description(extra_root_attr=' colour="red"'))
    with pytest.raises(FmuError) as err:
        FmuPlant(bad)
    msg = str(err.value)
    assert msg.startswith("schema.fmu: has a modelDescription.xml that fails the FMI schema")
    assert "colour" in msg and "\n" not in msg
    assert "load" not in fmu_log()  # the library's constructor never ran
    assert main(["fmu", "validate", str(bad)]) == 2
    assert "fails the FMI schema check" in _one_line(capsys)
    assert "load" not in fmu_log()


def test_variables_sharing_a_value_reference_are_refused_at_bind_time(fmu_dir):
    shared = build_faulty(fmu_dir, "shared", 0, faulty_description(theta_a_vr=1))
    with pytest.raises(FmuError) as err:
        FmuPlant(shared)
    assert str(err.value) == (
        "shared.fmu: variables 'Qdot_1' (mapped to Qdot_1) and 'theta_a' (mapped to "
        "theta_a) share the value reference 1: one FMU variable under two names; refused"
    )


def test_an_input_aliasing_an_output_is_refused(cs2_fmu, tmp_path):
    """FMI 2 allows aliases, but not an input that is also an output under another name."""
    with zipfile.ZipFile(cs2_fmu) as zf:
        xml = zf.read("modelDescription.xml").decode()
    vr_of = {
        line.split('name="')[1].split('"')[0]: line.split('valueReference="')[1].split('"')[0]
        for line in xml.splitlines()
        if "<ScalarVariable" in line
    }
    xml = xml.replace(
        f'name="theta_mid_2" valueReference="{vr_of["theta_mid_2"]}"',
        f'name="theta_mid_2" valueReference="{vr_of["Qdot_2"]}"',
    )
    dst = tmp_path / "alias.fmu"
    with zipfile.ZipFile(cs2_fmu) as zin, zipfile.ZipFile(dst, "w") as zout:
        for item in zin.infolist():
            data = xml.encode() if item.filename == "modelDescription.xml" else zin.read(item)
            zout.writestr(item, data)
    with pytest.raises(FmuError, match=r"'Qdot_2' .* and 'theta_mid_2' .* share the value"):
        FmuPlant(dst)


# -- zip archives: names and sizes ---------------------------------------------------------


def _symlink(name: str) -> zipfile.ZipInfo:
    info = zipfile.ZipInfo(name)
    info.external_attr = (stat.S_IFLNK | 0o777) << 16
    return info


@pytest.mark.parametrize(
    ("member", "why"),
    [
        ("/etc/evil.so", "an absolute path"),
        ("resources/../../evil", "a '..' component"),
        ("resources\\evil", "a backslash"),
        ("c:/evil", "a drive letter"),
        (_symlink("resources/link"), "a symbolic link"),
        ("modelDescription.xml", "twice"),
    ],
)
def test_unsafe_member_names_are_refused(faulty, tmp_path, capsys, member, why):
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # zipfile warns of the duplicate name
        bad = _with_members(faulty("ok"), tmp_path / "bad.fmu", [(member, b"x")])
    with pytest.raises(FmuError, match=why) as err:
        FmuPlant(bad)
    assert str(err.value).startswith("bad.fmu: ") and str(err.value).endswith("refused")
    code = main(["simulate", "--plant", f"fmu:{bad}", "--out", str(tmp_path / "run")])
    assert code == 2 and why.split()[-1] in _one_line(capsys)


def test_a_member_that_expands_beyond_the_limit_is_refused(faulty, tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(defaults, "FMU_MAX_MEMBER_BYTES", 4 * 2**20)
    bomb = _with_members(faulty("ok"), tmp_path / "bomb.fmu", [("resources/z", bytes(8 << 20))])
    assert bomb.stat().st_size < 100_000  # 8 MiB of zeros in a few kB
    with pytest.raises(FmuError) as err:
        FmuPlant(bomb)
    assert str(err.value) == (
        "bomb.fmu: member 'resources/z' expands to 8388608 bytes, more than the limit of "
        "4194304 bytes (workbench.core.defaults.FMU_MAX_MEMBER_BYTES); refused"
    )
    assert main(["fmu", "validate", str(bomb)]) == 2
    assert "FMU_MAX_MEMBER_BYTES" in _one_line(capsys)


def test_the_total_expanded_size_and_member_count_are_capped(faulty, tmp_path, monkeypatch):
    monkeypatch.setattr(defaults, "FMU_MAX_TOTAL_BYTES", 5 * 2**20)
    parts = [(f"resources/z{i}", bytes(2 << 20)) for i in range(3)]
    big = _with_members(faulty("ok"), tmp_path / "big.fmu", parts)
    with pytest.raises(FmuError, match=r"expands to \d+ bytes in all, more than the limit of "):
        FmuPlant(big)
    monkeypatch.setattr(defaults, "FMU_MAX_MEMBERS", 5)
    many = _with_members(faulty("ok"), tmp_path / "many.fmu", [(f"r/{i}", b"") for i in range(5)])
    with pytest.raises(FmuError, match=r"has 7 members, more than the limit of 5"):
        FmuPlant(many)


def test_extraction_counts_the_bytes_it_writes(faulty, tmp_path, monkeypatch):
    """A header may understate a member's size: the bytes produced are counted too."""
    from workbench.fmi.archive import extract_fmu, open_fmu

    fmu = _with_members(faulty("ok"), tmp_path / "x.fmu", [("resources/z", bytes(3 << 20))])
    archive = open_fmu(fmu)
    monkeypatch.setattr(defaults, "FMU_MAX_TOTAL_BYTES", 2 * 2**20)
    monkeypatch.setattr("workbench.fmi.archive._check_members", lambda p, zf: zf.infolist())
    (tmp_path / "out").mkdir()
    with pytest.raises(FmuError, match="expands beyond the limits"):
        extract_fmu(archive, tmp_path / "out")


# -- maps ----------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("old", "new", "message"),
    [
        (
            'unit = "degC" }',
            'unit = ["degC"] }',
            r"outputs.theta_mid_1: unit must be a string, got \[",
        ),
        ('variable = "T_sensor1"', "variable = 3", "variable must be a non-empty name, got 3"),
        ("full_scale = 12.0", "full_scale = inf", "full_scale must be a finite number, got inf"),
        ("full_scale = 12.0", "full_scale = true", "full_scale must be a finite number"),
    ],
)
def test_map_values_of_the_wrong_type_are_one_line(
    vendor_fmu, vendor_map, tmp_path, capsys, old, new, message
):
    text = vendor_map.read_text()
    assert old in text
    (tmp_path / "m.toml").write_text(text.replace(old, new, 1))
    with pytest.raises(FmuError, match=message) as err:
        FmuPlant(vendor_fmu, tmp_path / "m.toml")
    assert str(err.value).startswith("m.toml: ")
    args = ["simulate", "--plant", f"fmu:{vendor_fmu}", "--map", str(tmp_path / "m.toml")]
    assert main([*args, "--out", str(tmp_path / "run")]) == 2
    assert "m.toml: " in _one_line(capsys)


def test_a_map_that_is_not_utf8(vendor_fmu, tmp_path):
    (tmp_path / "m.toml").write_bytes(b"[inputs]\n\xff = 1\n")
    with pytest.raises(FmuError, match=r"^m\.toml: is not UTF-8 text"):
        FmuPlant(vendor_fmu, tmp_path / "m.toml")


# -- export recipes ------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("[model]\norder = nan\n", "[model] order must be an integer, got nan"),
        ("[model]\norder = inf\n", "[model] order must be an integer, got inf"),
        ("[model]\nsample_time = nan\n", "[model] sample_time must be a finite number, got nan"),
        ("[model]\nsegments = 0\n", "[model] segments must be an integer >= 1, got 0"),
        ("[model]\nkind = ['cs']\n", "[model] kind must be a string, got ['cs']"),
        ("[interface]\nambient_start = nan\n", "[interface] ambient_start must be a finite"),
        ("[interface]\nheat_flow_unit = ['W']\n", "[interface] heat_flow_unit must be a string"),
        ("[interface]\nheat_flow_unit = '%'\nfull_scale = inf\n", "[interface] full_scale"),
        (
            "[interface.parameters]\nlength = { name = 'L', unit = ['mm'] }\n",
            "[interface.parameters] length.unit must be a string",
        ),
        ("model = 3\n", "model must be a table, got 3"),
        ("[model]\ncolour = 'red'\n", "[model] colour must be a key among"),
        ("[model]\nrod = 'nowhere.toml'\n", "[model] rod must be an existing rod file"),
    ],
)
def test_export_recipe_errors_name_the_key_and_the_file(tmp_path, capsys, text, message):
    recipe = tmp_path / "recipe.toml"
    recipe.write_text(text)
    with pytest.raises(ConfigFileError) as err:
        load_export_config(recipe)
    assert str(err.value) == f"{recipe}: {message}" or str(err.value).startswith(
        f"{recipe}: {message}"
    )
    code = main(["fmu", "export", "--config", str(recipe), "--out", str(tmp_path / "x.fmu")])
    line = _one_line(capsys)
    assert code == 2 and f"{recipe}: {message}" in line and "--" not in line.split("error:")[1]


def test_a_recipe_that_is_not_utf8_is_one_line(tmp_path, capsys):
    recipe = tmp_path / "recipe.toml"
    recipe.write_bytes(b"\xff\xfe[model]\n")
    code = main(["fmu", "export", "--config", str(recipe), "--out", str(tmp_path / "x.fmu")])
    assert code == 2 and "recipe.toml: is not UTF-8 text" in _one_line(capsys)


def test_command_line_overrides_keep_their_flag(tmp_path):
    with pytest.raises(ValueError) as err:
        load_export_config(None, order=0)
    assert not isinstance(err.value, ConfigFileError) and err.value.option == "order"


# -- export on a full disk, and its build folder -------------------------------------------


def test_a_full_disk_during_export_is_one_line_and_leaves_no_build_folder(
    tmp_path, monkeypatch, capsys
):
    import tempfile

    scratch = tmp_path / "scratch"
    scratch.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(scratch))

    def full(self, *args, **kwargs):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(zipfile.ZipFile, "write", full)
    with pytest.raises(ExportError, match="No space left on device") as err:
        export_fmu(ExportConfig(), tmp_path / "rod.fmu")
    assert "set TMPDIR" in str(err.value)
    assert list(scratch.iterdir()) == [] and not (tmp_path / "rod.fmu").exists()
    code = main(["fmu", "export", "--out", str(tmp_path / "rod.fmu")])
    assert code == 1 and "No space left on device" in _one_line(capsys)
    assert list(scratch.iterdir()) == []


def test_the_build_folder_goes_on_ctrl_c(tmp_path, monkeypatch):
    import tempfile

    import workbench.fmu.cs as cs

    scratch = tmp_path / "scratch"
    scratch.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(scratch))

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(cs, "compile_library", interrupted)
    with pytest.raises(KeyboardInterrupt):
        export_fmu(ExportConfig(), tmp_path / "rod.fmu")
    assert list(scratch.iterdir()) == []


def test_the_exporter_marks_its_binaries(cs3_fmu):
    import hashlib
    import json

    with zipfile.ZipFile(cs3_fmu) as zf:
        meta = json.loads(zf.read("resources/workbench.json"))
        binaries = [n for n in zf.namelist() if n.startswith("binaries/")]
        digests = {n: hashlib.sha256(zf.read(n)).hexdigest() for n in binaries}
    assert binaries and meta["binaries"] == digests
