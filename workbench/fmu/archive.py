"""Opening an FMU file: the checks that make a bad file one clear message.

A missing file, a file that is not an FMU (not a zip archive, no or an invalid
``modelDescription.xml``), or an FMU without a binary for this platform each
raise :class:`~workbench.fmu.errors.FmuError` naming the file.
"""

from __future__ import annotations

import json
import os
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import fmpy
from fmpy.model_description import ModelDescription

from .errors import FmuError
from .export import METADATA_PATH

__all__ = ["FmuArchive", "open_fmu"]


@dataclass(frozen=True)
class FmuArchive:
    """An FMU file whose description has been read and checked.

    Attributes
    ----------
    path : Path
        The file.
    model_description : fmpy.model_description.ModelDescription
        As fmpy reads it.
    fmi_version : str
        ``"2.0"`` or ``"3.0"``.
    kinds : tuple of str
        The interfaces the FMU offers, ``"cs"`` and/or ``"me"``, in that order.
    metadata : dict
        What the workbench's exporter recorded (order, segments, ...); empty for
        other FMUs.
    """

    path: Path
    model_description: ModelDescription
    fmi_version: str
    kinds: tuple[str, ...]
    metadata: dict[str, Any]

    @property
    def name(self) -> str:
        """File name, for messages."""
        return self.path.name

    def model_identifier(self, kind: str) -> str:
        """The model identifier of the ``"cs"`` or ``"me"`` interface."""
        md = self.model_description
        part = md.coSimulation if kind == "cs" else md.modelExchange
        return part.modelIdentifier

    def choose_kind(self, kind: str = "auto") -> str:
        """``kind`` if the FMU offers it; for ``"auto"`` co-simulation if offered, else ME."""
        if kind == "auto":
            return self.kinds[0]
        if kind not in ("cs", "me"):
            raise FmuError(self.name, f"kind must be auto, cs or me, got {kind!r}")
        if kind not in self.kinds:
            raise FmuError(
                self.name, f"has no {kind} interface (it offers: {', '.join(self.kinds)})"
            )
        return kind


def _platform_dir(fmi_version: str) -> str:
    return fmpy.platform if fmi_version.startswith("2") else fmpy.platform_tuple


def open_fmu(path: str | os.PathLike[str]) -> FmuArchive:
    """Read and check an FMU file.

    Parameters
    ----------
    path : path-like
        The ``.fmu`` file.

    Returns
    -------
    FmuArchive

    Raises
    ------
    FmuError
        If the file is missing, not an FMU, of an FMI version other than 2 or 3,
        or has no binary for this platform.
    """
    p = Path(path)
    if not p.is_file():
        raise FmuError(str(path), "no such FMU file")
    try:
        with zipfile.ZipFile(p) as zf:
            names = set(zf.namelist())
            meta_text = zf.read(METADATA_PATH).decode() if METADATA_PATH in names else None
    except zipfile.BadZipFile:
        raise FmuError(p.name, "is not an FMU (not a zip archive)") from None
    except UnicodeDecodeError as exc:
        raise FmuError(
            p.name, f"has a {METADATA_PATH} that is not UTF-8 text (byte {exc.start})"
        ) from None
    if "modelDescription.xml" not in names:
        raise FmuError(p.name, "is not an FMU (no modelDescription.xml)")
    try:
        md = fmpy.read_model_description(str(p), validate=False)
    except Exception as exc:  # fmpy raises bare Exceptions and lxml errors
        first = (str(exc).strip().splitlines() or [type(exc).__name__])[0]
        raise FmuError(p.name, f"has an invalid modelDescription.xml: {first}") from None
    version = str(md.fmiVersion)
    if not version.startswith(("2.", "3.")):
        raise FmuError(p.name, f"is FMI {version}; FMI 2.0 and 3.0 are supported")
    kinds = tuple(
        k for k, part in (("cs", md.coSimulation), ("me", md.modelExchange)) if part is not None
    )
    if not kinds:
        raise FmuError(p.name, "offers neither co-simulation nor model exchange")
    platform = _platform_dir(version)
    ext = fmpy.sharedLibraryExtension
    parts = {"cs": md.coSimulation, "me": md.modelExchange}
    have = [k for k in kinds if f"binaries/{platform}/{parts[k].modelIdentifier}{ext}" in names]
    if not have:
        found = sorted(
            {n.split("/")[1] for n in names if n.startswith("binaries/") and n.count("/") >= 2}
        )
        sources = (
            "; it has sources, rebuild it here"
            if any(n.startswith("sources/") for n in names)
            else ""
        )
        raise FmuError(
            p.name,
            f"has no binary for this platform ({platform}); binaries for: "
            f"{', '.join(found) or 'none'}{sources}",
        )
    try:
        metadata = json.loads(meta_text) if meta_text else {}
    except json.JSONDecodeError:
        metadata = {}
    return FmuArchive(p, md, version, tuple(have), metadata)
