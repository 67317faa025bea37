"""The co-simulation FMU (FMI 2.0 or 3.0): CasADi-generated C behind the workbench's FMI layer.

CasADi's code generator writes the model functions and the affine model's
matrices in C (``wb_model.c``); ``wb_config.h`` gives their sizes and start
values; the co-simulation layer of ``csrc/`` steps them with the exact
zero-order-hold discretisation, computed in the FMU for each communication step
size. No Python at run time.
"""

from __future__ import annotations

import os
import shutil
import uuid
from pathlib import Path

import casadi as ca
import fmpy

from ..fmi.errors import ExportError
from .compiler import compile_library
from .description import build_description, cs_model_description
from .model import FmuModel
from .settings import ExportConfig

__all__ = ["build_cs"]

_SOURCES = Path(__file__).with_name("csrc")


def build_cs(config: ExportConfig, model: FmuModel, work: Path) -> dict[str, str]:
    """Generate, compile and describe the co-simulation FMU in ``work``.

    Returns
    -------
    dict of str to str
        Local path of every file of the FMU -> its path in the archive.

    Raises
    ------
    ExportError
        If the model is not affine in states and inputs, or compiling fails.
    """
    ident = config.model_identifier
    f = model.function
    x, u, p = (f.sx_in(i) for i in range(3))
    xdot, _ = f(x, u, p)
    if not ca.is_linear(xdot, ca.vertcat(x, u)):
        raise ExportError("the co-simulation layer needs a model affine in states and inputs")
    xu = ca.vertcat(x, u)
    A, B, c = (
        ca.densify(ca.substitute(e, xu, ca.DM.zeros(xu.shape)))
        for e in (ca.jacobian(xdot, x), ca.jacobian(xdot, u), xdot)
    )
    affine = ca.Function("wb_affine", [p], [A, B, c], ["p"], ["A", "B", "c"])
    cg = ca.CodeGenerator("wb_model.c", {"with_header": True})
    cg.add(f)
    cg.add(affine)
    cg.generate(str(work) + os.sep)
    token = "{" + str(uuid.uuid4()) + "}"
    (work / "wb_config.h").write_text(_config_header(model, token, (f, affine)))
    layer = f"cs_fmi{config.fmi}.c"
    for name in ("cs_core.h", layer):
        shutil.copy(_SOURCES / name, work / name)
    lib = work / (ident + fmpy.sharedLibraryExtension)
    compile_library(work, [layer, "wb_model.c"], lib)
    md = work / "modelDescription.xml"
    md.write_text(cs_model_description(config, model, token))
    platform = fmpy.platform if config.fmi == 2 else fmpy.platform_tuple
    sources = ["wb_model.c", "wb_model.h", "wb_config.h", "cs_core.h", layer]
    files = {str(md): "modelDescription.xml", str(lib): f"binaries/{platform}/{lib.name}"}
    files.update({str(work / s): f"sources/{s}" for s in sources})
    if config.fmi == 3:
        bd = work / "buildDescription.xml"
        bd.write_text(build_description(ident, [layer, "wb_model.c"]))
        files[str(bd)] = "sources/buildDescription.xml"
    return files


def _c_array(values: list[float]) -> str:
    return "{" + ", ".join(repr(float(v)) for v in values) + "}"


def _config_header(model: FmuModel, token: str, functions: tuple[ca.Function, ...]) -> str:
    sizes = {
        "ARG": max(fn.sz_arg() for fn in functions),
        "RES": max(fn.sz_res() for fn in functions),
        "IW": max(fn.sz_iw() for fn in functions),
        "W": max(fn.sz_w() for fn in functions),
    }
    lines = [
        "/* wb_config.h: sizes and start values of this FMU (written by workbench.fmu.export). */",
        "#ifndef WB_CONFIG_H",
        "#define WB_CONFIG_H",
        f'#define WB_INSTANTIATION_TOKEN "{token}"',
        f"#define WB_NX {len(model.state_names)}",
        f"#define WB_NU {len(model.input_names)}",
        f"#define WB_NY {len(model.output_names)}",
        f"#define WB_NP {len(model.parameter_names)}",
        *(f"#define WB_SZ_{k} {v}" for k, v in sizes.items()),
        f"#define WB_X_START {model.state_start!r}",
        f"static const double wb_u_start[WB_NU] = {_c_array(model.input_start)};",
        f"static const double wb_p_start[WB_NP] = {_c_array(model.parameter_start)};",
        "#endif",
        "",
    ]
    return "\n".join(lines)
