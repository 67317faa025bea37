"""The rod definition: units, validation, derived quantities."""

import pytest

from workbench.errors import OptionError
from workbench.rod import PARAMETERS, Rod, load_rod, models_dir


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
