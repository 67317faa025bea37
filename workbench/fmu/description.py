"""The XML files of a co-simulation FMU: ``modelDescription.xml`` (FMI 2.0 or 3.0) and the
FMI 3.0 ``buildDescription.xml``.

Variables get value references from 1 in the order inputs, outputs, parameters
(FMI 3.0 adds ``time`` at 0); the units are defined from
:mod:`workbench.core.units`.
"""

from __future__ import annotations

from datetime import UTC, datetime

import casadi as ca

from ..core.units import unit_definitions_xml, xml_escape
from ..core.version import __version__
from .model import FmuModel
from .settings import ExportConfig

__all__ = ["cs_model_description", "build_description"]


def _description(config: ExportConfig) -> str:
    return (
        f"MIDR(M={config.order}) model of a heated rod with {config.segments} segments "
        f"({config.rod.name}), exported by workbench {__version__}"
    )


def _variables(model: FmuModel) -> list[tuple[str, str, str, float | None, str]]:
    """(name, causality, unit, start, description) in value-reference order from 1."""
    S = len(model.output_names)
    rows: list[tuple[str, str, str, float | None, str]] = []
    for i, (n, unit, s) in enumerate(
        zip(model.input_names, model.input_units, model.input_start, strict=True)
    ):
        desc = f"heat flow of Peltier element {i + 1}" if i < S else "ambient temperature"
        rows.append((n, "input", unit, s, desc))
    for i, (n, unit) in enumerate(zip(model.output_names, model.output_units, strict=True)):
        rows.append((n, "output", unit, None, f"temperature at the midpoint of segment {i + 1}"))
    for n, unit, s in zip(
        model.parameter_names, model.parameter_units, model.parameter_start, strict=True
    ):
        rows.append((n, "parameter", unit, s, "physical parameter of the rod"))
    return rows


def _header_attrs(config: ExportConfig) -> str:
    now = datetime.now(UTC).strftime("%Y-%m-%dT%H:%M:%SZ")
    return (
        f'modelName="{config.model_identifier}" description="{xml_escape(_description(config))}" '
        f'generationTool="workbench {__version__} (CasADi {ca.__version__})" '  # type: ignore[attr-defined]
        f'generationDateAndTime="{now}" variableNamingConvention="structured"'
    )


def cs_model_description(config: ExportConfig, model: FmuModel, token: str) -> str:
    """``modelDescription.xml`` of the co-simulation FMU, FMI ``config.fmi``.

    ``token`` is the GUID (FMI 2.0) or instantiation token (FMI 3.0) that the
    binary checks when it is instantiated.
    """
    rows = _variables(model)
    ident = config.model_identifier
    units = unit_definitions_xml(model.units)
    experiment = f'    <DefaultExperiment startTime="0" stepSize="{config.sample_time!r}"/>'
    outputs = [vr for vr, row in enumerate(rows, start=1) if row[1] == "output"]
    lines = ['<?xml version="1.0" encoding="UTF-8"?>']
    if config.fmi == 2:
        lines += [
            f'<fmiModelDescription fmiVersion="2.0" {_header_attrs(config)} guid="{token}" '
            'numberOfEventIndicators="0">',
            f'    <CoSimulation modelIdentifier="{ident}" '
            'canHandleVariableCommunicationStepSize="true" '
            'canNotUseMemoryManagementFunctions="true"/>',
            units,
            experiment,
            "    <ModelVariables>",
        ]
        for vr, (name, causality, unit, start, desc) in enumerate(rows, start=1):
            var = "fixed" if causality == "parameter" else "continuous"
            init = (
                ' initial="exact"'
                if causality == "parameter"
                else (' initial="calculated"' if causality == "output" else "")
            )
            real = (
                f'<Real unit="{xml_escape(unit)}"'
                + (f' start="{start!r}"' if start is not None else "")
                + "/>"
            )
            lines.append(
                f'        <ScalarVariable name="{name}" valueReference="{vr}" '
                f'description="{xml_escape(desc)}" causality="{causality}" '
                f'variability="{var}"{init}>{real}</ScalarVariable>'
            )
        lines += ["    </ModelVariables>", "    <ModelStructure>", "        <Outputs>"]
        lines += [f'            <Unknown index="{vr}" dependencies=""/>' for vr in outputs]
        lines += ["        </Outputs>", "        <InitialUnknowns>"]
        lines += [f'            <Unknown index="{vr}"/>' for vr in outputs]
        lines += [
            "        </InitialUnknowns>",
            "    </ModelStructure>",
            "</fmiModelDescription>",
            "",
        ]
        return "\n".join(lines)
    lines += [
        f'<fmiModelDescription fmiVersion="3.0" {_header_attrs(config)} '
        f'instantiationToken="{token}">',
        f'    <CoSimulation modelIdentifier="{ident}" '
        'canHandleVariableCommunicationStepSize="true" '
        'hasEventMode="false" providesIntermediateUpdate="false"/>',
        units,
        experiment,
        "    <ModelVariables>",
        '        <Float64 name="time" valueReference="0" causality="independent" '
        'variability="continuous" description="simulation time"/>',
    ]
    for vr, (name, causality, unit, start, desc) in enumerate(rows, start=1):
        extra = ' variability="fixed"' if causality == "parameter" else ""
        extra += f' start="{start!r}"' if start is not None else ""
        lines.append(
            f'        <Float64 name="{name}" valueReference="{vr}" '
            f'description="{xml_escape(desc)}" causality="{causality}"{extra} '
            f'unit="{xml_escape(unit)}"/>'
        )
    lines += ["    </ModelVariables>", "    <ModelStructure>"]
    lines += [f'        <Output valueReference="{vr}" dependencies=""/>' for vr in outputs]
    lines += [f'        <InitialUnknown valueReference="{vr}"/>' for vr in outputs]
    lines += ["    </ModelStructure>", "</fmiModelDescription>", ""]
    return "\n".join(lines)


def build_description(ident: str, sources: list[str]) -> str:
    """``buildDescription.xml`` (FMI 3.0) of the C ``sources`` of FMU ``ident``."""
    files = "\n".join(f'            <SourceFile name="{s}"/>' for s in sources)
    return (
        '<?xml version="1.0" encoding="UTF-8"?>\n<fmiBuildDescription fmiVersion="3.0">\n'
        f'    <BuildConfiguration modelIdentifier="{ident}">\n'
        '        <SourceFileSet language="C99">\n'
        f"{files}\n        </SourceFileSet>\n    </BuildConfiguration>\n</fmiBuildDescription>\n"
    )
