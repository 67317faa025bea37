"""Every public name of every workbench module has a docstring (as python-control checks)."""

import importlib
import inspect
import pkgutil

import pytest

import workbench


def public_modules():
    for info in pkgutil.walk_packages(workbench.__path__, "workbench."):
        if info.name.rsplit(".", 1)[-1].startswith("_") or ".cli." in info.name:
            continue
        yield info.name


@pytest.mark.parametrize("name", sorted(public_modules()))
def test_public_names_have_docstrings(name):
    module = importlib.import_module(name)
    assert module.__doc__, f"{name} has no module docstring"
    missing = []
    for attr in getattr(module, "__all__", []):
        obj = getattr(module, attr)
        if (inspect.isclass(obj) or inspect.isfunction(obj)) and not inspect.getdoc(obj):
            missing.append(attr)
        if inspect.isclass(obj):
            for mname, member in vars(obj).items():
                if mname.startswith("_") or not callable(member):
                    continue
                if not inspect.getdoc(member):
                    missing.append(f"{attr}.{mname}")
    assert not missing, f"{name}: no docstring for {missing}"
