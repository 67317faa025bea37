"""The one place where the workbench changes files that CasADi generates.

CasADi 3.8's ``DaeBuilder.export_fmu`` writes an FMI 3.0 model-exchange FMU that
needs three corrections before fmpy accepts and simulates it:

1. ``modelDescription.xml`` lists helper variables ``__assign__<name>__`` (one per
   equation) whose names are not legal under the ``structured`` naming
   convention the file declares. They are implementation details of CasADi's
   wrapper (nothing outside reads them; ``ModelStructure`` does not refer to
   them), so they are removed from the description; the C code keeps them.
2. The variables carry units, but the file has no ``<UnitDefinitions>``, so fmpy
   reports every unit as undefined: the definitions are added.
3. ``fmi3GetEventIndicators`` returns ``fmi3Fatal`` when the model has no event
   indicators, which stops fmpy's fixed-step solver; with none to return it
   returns ``fmi3OK``.

Every patch checks that it finds exactly what it expects (text and counts) and
raises :class:`~workbench.fmi.errors.ExportError` otherwise, so a CasADi
release that changes its output stops the export with a message pointing here
instead of producing a broken FMU. ``tests/fmu/test_casadi_patch.py`` runs the
checks on a fresh export.
"""

from __future__ import annotations

import re
from pathlib import Path

import casadi as ca

from ..core.units import unit_definitions_xml
from ..fmi.errors import ExportError

__all__ = ["PATCHED_FOR", "patch_model_description", "patch_wrapper", "patch_export"]

#: CasADi version whose output these patches were written against.
PATCHED_FOR = "3.8.2"

_HELPER = re.compile(
    r'\n[ \t]*<Float64 initial="calculated" name="__assign__[^"]*__" valueReference="(\d+)"/>'
)
_UNIT = re.compile(r'\sunit="([^"]*)"')
_EVENT_FATAL = "#else\n  // No zero crossings\n  return fmi3Fatal;\n#endif"
_EVENT_OK = (
    "#else\n  // No zero crossings (patched by workbench: nothing to return is OK)\n"
    "  return fmi3OK;\n#endif"
)


def _changed(what: str) -> ExportError:
    return ExportError(
        f"CasADi {ca.__version__} output differs from {PATCHED_FOR} ({what}); "  # type: ignore[attr-defined]
        "re-check workbench/fmu/casadi_patch.py against the new export"
    )


def patch_model_description(xml: str, n_equations: int) -> str:
    """Corrections 1 and 2 to CasADi's ``modelDescription.xml`` text.

    Parameters
    ----------
    xml : str
        The file as CasADi wrote it.
    n_equations : int
        Number of equations given to the DaeBuilder (states plus outputs); CasADi
        writes one helper variable for each.

    Returns
    -------
    str
        The corrected file.

    Raises
    ------
    ExportError
        If the file does not look as expected.
    """
    refs = _HELPER.findall(xml)
    if len(refs) != n_equations:
        raise _changed(f"{len(refs)} __assign__ helper variables, expected {n_equations}")
    out = _HELPER.sub("", xml)
    structure = out.split("<ModelStructure>", 1)
    if len(structure) != 2:
        raise _changed("no <ModelStructure>")
    used = {int(v) for v in re.findall(r"\d+", " ".join(re.findall(r'"([\d ]+)"', structure[1])))}
    if used & {int(r) for r in refs}:
        raise _changed("ModelStructure refers to an __assign__ helper variable")
    if re.search(r"<UnitDefinitions[\s/>]", out):
        raise _changed("it writes <UnitDefinitions> itself")
    if out.count("    <ModelVariables>") != 1:
        raise _changed("no single <ModelVariables>")
    units = set(_UNIT.findall(out))
    if units:
        out = out.replace(
            "    <ModelVariables>", unit_definitions_xml(units) + "\n    <ModelVariables>"
        )
    return out


def patch_wrapper(source: str) -> str:
    """Correction 3 to CasADi's FMI wrapper ``<name>_wrap.c``."""
    if source.count(_EVENT_FATAL) != 1:
        raise _changed("fmi3GetEventIndicators without event indicators")
    return source.replace(_EVENT_FATAL, _EVENT_OK)


def patch_export(
    files: dict[str, str], workdir: Path, model_identifier: str, n_equations: int
) -> None:
    """Apply all corrections in place to the files ``export_fmu`` wrote in ``workdir``.

    Parameters
    ----------
    files : dict
        ``export_fmu``'s map of local file name to archive path.
    workdir : Path
        Folder the files are in.
    model_identifier : str
        The model's identifier (the DaeBuilder name).
    n_equations : int
        States plus outputs.
    """
    wrapper = f"{model_identifier}_wrap.c"
    for name in ("modelDescription.xml", wrapper):
        if name not in files:
            raise _changed(f"no {name} among the exported files")
    md = workdir / "modelDescription.xml"
    md.write_text(patch_model_description(md.read_text(), n_equations))
    wr = workdir / wrapper
    wr.write_text(patch_wrapper(wr.read_text()))
