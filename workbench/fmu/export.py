"""Export the MIDR(M) rod model as an FMU: model exchange through CasADi, co-simulation on top.

Two routes, one model. Both start from :class:`workbench.model.midr.MidrModel`'s
CasADi functions ``rhs`` and ``output`` wrapped in the FMU's interface: its
variable names and units (see :class:`Interface`; the workbench's own names and
SI units by default, or a vendor's, such as degC absolute temperatures and heat
flows in percent of a full scale).

* ``kind="me"`` (FMI 3.0 only): CasADi's ``DaeBuilder.export_fmu`` /
  ``compile_fmu`` / ``pack_fmu``, with the corrections of
  :mod:`workbench.fmu.casadi_patch`. CasADi 3.8 writes FMI 3.0 model exchange
  only, so ``fmi=2`` with ``kind="me"`` is refused.
* ``kind="cs"`` (FMI 2.0 or 3.0): CasADi's code generator writes the model
  functions in C; a small co-simulation layer (``csrc/``) steps them with the
  exact zero-order-hold discretisation of the affine model, computed in the FMU
  for each communication step size. No Python at run time.

The pieces live in their own modules: the settings (:mod:`~workbench.fmu.settings`),
the recipe file (:mod:`~workbench.fmu.recipe`), the model in the FMU's variables
(:mod:`~workbench.fmu.model`), the two routes (:mod:`~workbench.fmu.me`,
:mod:`~workbench.fmu.cs`) with the XML they write (:mod:`~workbench.fmu.description`) and
the compiler (:mod:`~workbench.fmu.compiler`), and the archive (:mod:`~workbench.fmu.pack`).
This module builds the FMU from them; it also keeps their public names importable from here.

The ``fmu/`` folder of the checkout holds the export recipe (``export.toml``);
built FMUs are build outputs.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

from ..core.errors import OptionError
from ..fmi.archive import METADATA_PATH, owned_folder
from ..fmi.errors import ExportError
from .cs import build_cs
from .me import build_me, dae_builder
from .model import FmuModel, build_model
from .pack import pack
from .recipe import load_export_config
from .settings import KINDS, ExportConfig, Interface

__all__ = [
    "Interface",
    "ExportConfig",
    "FmuModel",
    "load_export_config",
    "build_model",
    "dae_builder",
    "export_fmu",
    "METADATA_PATH",
    "KINDS",
]


def export_fmu(config: ExportConfig, out: str | os.PathLike[str]) -> Path:
    """Build the FMU of ``config`` and write it to ``out``.

    Parameters
    ----------
    config : ExportConfig
    out : path-like
        The ``.fmu`` file to write; its folder is created.

    Returns
    -------
    Path
        ``out``.

    Raises
    ------
    ExportError
        If no C compiler is found, compilation fails, or CasADi's output has
        changed in a way :mod:`workbench.fmu.casadi_patch` does not know.
    """
    out = Path(out).resolve()
    if out.is_dir():
        raise OptionError("out", "the path of an .fmu file, not a folder", str(out))
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OptionError("out", "a file in a folder that can be made", f"{out} ({exc})") from None
    model = build_model(config)
    # the build folder goes on every way out (an error, Ctrl-C, SIGTERM through the
    # command line's handler); only a SIGKILL can leave it behind in the temporary folder
    work = Path(owned_folder("build"))
    try:
        try:
            if config.kind == "me":
                files = build_me(config, model, work)
            else:
                files = build_cs(config, model, work)
            files = {local: arc.removeprefix("./") for local, arc in files.items()}
            tmp_out = pack(config, files, work)
        except OSError as exc:
            raise ExportError(
                f"building the FMU in {work} failed: {exc.strerror or exc} "
                "(free space there or set TMPDIR to another folder)"
            ) from None
        # copied next to its place and renamed: ``out`` is the whole FMU or untouched
        partial = out.with_name(f".{out.name}.{os.getpid()}.partial")
        try:
            shutil.copyfile(tmp_out, partial)
            os.replace(partial, out)
        except OSError as exc:
            partial.unlink(missing_ok=True)
            raise ExportError(f"writing {out} failed: {exc.strerror or exc}") from None
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return out
