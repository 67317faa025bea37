"""``workbench model`` and ``workbench loop``: the command-line contract."""

import json
import subprocess
import sys

import pytest

from workbench.cli import main


def _separated_radius(**weights):
    """rho(A_cl) from the regulator and observer poles (separation principle), by the API."""
    import numpy as np

    from workbench.analysis import design_model
    from workbench.innerloop import InnerLoop, InnerLoopSettings

    loop = InnerLoop.design(design_model(), InnerLoopSettings(**weights))
    poles = np.concatenate(
        [
            np.linalg.eigvals(loop.A - loop.B @ loop.Ks),
            np.linalg.eigvals(loop.Aa - loop.KL @ loop.Ca),
        ]
    )
    return float(np.abs(poles).max())


def run_json(capsys, *args):
    assert main(list(args)) == 0
    return json.loads(capsys.readouterr().out)


def test_model_json_contract(capsys):
    doc = run_json(capsys, "model", "--json", "--freq", "0,0.01,0.1")
    for key in (
        "order",
        "segments",
        "states",
        "minimal_states",
        "poles",
        "zeros",
        "rhp_zeros",
        "cancelled",
        "dc_gain",
        "discrete",
        "frequency_response",
    ):
        assert key in doc
    assert (doc["order"], doc["segments"], doc["states"], doc["minimal_states"]) == (3, 4, 13, 10)
    assert len(doc["zeros"]) == 9 and len(doc["cancelled"]) == 3
    assert doc["rhp_zeros"][0][0] == pytest.approx(0.1011, abs=5e-5)
    assert doc["discrete"]["ts"] == 1.0 and doc["discrete"]["states"] == 10
    assert doc["discrete"]["relative_degree"] == 1
    fr = doc["frequency_response"]
    assert [e["omega"] for e in fr] == [0.0, 0.01, 0.1]
    dc_model, dc_exact = fr[0]["model"], fr[0]["exact"]
    assert dc_model[0] == pytest.approx(doc["dc_gain"])
    assert dc_model[0] == pytest.approx(dc_exact[0], rel=2e-3)  # M = 3: 0.1 % at DC


def test_model_options(capsys):
    doc = run_json(
        capsys,
        "model",
        "--json",
        "--order",
        "5",
        "--segments",
        "3",
        "--input-segment",
        "3",
        "--output-segment",
        "1",
        "--param",
        "conductivity=100",
        "--ts",
        "2",
    )
    assert doc["states"] == 16 and doc["discrete"]["ts"] == 2.0


def _dc(capsys, *args):
    """DC gain of the MIDR(5) model on 3 segments, and of the exact PDE for the same options."""
    doc = run_json(
        capsys, "model", "--json", "--order", "5", "--segments", "3", "--freq", "0", *args
    )
    return doc["dc_gain"], doc["frequency_response"][0]["exact"][0]


def test_param_and_segments_change_the_model(capsys):
    """Each option reaches the model: the DC gain moves, as the exact PDE solution says it must."""
    base = _dc(capsys)
    far = _dc(capsys, "--input-segment", "3", "--output-segment", "1")
    stiff = _dc(capsys, "--param", "conductivity=100")
    both = _dc(
        capsys, "--input-segment", "3", "--output-segment", "1", "--param", "conductivity=100"
    )
    for model, exact in (base, far, stiff, both):
        assert model == pytest.approx(exact, rel=1e-4)  # the model follows the exact PDE
    # heat from the far end reaches the sensor less; better conduction carries more of it
    assert far[0] < base[0] / 3
    assert stiff[0] != pytest.approx(base[0], rel=1e-2)
    assert both[0] > 1.5 * far[0]


@pytest.mark.parametrize(
    "args,flag",
    [
        (["--order", "0"], "--order"),
        (["--segments", "0"], "--segments"),
        (["--input-segment", "5"], "--input-segment"),
        (["--output-segment", "0"], "--output-segment"),
        (["--param", "length=-1"], "--param length"),
        (["--param", "colour=3"], "--param"),
        (["--param", "length"], "--param"),
        (["--freq", "a,b"], "--freq"),
        (["--freq", "-1"], "--freq"),
        (["--ts", "0"], "--ts"),
        (["--order", "x"], "--order"),
        (["--order", "31"], "--order"),
        (["--segments", "33"], "--segments"),
        (["--freq", "1,,2"], "--freq"),
        (["--freq", "nan"], "--freq"),
        (["--ts", "1e300"], "--ts"),
        (["--param", "density=1e-300"], "--param"),
        (["--param", "length=1e400"], "--param length"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(capsys, args, flag):
    with pytest.raises(SystemExit) as exc:
        raise SystemExit(main(["model", *args]))
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and flag in err and "Traceback" not in err


def test_loop_json_contract(capsys):
    doc = run_json(capsys, "loop", "--json")
    assert doc["N"] == pytest.approx(4.8575, abs=5e-5)
    assert len(doc["Ks"]) == 10 and len(doc["KL"]) == 11
    assert doc["closed_loop_states"] == 21
    assert doc["spectral_radius"] == pytest.approx(_separated_radius(), rel=1e-9)
    assert doc["Pwy_at_cutoff"]["f_hz"] == 0.02
    assert 0.02 < doc["Pwy_at_cutoff"]["magnitude"] < 0.03


def test_console_script_entry_point():
    out = subprocess.run(
        [sys.executable, "-m", "workbench.cli", "model", "--json"],
        capture_output=True,
        text=True,
        check=True,
    )
    assert json.loads(out.stdout)["minimal_states"] == 10


def test_model_reads_another_rod_file(tmp_path, capsys):
    from workbench.rod import models_dir

    text = (models_dir() / "paper_rod.toml").read_text()
    f = tmp_path / "long.toml"
    f.write_text(text.replace('0.320, unit = "m"', '640, unit = "mm"'))
    doc = run_json(capsys, "model", "--json", "--rod", str(f))
    base = run_json(capsys, "model", "--json")
    assert doc["states"] == base["states"]
    assert doc["dc_gain"] != pytest.approx(base["dc_gain"])


def test_missing_rod_file_is_one_line(capsys):
    assert main(["model", "--rod", "no_such_rod.toml"]) == 2
    assert "--rod must be an existing rod file" in capsys.readouterr().err


def test_text_output_shows_complex_zeros_once(capsys):
    assert main(["model", "--order", "4"]) == 0
    out = capsys.readouterr().out
    assert "RHP zeros (1/s): 0.14309±0.1842j" in out


def test_mat_export_round_trip(tmp_path, capsys):
    import control as ct
    from scipy.io import loadmat

    f = tmp_path / "model.mat"
    assert main(["model", "--mat", str(f)]) == 0
    m = loadmat(f)
    assert m["full_A"].shape == (13, 13) and m["min_A"].shape == (10, 10)
    sysd = ct.ss(m["disc_A"], m["disc_B"][:, :1], m["disc_C"], 0, float(m["Ts"].item()))
    sysc = ct.ss(m["min_A"], m["min_B"][:, :1], m["min_C"], 0)
    # ZOH keeps the DC gain: an invariant between the two exported models
    assert float(ct.dcgain(sysd)) == pytest.approx(float(ct.dcgain(sysc)), rel=1e-10)
    assert [str(c[0]) for c in m["full_inputs"].ravel()] == [f"Qdot_{i}" for i in range(1, 5)] + [
        "theta_a"
    ]  # a cell array of names in MATLAB


def test_one_segment_rod_measures_its_only_midpoint(capsys):
    doc = run_json(capsys, "model", "--json", "--segments", "1", "--order", "4")
    assert doc["states"] == 5 and doc["minimal_states"] >= 1


def test_loop_accepts_large_weights_and_names_its_flags(capsys):
    doc = run_json(capsys, "loop", "--json", "--qs", "1000")
    assert doc["spectral_radius"] == pytest.approx(_separated_radius(qs_output=1000.0), rel=1e-9)
    assert main(["loop", "--qs-output", "-1"]) == 2
    assert "--qs-output must be" in capsys.readouterr().err


@pytest.mark.parametrize(
    "args", [["--taps", "201"], ["--export", "/nonexistent/dir/L.mat"], ["--export", "L.txt"]]
)
def test_design_bad_input_before_any_solve(capsys, args):
    try:  # refused by the parser (SystemExit) or by the command's check (the return code)
        code = main(["design", "--method", "proposed", "--backend", "cvxpy", *args])
    except SystemExit as exc:
        code = exc.code
    assert code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err
