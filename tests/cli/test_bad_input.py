"""Inputs that ended in tracebacks: each now one line naming what to change, exit 2."""

from __future__ import annotations

import pytest

from workbench.cli import main
from workbench.core import defaults


def _run(capsys, argv):
    try:
        code = main(argv)
    except SystemExit as exc:
        code = exc.code
    return code, capsys.readouterr().err


@pytest.mark.parametrize(
    ("argv", "words"),
    [
        (["model", "--param", "density=1e308"], "--param density must be a number in [1, 100000]"),
        (["loop", "--qo-state", "1e308"], "--qo-state must be a number in [1e-06, 1e+06]"),
        (["loop", "--qo-state", "1e6"], "--qo-state, --qo-disturbance, --ro must be weights"),
        (["design", "--cutoff-hz", "1e-12"], "--cutoff-hz must be a number in [5e-06, 0.5) Hz"),
        (["simulate", "--plant", "midr:31"], "--plant must be design, midr:M (M an integer from 1"),
        (
            ["design", "--grid", "100000000"],
            f"--grid must be an integer from 2 to {defaults.MAX_DESIGN_GRID}",
        ),  # fmt: skip
        (["model", "--ts", "1e-320"], "--ts must be a number in [1e-06, 10000] s"),
        (["design", "--g", "1e308"], "--g must be a number in [1e-12, 1e+06]"),
    ],
)
def test_once_a_traceback_now_one_line(capsys, tmp_path, monkeypatch, argv, words):
    monkeypatch.chdir(tmp_path)
    code, err = _run(capsys, argv)
    assert code == 2 and err.count("\n") == 1 and "Traceback" not in err, err
    assert words in err, err


def test_a_rod_file_key_is_named_by_file_and_key(capsys, tmp_path):
    from workbench.model.rod import models_dir

    f = tmp_path / "rod.toml"
    f.write_text((models_dir() / "paper_rod.toml").read_text().replace("0.040", "nan"))
    code, err = _run(capsys, ["model", "--rod", str(f)])
    assert code == 2 and err.count("\n") == 1
    assert f"{f}: parameters.width.value must be" in err and "--width" not in err


def test_the_reference_length_is_bounded(capsys, tmp_path, monkeypatch):
    monkeypatch.setattr(defaults, "MAX_REFERENCE_SAMPLES", 50)
    f = tmp_path / "r.csv"
    f.write_text("\n".join(["0.0"] * 60))
    code, err = _run(capsys, ["simulate", "--reference", str(f), "--out", str(tmp_path / "o")])
    assert code == 2 and "--reference must be a CSV file of at most 50 samples" in err, err
    assert not (tmp_path / "o").exists()


def test_trials_times_samples_is_bounded_before_the_design(capsys, tmp_path, monkeypatch):
    import workbench.design

    monkeypatch.setattr(workbench.design, "solve", lambda *a, **k: pytest.fail("designed"))
    argv = ["simulate", "--plant", "design", "--trials", "1000", "--out", str(tmp_path / "o")]
    monkeypatch.setattr(defaults, "MAX_RUN_SAMPLES", 100_000)
    code, err = _run(capsys, argv)
    assert code == 2 and err.count("\n") == 1, err
    assert "--trials must be at most 83 for a reference of 1200 samples" in err
    assert "<= 100000" in err and not (tmp_path / "o").exists()
