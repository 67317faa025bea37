"""What the API calls share: the channel set, figures as pictures for a notebook."""

from __future__ import annotations

import inspect
import tempfile
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

from ..core import defaults
from ..core.errors import OptionError, closest
from .paths import words

__all__ = [
    "Channels",
    "channels",
    "Picture",
    "picture",
    "plot_doc",
    "RMS_FIGURE",
    "parse_float_list",
    "parse_assignments",
    "plant_spec",
    "PLANT_KINDS",
    "SIMULATED",
]

#: The channel set of a call: heated segments, or one segment, or ``"1,2,3,4"``.
Channels = int | Sequence[int] | str | None


def channels(
    inputs: Channels, outputs: Channels, segments: int | None = None
) -> tuple[tuple[int, ...], tuple[int, ...]]:
    """The channel set ``inputs -> outputs``, checked (:class:`~workbench.core.errors.OptionError`).

    Parameters
    ----------
    inputs : int, sequence of int, str or None
        Heated segments of the control inputs, from 1 (``None``: the paper's,
        :data:`~workbench.core.defaults.INPUT_SEGMENT`).
    outputs : int, sequence of int, str or None
        Segments whose midpoints are measured, as many as the inputs (``None``: the
        paper's output segment, or the last one of a shorter rod).
    segments : int, optional
        Number of segments of the rod (default the paper's).

    Returns
    -------
    tuple of (tuple of int, tuple of int)
        The input and the output segments.
    """
    from ..model.analysis import check_channels

    segments = defaults.SEGMENTS if segments is None else segments
    ins = defaults.INPUT_SEGMENT if inputs is None else inputs
    outs = min(defaults.OUTPUT_SEGMENT, segments) if outputs is None else outputs
    return check_channels(ins, outs, segments)  # type: ignore[arg-type]


#: The forms of a plant name (:func:`workbench.plants.make_plant`), by kind.
PLANT_KINDS = {
    "design": "design",
    "midr": "midr:M",
    "pde": "pde",
    "fmu": "fmu:PATH",
    "rig": "rig:NAME",
}

#: The plants of a run of SISO trials on a simulated plant.
SIMULATED = ("design", "midr", "pde", "fmu")


def plant_spec(kinds: Sequence[str]) -> Callable[[str], str]:
    """A ``type=`` for ``--plant`` that takes only the plant ``kinds`` of its command.

    The refusal lists those forms only (``simulate`` takes no ``rig:NAME``, ``mimo
    simulate`` no ``design``) and the closest one; a ``midr:M`` is checked for its
    order. Whatever needs the plant itself (an FMU's file) is checked where it is built.
    """
    kinds = tuple(kinds)
    forms = [PLANT_KINDS[k] for k in kinds]
    with_order = [
        f"{f} (M an integer from 1 to {defaults.MAX_ORDER})" if f == "midr:M" else f for f in forms
    ]
    allowed = words(with_order)

    def check(text: str) -> str:
        kind, sep, arg = text.partition(":")
        kind = kind.strip().lower()
        takes_arg = PLANT_KINDS.get(kind, ":").count(":") == 1
        if kind not in kinds or bool(sep) != takes_arg or (takes_arg and not arg.strip()):
            if kind == "rig" and kind not in kinds:
                hint = "a rig runs trials with workbench run"
            else:
                near = closest(text, [f.partition(":")[0] + ":" * f.count(":") for f in forms])
                hint = f"did you mean {near}?" if near else ""
            raise OptionError("plant", allowed, text, hint)
        if kind == "midr":
            try:
                order = int(arg)
            except ValueError:
                order = 0
            if not 1 <= order <= defaults.MAX_ORDER:
                raise OptionError("plant", allowed, text)
        return text

    check.__name__ = "plant"
    return check


class Picture:
    """A figure of the report as a PNG file, shown inline by Jupyter.

    Parameters
    ----------
    path : Path
        The PNG file.
    """

    def __init__(self, path: Path) -> None:
        self.path = Path(path)

    def _repr_png_(self) -> bytes:
        return self.path.read_bytes()

    def __repr__(self) -> str:
        return f"<Picture {self.path}>"


def picture(draw: Callable[[Path], Path], path: str | Path | None, name: str) -> Picture:
    """Draw a figure of the report into ``path`` (a new temporary folder if ``None``)."""
    if path is None:
        path = Path(tempfile.mkdtemp(prefix="workbench-figure-")) / name
    return Picture(draw(Path(path)))


_Method = TypeVar("_Method", bound=Callable[..., Any])

#: What every result's ``plot(path=None)`` takes and gives, after its own summary.
_PLOT = """

Parameters
----------
path : str or Path, optional
    The PNG file to write (default a new temporary file).

Returns
-------
Picture
    The figure (shown inline by Jupyter; ``.path`` is the file).
"""

#: The summary of the figure of trials (a run's and a simulation's).
RMS_FIGURE = "Fig. 8 of the report: RMS of the tracking error per trial (K), true and measured."


def plot_doc(summary: str) -> Callable[[_Method], _Method]:
    """The docstring of a result's ``plot(path=None)``: ``summary``, then what it takes and gives.

    Parameters
    ----------
    summary : str
        What the figure shows (its first line a sentence; more paragraphs may follow).

    Returns
    -------
    callable
        The decorator that sets the method's ``__doc__``.
    """

    def document(method: _Method) -> _Method:
        method.__doc__ = inspect.cleandoc(summary) + _PLOT
        return method

    return document


def parse_float_list(option: str, text: str) -> list[float]:
    """``"0,0.01,0.1"`` -> floats, or :class:`OptionError` naming ``option``."""
    try:
        values = [float(v) for v in text.split(",")]  # an empty item is malformed too
    except ValueError:
        values = []
    if not values or not all(np.isfinite(values)) or any(v < 0 for v in values):
        raise OptionError(option, "a comma-separated list of numbers >= 0", text)
    return values


def parse_assignments(option: str, items: list[str] | None) -> dict[str, float]:
    """``["length=0.3", ...]`` -> ``{"length": 0.3}``, or :class:`OptionError`."""
    out: dict[str, float] = {}
    for item in items or []:
        name, sep, value = item.partition("=")
        try:
            if not sep:
                raise ValueError
            out[name.strip()] = float(value)
        except ValueError:
            raise OptionError(option, "NAME=VALUE with a number as VALUE", item) from None
    return out
