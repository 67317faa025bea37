"""Opening an FMU file: the checks that make a bad file one clear message.

A missing file, a file that is not an FMU (not a zip archive, no or an invalid
``modelDescription.xml``), or an FMU without a binary for this platform each
raise :class:`~workbench.fmi.errors.FmuError` naming the file. Before anything
is read from the archive:

* every member name is checked: no absolute path, drive letter, backslash,
  ``..`` component, NUL, symbolic link or duplicate;
* sizes are capped: no member may expand to more than
  :data:`~workbench.core.defaults.FMU_MAX_MEMBER_BYTES` (``modelDescription.xml`` to
  more than ``FMU_MAX_DESCRIPTION_BYTES``), all of them together to more than
  ``FMU_MAX_TOTAL_BYTES``, and there may be at most ``FMU_MAX_MEMBERS`` of them.
  The declared sizes are checked first and the bytes actually produced are
  counted again while extracting (:func:`extract_fmu`), so a lying header is
  caught too.

The model description is then checked against the FMI schema (fmpy's XSD
validation and its consistency checks) before any binary of the FMU is loaded;
a description that fails is refused.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import shutil
import socket
import stat
import tempfile
import time
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import fmpy
from fmpy.model_description import ModelDescription, ValidationError

from ..core import defaults
from ..core.errors import RunFailure
from .errors import FmuError

__all__ = ["FmuArchive", "open_fmu", "extract_fmu", "owned_folder", "METADATA_PATH"]

#: Where an FMU exported by the workbench records how it was made (JSON), inside the archive.
METADATA_PATH = "resources/workbench.json"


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
    own : bool
        Whether the FMU is one the workbench exported, unchanged: its metadata
        names the workbench as generator and records the SHA-256 of every
        binary, and every binary in the archive matches (see
        :func:`workbench.fmi.plant.FmuPlant` for what follows from it).
    """

    path: Path
    model_description: ModelDescription
    fmi_version: str
    kinds: tuple[str, ...]
    metadata: dict[str, Any]
    own: bool = False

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


def _bad_name(name: str) -> str | None:
    """Why a member name is unsafe to extract, or None."""
    if "\x00" in name:
        return "a NUL character"
    if "\\" in name:
        return "a backslash (FMI paths use forward slashes)"
    if name.startswith("/"):
        return "an absolute path"
    if ":" in name:
        return "a drive letter or device name"
    if any(part == ".." for part in name.split("/")):
        return "a '..' component (it would land outside the FMU's folder)"
    return None


def _check_members(p: Path, zf: zipfile.ZipFile) -> list[zipfile.ZipInfo]:
    """The members of an FMU archive, each name and size checked (see the module docstring)."""
    infos = zf.infolist()
    if len(infos) > defaults.FMU_MAX_MEMBERS:
        raise FmuError(
            p.name,
            f"has {len(infos)} members, more than the limit of {defaults.FMU_MAX_MEMBERS} "
            "(workbench.core.defaults.FMU_MAX_MEMBERS)",
        )
    seen: set[str] = set()
    total = 0
    for info in infos:
        name = info.filename
        why = _bad_name(name)
        if why is not None:
            raise FmuError(p.name, f"has a member {name!r} with {why}; refused")
        if stat.S_ISLNK(info.external_attr >> 16):
            raise FmuError(p.name, f"has a member {name!r} that is a symbolic link; refused")
        if name in seen:
            raise FmuError(p.name, f"has the member {name!r} twice; refused")
        seen.add(name)
        limit = (
            defaults.FMU_MAX_DESCRIPTION_BYTES
            if name == "modelDescription.xml"
            else defaults.FMU_MAX_MEMBER_BYTES
        )
        which = (
            "FMU_MAX_DESCRIPTION_BYTES"
            if name == "modelDescription.xml"
            else ("FMU_MAX_MEMBER_BYTES")
        )
        if info.file_size > limit:
            raise FmuError(
                p.name,
                f"member {name!r} expands to {info.file_size} bytes, more than the limit of "
                f"{limit} bytes (workbench.core.defaults.{which}); refused",
            )
        total += info.file_size
    if total > defaults.FMU_MAX_TOTAL_BYTES:
        raise FmuError(
            p.name,
            f"expands to {total} bytes in all, more than the limit of "
            f"{defaults.FMU_MAX_TOTAL_BYTES} bytes (workbench.core.defaults.FMU_MAX_TOTAL_BYTES); "
            "refused",
        )
    return infos


def _sha256(zf: zipfile.ZipFile, name: str) -> str:
    h = hashlib.sha256()
    with zf.open(name) as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def _is_own(zf: zipfile.ZipFile, names: set[str], metadata: dict[str, Any]) -> bool:
    """Whether the metadata says the workbench made the FMU and every binary is as it wrote it."""
    generator = metadata.get("generator")
    digests = metadata.get("binaries")
    if not (isinstance(generator, str) and generator.startswith("workbench ")):
        return False
    if not isinstance(digests, dict) or not digests:
        return False
    binaries = {n for n in names if n.startswith("binaries/") and not n.endswith("/")}
    if binaries != set(digests):
        return False
    return all(
        isinstance(digests[n], str) and _sha256(zf, n) == digests[n] for n in sorted(binaries)
    )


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
        If the file is missing, not an FMU, has an unsafe or oversized member, a
        model description that fails the FMI schema, an FMI version other than 2
        or 3, or no binary for this platform.
    """
    p = Path(path)
    if not p.is_file():
        raise FmuError(str(path), "no such FMU file")
    try:
        with zipfile.ZipFile(p) as zf:
            _check_members(p, zf)
            names = set(zf.namelist())
            meta_text = zf.read(METADATA_PATH).decode() if METADATA_PATH in names else None
            try:
                metadata = json.loads(meta_text) if meta_text else {}
            except json.JSONDecodeError:
                metadata = {}
            if not isinstance(metadata, dict):
                metadata = {}
            own = _is_own(zf, names, metadata)
    except (zipfile.BadZipFile, zipfile.LargeZipFile, NotImplementedError, EOFError) as exc:
        what = "not a zip archive" if isinstance(exc, zipfile.BadZipFile) else str(exc)
        raise FmuError(p.name, f"is not an FMU ({what})") from None
    except UnicodeDecodeError as exc:
        raise FmuError(
            p.name, f"has a {METADATA_PATH} that is not UTF-8 text (byte {exc.start})"
        ) from None
    except OSError as exc:
        raise FmuError(p.name, f"cannot be read: {exc.strerror or exc}") from None
    if "modelDescription.xml" not in names:
        raise FmuError(p.name, "is not an FMU (no modelDescription.xml)")
    try:
        # the FMI schema (fmpy's XSD) and fmpy's consistency checks, before any binary is loaded
        md = fmpy.read_model_description(str(p), validate=True)
    except ValidationError as exc:
        problems = [str(q).strip().splitlines()[0] for q in exc.problems if str(q).strip()]
        more = f" (and {len(problems) - 1} more)" if len(problems) > 1 else ""
        first = problems[0] if problems else "no details"
        raise FmuError(
            p.name, f"has a modelDescription.xml that fails the FMI schema check: {first}{more}"
        ) from None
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
    return FmuArchive(p, md, version, tuple(have), metadata, own)


def extract_fmu(archive: FmuArchive, dest: str | os.PathLike[str]) -> Path:
    """Extract an FMU into the folder ``dest`` (which must exist), within the size limits.

    Member names were checked by :func:`open_fmu`; here each member is written
    below ``dest`` only, and the bytes actually produced are counted against
    the per-member and total limits (a zip header may understate them).

    Raises
    ------
    FmuError
        If a member expands beyond a limit or a name escapes ``dest``.
    RunFailure
        If the folder cannot be written (a full disk, say).
    """
    root = Path(dest).resolve()
    total = 0
    chunk = 1 << 20
    try:
        with zipfile.ZipFile(archive.path) as zf:
            for info in _check_members(archive.path, zf):
                target = (root / info.filename).resolve()
                if target != root and root not in target.parents:
                    raise FmuError(archive.name, f"member {info.filename!r} escapes its folder")
                if info.is_dir():
                    target.mkdir(parents=True, exist_ok=True)
                    continue
                target.parent.mkdir(parents=True, exist_ok=True)
                limit = (
                    defaults.FMU_MAX_DESCRIPTION_BYTES
                    if info.filename == "modelDescription.xml"
                    else defaults.FMU_MAX_MEMBER_BYTES
                )
                written = 0
                with zf.open(info) as src, open(target, "wb") as dst:
                    while block := src.read(chunk):
                        written += len(block)
                        total += len(block)
                        if written > limit or total > defaults.FMU_MAX_TOTAL_BYTES:
                            raise FmuError(
                                archive.name,
                                f"member {info.filename!r} expands beyond the limits "
                                f"({limit} bytes per member, {defaults.FMU_MAX_TOTAL_BYTES} "
                                "in all); refused",
                            )
                        dst.write(block)
    except zipfile.BadZipFile as exc:
        raise FmuError(archive.name, f"is a damaged zip archive ({exc})") from None
    except OSError as exc:
        raise RunFailure(
            f"{archive.name}: cannot extract into {root}: {exc.strerror or exc}"
        ) from None
    return root


_HOST = re.sub(r"[^A-Za-z0-9-]", "-", socket.gethostname())[:40] or "host"
_OWNED = re.compile(r"^wb_fmu_(?:build_)?(?P<host>[A-Za-z0-9-]+)_(?P<pid>[0-9]+)_")
#: A folder younger than this is never swept (s): its owner may be starting.
_SWEEP_AGE = 60.0


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # someone else's process: alive
        return True
    return True


def sweep_stale(folder: str | None = None) -> list[str]:
    """Remove the FMU folders that a killed workbench left in the temporary folder.

    A folder of :func:`owned_folder` carries its owner's host and PID in its
    name; one of this host whose owner is no longer running (it was SIGKILLed)
    is removed. Returns the folders removed.
    """
    root = folder or tempfile.gettempdir()
    removed: list[str] = []
    try:
        entries = list(os.scandir(root))
    except OSError:
        return removed
    now = time.time()
    for entry in entries:
        hit = _OWNED.match(entry.name)
        if not hit or hit["host"] != _HOST or int(hit["pid"]) == os.getpid():
            continue
        try:
            if not entry.is_dir(follow_symlinks=False) or now - entry.stat().st_mtime < _SWEEP_AGE:
                continue
        except OSError:
            continue
        if not _alive(int(hit["pid"])):
            shutil.rmtree(entry.path, ignore_errors=True)
            removed.append(entry.path)
    return removed


def owned_folder(kind: str = "") -> str:
    """A new temporary folder named after this process (``wb_fmu_[kind_]HOST_PID_...``).

    Leftovers of killed processes are swept first (:func:`sweep_stale`).
    """
    sweep_stale()
    prefix = f"wb_fmu_{kind + '_' if kind else ''}{_HOST}_{os.getpid()}_"
    return tempfile.mkdtemp(prefix=prefix)
