"""The API's docstrings agree with its signatures (numpydoc validation), units included.

For every call and result class of :mod:`workbench.api`: numpydoc's validator finds
no parameter missing from the docstring or documented but absent (PR01, PR02), none
without a type or a description (PR04, PR07), and the docstring has a summary and a
Returns section; and every parameter that is a physical quantity (a float, by its
annotation) names its unit in its description.
"""

from __future__ import annotations

import inspect
import re

import pytest

numpydoc_validate = pytest.importorskip("numpydoc.validate")

import workbench.api as api  # noqa: E402

CALLS = [
    "model", "loop", "design", "simulate", "run", "reproduce", "sweep", "fmu_export",
    "fmu_validate", "rig_check", "rig_drivers", "salvage", "mimo_model", "load_run",
]  # fmt: skip
#: numpydoc's checks that a docstring must pass against its signature
CHECKS = {"PR01", "PR02", "PR03", "PR04", "PR07", "RT01", "SS01", "GL08"}
#: how a description names a unit: s, K, W, Hz, rad/s, rad/sample, K/s, m, 1 (dimensionless)
UNIT = re.compile(
    r"(^|[\s(,])(s|K|W|Hz|rad/s|rad/sample|K/s|K/W|W/K|m|1|1/W\^2|1/K\^2|K\^2)([\s),.;:]|$)"
)


def _name(call: str) -> str:
    obj = getattr(api, call)
    return f"{obj.__module__}.{obj.__qualname__}"


@pytest.mark.parametrize("call", CALLS)
def test_the_docstring_matches_the_signature(call: str) -> None:
    report = numpydoc_validate.validate(_name(call))
    errors = [f"{code}: {text}" for code, text in report["errors"] if code in CHECKS]
    assert not errors, f"{call}: {errors}"


@pytest.mark.parametrize("call", CALLS)
def test_every_physical_parameter_names_its_unit(call: str) -> None:
    obj = getattr(api, call)
    report = numpydoc_validate.validate(_name(call))
    described = {}
    for names, _type, desc in _parameters(obj):
        for name in names:
            described[name] = " ".join(desc)
    params = inspect.signature(obj).parameters
    floats = [n for n, p in params.items() if re.fullmatch(r"float( \| None)?", str(p.annotation))]
    missing = [n for n in floats if not UNIT.search(described.get(n, ""))]
    assert not missing, f"{call}: no unit in the description of {missing}"
    assert report["docstring"], call


def _parameters(obj: object) -> list[tuple[list[str], str, list[str]]]:
    from numpydoc.docscrape import FunctionDoc

    doc = FunctionDoc(obj)
    return [([n.strip() for n in p.name.split(",")], p.type, p.desc) for p in doc["Parameters"]]


@pytest.mark.parametrize(
    "cls", ["ModelResult", "LoopResult", "DesignOutcome", "TrialsResult", "Run", "Study",
            "Reproduction"],
)  # fmt: skip
def test_every_plot_and_to_xarray_is_documented(cls: str) -> None:
    klass = getattr(api, cls)
    for method in ("plot", "to_xarray", "to_dict"):
        member = getattr(klass, method, None)
        if member is None:
            continue
        report = numpydoc_validate.validate(f"{klass.__module__}.{klass.__qualname__}.{method}")
        errors = [f"{code}: {text}" for code, text in report["errors"] if code in CHECKS]
        assert not errors, f"{cls}.{method}: {errors}"
