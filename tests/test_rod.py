"""The rod definition: units, validation, derived quantities."""

import pytest

from workbench.core.errors import OptionError
from workbench.model.rod import PARAMETERS, Rod, load_rod, models_dir


def test_paper_rod_in_si_units():
    rod = Rod.paper()
    assert (rod.length, rod.width, rod.height) == (0.320, 0.040, 0.012)
    assert (rod.density, rod.specific_heat, rod.convection, rod.conductivity) == (
        7800,
        420,
        150,
        55,
    )
    assert rod.segments == 4
    assert rod.kappa1 == pytest.approx(7800 * 420)
    assert rod.kappa2 == pytest.approx(150 / 0.012)
    assert list(rod.midpoints) == pytest.approx([0.04, 0.12, 0.20, 0.28])


def test_units_are_converted(tmp_path):
    text = tmp_path / "x.toml"
    lines = ["segments = 2", "[parameters]"]
    units = {
        "length": ("320", "mm"),
        "width": ("4", "cm"),
        "height": ("12", "mm"),
        "density": ("7.8", "g/cm^3"),
        "specific_heat": ("0.42", "kJ/(kg K)"),
        "convection": ("150", "W/(m^2 K)"),
        "conductivity": ("55", "W/(m K)"),
    }
    lines += [f'{k} = {{ value = {v}, unit = "{u}" }}' for k, (v, u) in units.items()]
    text.write_text("\n".join(lines))
    rod = load_rod(text)
    ref = Rod.paper()
    for name in PARAMETERS:
        assert getattr(rod, name) == pytest.approx(getattr(ref, name))
    assert rod.segments == 2


def test_unknown_unit_is_refused(tmp_path):
    text = (models_dir() / "paper_rod.toml").read_text()
    f = tmp_path / "bad.toml"
    f.write_text(text.replace('"kg/m^3"', '"lb/ft^3"'))
    with pytest.raises(OptionError, match="density.unit must be one of"):
        load_rod(f)


@pytest.mark.parametrize("name", list(PARAMETERS))
def test_non_positive_parameter_is_refused(name):
    with pytest.raises(ValueError, match=f"{name} must be a finite number > 0"):
        Rod.paper().with_params({name: 0.0})


def test_unknown_parameter_is_refused():
    with pytest.raises(OptionError, match="param must be one of length"):
        Rod.paper().with_params({"colour": 1.0})


def test_segment_numbers_are_checked():
    rod = Rod.paper()
    assert rod.check_segment("input_segment", 4) == 3
    with pytest.raises(OptionError, match="input_segment must be an integer from 1 to 4"):
        rod.check_segment("input_segment", 5)


@pytest.mark.parametrize(
    ("change", "words"),
    [
        (b'name = "x\n[[', "valid TOML"),
        (b"\xff\xfe\x00 garbage", "UTF-8"),
        (("0.320", "nan"), "parameters.length.value must be a number in [0.001, 100] m, got nan"),
        (("7800", "inf"), "parameters.density.value must be a number in [1, 100000] kg/m^3"),
        (("segments = 4", 'segments = "4"'), "segments must be an integer from 1 to 32, got '4'"),
        (('"W/(m^2 K)"', '["W"]'), "parameters.convection.unit must be one of"),
    ],
)
def test_a_broken_rod_file_is_named_by_its_file_and_key(tmp_path, change, words):
    if isinstance(change, bytes):
        data = change
    else:
        data = (models_dir() / "paper_rod.toml").read_text().replace(*change).encode()
    f = tmp_path / "my_rod.toml"
    f.write_bytes(data)
    with pytest.raises(OptionError) as err:
        load_rod(f)
    assert words in str(err.value) and str(f) in str(err.value)
    assert err.value.as_flag() == str(err.value)  # no invented --flag on the command line


def test_parameters_outside_their_plausible_range_are_refused():
    for name, value in (("density", 1e308), ("conductivity", 1e-300), ("length", 1e6)):
        with pytest.raises(OptionError, match=f"{name} must be a number in"):
            Rod.paper().with_params({name: value})
