"""The truth plant's rod of a run: the rod of the simulated plant, not the design's.

The design model, the inner loop and L stay on the nominal rod (the paper's,
``models/paper_rod.toml``), as on a rig whose rod is known only to a tolerance;
the simulated plant (``design``, ``midr:M``, ``pde``) is built on the truth rod:
a rod file (``truth_rod``, loaded by :func:`workbench.model.rod.load_rod`) and/or
single parameters replaced (``truth_param``: ``NAME=VALUE`` items; VALUE in SI
units, or ``P%`` of the rod's value). Every parameter is checked against its
plausible range (:data:`workbench.model.rod.RANGES`). The truth rod is recorded
in ``config.json`` (``truth_rod``) and a resumed run uses it again. The options
are ``--truth-rod`` and ``--truth-param`` of ``workbench simulate`` and
``workbench run`` (:mod:`workbench.cli._truth`).
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Mapping, Sequence
from typing import Any

from ..core.errors import OptionError

__all__ = [
    "TRUTH_OPTIONS",
    "refuse_truth_for",
    "stored_truth_rod",
    "truth_config",
    "truth_rod",
]

#: The options of the truth rod (with ``--resume`` they come from the run folder).
TRUTH_OPTIONS = ("truth_rod", "truth_param")


def _value(name: str, text: str, base: float) -> float:
    """A parameter's value in SI units from ``text`` (a number, or ``P%`` of ``base``)."""
    from ..model.rod import PARAMETERS, RANGES

    raw = text.strip()
    try:
        value = float(raw[:-1]) / 100.0 * base if raw.endswith("%") else float(raw)
    except ValueError:
        value = math.nan
    low, high = RANGES[name]
    unit = PARAMETERS[name][1]
    if not (low <= value <= high):  # NaN too
        raise OptionError(
            "truth_param", f"{name}=VALUE with VALUE in [{low:g}, {high:g}] {unit}", text
        )
    return value


def _params(items: Sequence[str], base: Any) -> dict[str, float]:
    """``NAME=VALUE`` items as SI values, each name once and known."""
    from ..model.rod import PARAMETERS

    out: dict[str, float] = {}
    for item in items:
        name, sep, text = str(item).partition("=")
        name = name.strip()
        if not sep or name not in PARAMETERS:
            allowed = "NAME=VALUE with NAME one of " + ", ".join(PARAMETERS)
            raise OptionError("truth_param", allowed, item)
        if name in out:
            raise OptionError("truth_param", f"each parameter once ({name} given twice)", item)
        out[name] = _value(name, text, float(getattr(base, name)))
    return out


def truth_rod(args: argparse.Namespace) -> Any:
    """The truth rod of the command line (a :class:`~workbench.model.rod.Rod`), or None.

    Raises
    ------
    OptionError
        For a missing or bad rod file, an unknown parameter or a value outside
        its plausible range (one line; exit code 2).
    """
    path = getattr(args, "truth_rod", None)
    items = getattr(args, "truth_param", None) or []
    if path is None and not items:
        return None
    from ..model.rod import Rod, load_rod

    try:
        base = load_rod(path) if path is not None else Rod.paper()
    except OptionError as exc:
        if exc.option != "rod":  # a ConfigError names the file and its key: kept
            raise
        raise OptionError("truth_rod", exc.allowed, exc.value) from None
    params = _params(items, base)
    name = base.name + ("" if not params else " with " + ", ".join(sorted(params)))
    return base.with_params(params, name=name) if params else base


def truth_config(rod: Any) -> dict[str, object] | None:
    """What ``config.json`` records of the truth rod (``truth_rod``): SI values and name."""
    if rod is None:
        return None
    from ..model.rod import PARAMETERS

    out: dict[str, object] = {p: float(getattr(rod, p)) for p in PARAMETERS}
    out.update(segments=int(rod.segments), name=str(rod.name))
    return out


def stored_truth_rod(recorded: Mapping[str, Any] | None) -> Any:
    """The truth rod a run folder recorded (:func:`truth_config`), or None."""
    if not recorded:
        return None
    from ..model.rod import PARAMETERS, Rod

    try:
        values = {p: float(recorded[p]) for p in PARAMETERS}
        return Rod(
            **values, segments=int(recorded["segments"]), name=str(recorded.get("name", "rod"))
        )
    except (KeyError, TypeError, ValueError):
        raise OptionError("resume", "a run folder with a readable truth_rod", recorded) from None


def refuse_truth_for(spec: str, rod: Any) -> None:
    """A truth rod is for the internal simulated plants only (not fmu:PATH or rig:NAME)."""
    kind = str(spec).strip().lower().partition(":")[0]
    if rod is not None and kind in ("fmu", "rig"):
        raise OptionError(
            "truth_rod", "given only with a plant built from a rod (design, midr:M or pde)", spec
        )
