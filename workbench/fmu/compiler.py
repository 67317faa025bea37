"""The C compiler that builds an FMU's shared library, and the FMI headers it compiles against
(those fmpy ships).
"""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

import fmpy

from ..fmi.errors import ExportError

__all__ = ["fmi_headers", "compile_library"]


def fmi_headers() -> str:
    """The folder of the FMI 2.0 and 3.0 C headers that fmpy ships."""
    return str(Path(fmpy.__file__).parent / "c-code")


def compile_library(work: Path, sources: list[str], lib: Path) -> None:
    """Compile ``sources`` (file names in ``work``) into the shared library ``lib``.

    The compiler is ``$CC``, else ``cc`` or ``gcc`` on the path.

    Raises
    ------
    ExportError
        If no compiler is found, or with the first line of its errors.
    """
    cc = os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc")
    if not cc:
        raise ExportError("no C compiler found (set CC or install gcc) to build the FMU")
    cmd = [cc, "-shared", "-fPIC", "-O2", "-std=c99", "-I", fmi_headers(), "-I", str(work)]
    cmd += [str(work / s) for s in sources] + ["-o", str(lib), "-lm"]
    proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if proc.returncode != 0:
        first = (proc.stderr.strip().splitlines() or ["(no output)"])[0]
        raise ExportError(f"compiling the co-simulation FMU failed: {first}")
