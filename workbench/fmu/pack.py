"""The FMU archive: ``resources/workbench.json`` (how the FMU was made, and the digest of
every binary) and the zip file of all the FMU's files.
"""

from __future__ import annotations

import hashlib
import json
import zipfile
from collections.abc import Mapping
from pathlib import Path

import casadi as ca

from ..core.version import __version__
from ..fmi.archive import METADATA_PATH
from .settings import ExportConfig

__all__ = ["metadata", "pack"]


def _sha256(path: str) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def metadata(config: ExportConfig, files: Mapping[str, str]) -> dict[str, object]:
    """What ``resources/workbench.json`` records: how the FMU was made, and its binaries.

    ``binaries`` maps every binary's path in the archive to its SHA-256: the
    mark by which :class:`~workbench.fmi.plant.FmuPlant` recognises the
    workbench's own, unchanged FMUs (run in process; any other FMU runs in a
    child process).
    """
    itf = config.interface
    return {
        "generator": f"workbench {__version__}",
        "binaries": {
            arc: _sha256(local) for local, arc in files.items() if arc.startswith("binaries/")
        },
        "casadi": ca.__version__,  # type: ignore[attr-defined]
        "order": config.order,
        "segments": config.segments,
        "kind": config.kind,
        "fmi": config.fmi,
        "sample_time": config.sample_time,
        "rod": config.rod.name,
        "interface": {
            "heat_flow": itf.heat_flow,
            "ambient": itf.ambient,
            "midpoint": itf.midpoint,
            "heat_flow_unit": itf.heat_flow_unit,
            "full_scale": itf.full_scale,
            "temperature_unit": itf.temperature_unit,
            "ambient_start": itf.ambient_start,
            "parameters": [list(p) for p in itf.parameters],
        },
    }


def pack(config: ExportConfig, files: dict[str, str], work: Path) -> Path:
    """Write ``workbench.json`` and the FMU (a zip of ``files``) into ``work``.

    Parameters
    ----------
    config : ExportConfig
    files : dict of str to str
        Local path -> path in the archive; ``workbench.json`` is added.
    work : Path
        The build folder.

    Returns
    -------
    Path
        The zip file, ``work / "out.fmu"``.
    """
    meta = work / "workbench.json"
    meta.write_text(json.dumps(metadata(config, files), indent=2))
    files[str(meta)] = METADATA_PATH
    tmp_out = work / "out.fmu"
    with zipfile.ZipFile(tmp_out, "w", zipfile.ZIP_DEFLATED) as zf:
        for local, arc in sorted(files.items(), key=lambda kv: kv[1]):
            zf.write(local, arc)
    return tmp_out
