"""Sphinx configuration of the workbench's documentation (built offline, warnings are errors).

Build: ``python -m sphinx -W --keep-going -n -b html docs docs/_build/html`` (what
``tests/docs`` runs). The tutorials are MyST markdown notebooks executed by myst-nb
on every build; the API reference comes from the docstrings (autodoc, autosummary,
numpydoc) and the command-line reference from the parser (sphinx-argparse).
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
os.environ.setdefault("MPLBACKEND", "Agg")

import workbench  # noqa: E402

project = "workbench"
author = "the workbench developers"
copyright = "the workbench developers, BSD-3-Clause"  # noqa: A001
release = version = workbench.__version__

extensions = [
    "myst_nb",
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.mathjax",
    "numpydoc",
    "sphinxarg.ext",
]

source_suffix = {".rst": "restructuredtext", ".md": "myst-nb"}
exclude_patterns = ["_build", "_templates", "jupyter_execute", "**.ipynb_checkpoints"]
root_doc = "index"
templates_path = ["_templates"]
# the help texts of the command line and some docstrings write |L| for a magnitude
rst_prolog = "\n".join(
    f".. |{name}| replace:: \\|{name}\\|"
    for name in ("L", "e", "u", "P_wy", "heat flow", "sensor - ambient")
)

# -- MyST and the notebooks: executed on every build, a failing cell fails the build
myst_enable_extensions = ["colon_fence", "deflist", "dollarmath"]
myst_heading_anchors = 3
nb_execution_mode = os.environ.get("WORKBENCH_DOCS_EXECUTE", "force")
nb_execution_raise_on_error = True
# a cache of executed notebooks (tests/docs fills one, two notebooks at a time)
nb_execution_cache_path = os.environ.get("WORKBENCH_DOCS_CACHE", "")
nb_execution_timeout = int(os.environ.get("WORKBENCH_DOCS_TIMEOUT", "300"))
nb_execution_show_tb = True
nb_merge_streams = True
nb_output_stderr = "remove"  # progress lines of the runs: not part of the page

# -- the API reference
autosummary_generate = True
autosummary_generate_overwrite = False  # the stubs in reference/generated are committed
autodoc_typehints = "none"  # numpydoc's parameter lists carry the types and units
autodoc_member_order = "bysource"
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
numpydoc_xref_param_type = False
numpydoc_validation_checks: set[str] = set()  # checked by tests/docs/test_docstrings.py

# -- nitpicky (-n): references that cannot be resolved offline are named here: the layer
# packages below the API (documented by their docstrings, not pages of this site) and the
# classes the API's docstrings name by their short names
_LAYERS = ("runfolder", "design", "runner", "sweep", "control", "model", "mimo", "core", "fmi",
           "fmu", "laws", "plants", "rig", "report", "signals", "systems", "_calls")  # fmt: skip
_CLASSES = ("DesignModel", "DesignResult", "DesignProblem", "InnerLoop", "TrialRun", "StoredRun",
            "Rod", "SectionSettings", "Design", "LearningFilter", "DesignSettings", "QFilter",
            "Study", "Run", "Result", "Picture")  # fmt: skip
nitpicky = True
nitpick_ignore_regex = [
    (r"py:.*", r"(numpy|np|xarray|xr|matplotlib|pathlib|os|collections|typing|argparse)\..*"),
    (r"py:.*", r"workbench\.(" + "|".join(_LAYERS) + r")(\..*)?"),
    (r"py:.*", r"(" + "|".join(_CLASSES) + r")"),
    (r"py:obj", r".*\.(to_dict|_repr_html_|to_xarray)"),
]

# -- HTML
html_theme = "furo"
html_title = f"workbench {release}"
html_static_path: list[str] = []
html_theme_options = {"navigation_with_keys": True}
