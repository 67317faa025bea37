"""Study specs: parsing, units, ranges, draws, task keys, and one-line refusals before any work."""

import numpy as np
import pytest

from workbench.core.errors import OptionError
from workbench.model.rod import Rod
from workbench.sweep import parse_spec, task_key
from workbench.sweep.params import PARAMS

BASE = '[study]\nname = "t"\ncompute = ["design", "margin"]\n'


def test_grid_random_and_units():
    study = parse_spec(
        BASE
        + """
[fixed]
cutoff_hz = "15 mHz"
height = "12 mm"
[grid]
method = ["hinf-bounded", "proposed"]
g = { start = 5, stop = 20, num = 4 }
taps = { start = 6, stop = 12, step = 3 }
[random]
samples = 5
seed = 3
truth_convection = { dist = "uniform", low = "80 %", high = "120 %" }
truth_density = { dist = "lognormal", median = "7.8 g/cm^3", sigma = 0.05 }
"""
    )
    assert study.dims == ("method", "g", "taps", "sample")
    assert study.shape == (2, 4, 3, 5)
    assert len(study.tasks) == 120
    assert [a.values for a in study.axes][1:] == [(5.0, 10.0, 15.0, 20.0), (6, 9, 12)]
    t = study.tasks[0].params
    assert t["cutoff_hz"] == pytest.approx(0.015) and t["height"] == pytest.approx(0.012)
    conv = study.drawn["truth_convection"]
    assert np.all((conv >= 120.0) & (conv <= 180.0))
    assert np.median(study.drawn["truth_density"]) == pytest.approx(7800, rel=0.1)
    # the design rod stays nominal, the truth rod takes the draws, shared by every grid point
    rod = Rod.paper()
    assert all(tk.params["convection"] == rod.convection for tk in study.tasks)
    by_sample = {tk.index[-1]: tk.params["truth_convection"] for tk in study.tasks}
    assert [by_sample[i] for i in range(5)] == list(conv)
    assert len({tk.key for tk in study.tasks}) == 120


def test_draws_are_seeded_and_independent_of_key_order():
    a = parse_spec(
        BASE + "[random]\nsamples = 50\nseed = 11\ntruth_convection = "
        '{ dist = "normal", mean = 150, std = 10 }\ntruth_density = '
        '{ dist = "uniform", low = 7000, high = 8000 }\n'
    )
    b = parse_spec(
        BASE + "[random]\nseed = 11\ntruth_density = "
        '{ dist = "uniform", low = 7000, high = 8000 }\nsamples = 50\n'
        'truth_convection = { dist = "normal", mean = 150, std = 10 }\n'
    )
    c = parse_spec(
        BASE + "[random]\nsamples = 50\nseed = 12\ntruth_convection = "
        '{ dist = "normal", mean = 150, std = 10 }\ntruth_density = '
        '{ dist = "uniform", low = 7000, high = 8000 }\n'
    )
    for name in ("truth_convection", "truth_density"):
        assert np.array_equal(a.drawn[name], b.drawn[name])
        assert not np.array_equal(a.drawn[name], c.drawn[name])
    x = a.drawn["truth_convection"]
    assert abs(x.mean() - 150) < 5 and 5 < x.std() < 15
    assert [t.key for t in a.tasks] == [t.key for t in b.tasks]


def test_task_key_depends_on_parameters_groups_and_version(monkeypatch):
    params = parse_spec(BASE).tasks[0].params
    k = task_key(params, ("design",))
    assert k == task_key(dict(params), ("design",))
    assert k != task_key({**params, "g": 19.0}, ("design",))
    assert k != task_key(params, ("design", "margin"))
    import workbench.sweep.spec as spec

    monkeypatch.setattr(spec, "__version__", "99.0")
    assert k != task_key(params, ("design",))


@pytest.mark.parametrize(
    "text, where",
    [
        ("[studies]\n", "studies"),
        ('[study]\nname = "t"\ncolour = 1\n', "study.colour"),
        ('[study]\ncompute = ["design", "magic"]\n', "study.compute"),
        ("[fixed]\nalpha = 3\n", "fixed.alpha"),
        ('[fixed]\nheight = "12 furlongs"\n', "fixed.height"),
        ("[fixed]\nheight = -1\n", "fixed.height"),
        ("[fixed]\ng = 0\n", "fixed.g"),
        ("[fixed]\nomega_r = 4\n", "fixed.omega_r"),
        ('[fixed]\nmethod = "best"\n', "fixed.method"),
        ("[fixed]\ntaps = 2.5\n", "fixed.taps"),
        ("[fixed]\ncutoff_hz = 0.6\n", "cutoff_hz"),
        ("[fixed]\ninput_segment = 5\n", "input_segment"),
        ('[fixed]\nplant = "rig:x"\n', "plant"),
        ('[fixed]\nsolver = "NOSUCH"\n', "solver"),
        ("[fixed]\ntruth_segments = 12\n", "truth_segments"),
        ("[fixed]\ntruth_order = 3\ntruth_segments = 8\n", "truth_segments"),
        ("[grid]\ng = { start = 20, stop = 5, num = 3 }\n", "grid.g"),
        ("[grid]\ng = { start = 1, stop = 5, num = 0 }\n", "grid.g.num"),
        ("[grid]\ng = { start = 1, stop = 5 }\ntaps = []\n", "grid.taps"),
        ("[grid]\ng = [1, 2, 2]\n", "grid.g"),
        ('[grid]\ng = { start = 0, stop = 5, num = 3, scale = "log" }\n', "grid.g.start"),
        ("[grid]\norder = { start = 1, stop = 40 }\n", "grid.order"),
        ("[grid]\norder = { start = 1, stop = 3, step = 0.5 }\n", "grid.order"),
        ("[grid]\ng = [5]\n[fixed]\ng = 3\n", "g"),
        ("[random]\nsamples = 10\nseed = 1\n", "random"),
        (
            '[random]\nsamples = 10\ntruth_convection = { dist = "uniform", low = 1, high = 2 }\n',
            "random.seed",
        ),
        ("[random]\nsamples = 0\nseed = 1\n", "random.samples"),
        (
            "[random]\nsamples = 5\nseed = 1\ntruth_convection = "
            '{ dist = "uniform", low = 200, high = 100 }\n',
            "random.truth_convection",
        ),
        (
            "[random]\nsamples = 5\nseed = 1\ntruth_convection = "
            '{ dist = "uniform", low = -10, high = 100 }\n',
            "random.truth_convection.low",
        ),
        (
            "[random]\nsamples = 5\nseed = 1\ntruth_convection = "
            '{ dist = "normal", mean = 150, std = 0 }\n',
            "random.truth_convection.std",
        ),
        (
            '[random]\nsamples = 5\nseed = 1\ntruth_convection = { dist = "gamma", a = 1 }\n',
            "random.truth_convection.dist",
        ),
        (
            "[random]\nsamples = 5\nseed = 1\ntruth_convection = "
            '{ dist = "normal", mean = 150, sigma = 3 }\n',
            "random.truth_convection.sigma",
        ),
        (
            "[random]\nsamples = 2000\nseed = 1\ntruth_convection = "
            '{ dist = "normal", mean = 1, std = 1 }\n',
            "random.truth_convection",
        ),
        (
            '[random]\nsamples = 5\nseed = 1\norder = { dist = "uniform", low = 1, high = 3 }\n',
            "random.order",
        ),
        ('[[figure]]\nkind = "pie"\n', "figure[0].kind"),
        ('[[figure]]\nkind = "histogram"\nvalue = "rms"\n', "figure[0].value"),
        ('[[figure]]\nkind = "heatmap"\nx = "g"\ny = "omega_r"\nvalue = "margin"\n', "figure[0].x"),
        ('[[summary]]\nvalue = "margin"\nabove = 1\n', "summary[0].above"),
        ("[study]\ntrial_samples = 3\n", "study.trial_samples"),
        # the design's own ranges, at the spec (a fresh clone accepted these and every
        # task failed when it ran)
        ("[grid]\ngrid = [2000, 99999]\n", "grid.grid"),
        ("[fixed]\ng = 1e9\n", "g"),
        ("[grid]\nq_order = [2, 21]\n", "grid.q_order"),
        ("not toml = = 3\n", "t"),
    ],
)
def test_refused_with_one_line_naming_the_key(text, where):
    with pytest.raises(OptionError) as info:
        parse_spec(
            text
            if text.startswith("[study]")
            else BASE + text
            if not text.startswith("[studies]") and not text.startswith("not")
            else text,
            "t.toml",
        )
    message = str(info.value)
    assert "\n" not in message
    assert message.startswith("t.toml: ") or message.startswith("t.toml must")
    assert where in message


def test_every_parameter_has_a_unit_and_a_default():
    from workbench.sweep.params import defaults_for

    base = defaults_for(Rod.paper())
    for name, p in PARAMS.items():
        assert p.unit and p.meaning
        assert name in base or name.startswith("truth_")


def test_cli_refuses_before_any_work(tmp_path, capsys):
    from workbench.cli import main

    spec = tmp_path / "bad.toml"
    spec.write_text(BASE + "[grid]\nconductivity = { start = 60, stop = 40, num = 3 }\n")
    out = tmp_path / "out"
    assert main(["sweep", str(spec), "--out", str(out)]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and "bad.toml: grid.conductivity" in lines[0], lines
    assert not out.exists()
    assert main(["sweep", str(tmp_path / "none.toml")]) == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1
    spec.write_text(BASE)
    assert main(["sweep", str(spec), "--workers", "0"]) == 2
    assert "--workers" in capsys.readouterr().err


def test_cli_names_the_spec_argument_and_the_file_and_key(tmp_path, capsys, monkeypatch):
    """Issue 18: the positional SPEC (there is no --spec), the file as a file (not a flag)."""
    from workbench.cli import main

    monkeypatch.chdir(tmp_path)
    assert main(["sweep", "nosuch.toml"]) == 2
    line = capsys.readouterr().err.strip()
    assert line == (
        "workbench sweep: error: SPEC must be an existing study spec (a TOML file), "
        "got 'nosuch.toml'"
    )
    (tmp_path / "s24-g-nan.toml").write_text(BASE + '[grid]\ng = [1, "nan"]\n')
    assert main(["sweep", "s24-g-nan.toml"]) == 2
    line = capsys.readouterr().err.strip()
    assert line.startswith("workbench sweep: error: s24-g-nan.toml: grid.g[1] must be"), line
    assert "--s24" not in line


@pytest.mark.parametrize(
    "text, key, hint",
    [
        ("[fixed]\ncutof_hz = 0.02\n", "fixed.cutof_hz", "cutoff_hz"),
        ("[grid]\ntruth_convektion = [1, 2]\n", "grid.truth_convektion", "truth_convection"),
        ('[fixed]\nmethod = "propsed"\n', "fixed.method", "proposed"),
        ('[fixed]\ncutoff_hz = "20 Mhz"\n', "fixed.cutoff_hz", "mHz"),
        ('[[figure]]\nkind = "histgram"\nvalue = "margin"\n', "figure[0].kind", "histogram"),
        ('[[figure]]\nkind = "histogram"\nvalue = "margni"\n', "figure[0].value", "margin"),
        ('[[summary]]\nvalue = "margin"\nbelwo = 1\n', "summary[0].belwo", "below"),
    ],
)
def test_a_typo_gets_the_closest_valid_name(text, key, hint):
    with pytest.raises(OptionError) as info:
        parse_spec(BASE + text, "t.toml")
    message = str(info.value)
    assert message.startswith(f"t.toml: {key} must be"), message
    assert f"(did you mean {hint!r}?)" in message, message
    assert "\n" not in message
