"""What to plot of a trial, found from its signals' names and units, for any channel count.

A run folder names its signals; the monitor does not assume how many channels a
run has. A signal ``<base>_<j>`` (``y_measured_2``, ``applied_Qdot_4``) is
channel ``j`` of ``<base>``; a two-dimensional dataset ``<base>`` of shape
(P, m) is channels 1..m (stored whole, as a refactored run folder may); a
plain ``<base>`` is a single channel. From those:

measured outputs
    ``y_measured`` (what the sensors read) or, without it, ``y``; each paired
    with the reference of its channel (``reference_<j>``, or ``reference``
    when there is one reference for all);
heat flows
    the heat flows read back from the plant (``applied_*``) where the plant
    records them, else the applied heat flows ``u`` and the disturbing heat
    flow (``disturbance_heat_flow``);
time, late, ambient
    ``time`` (s on the plant clock), ``late`` (1 where a deadline was missed),
    ``theta_a`` (the ambient sensor).

Units come from the file (each dataset's ``unit`` attribute).
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from dataclasses import dataclass, field

__all__ = ["Series", "Layout", "layout", "channel_of"]

_CHANNEL = re.compile(r"^(?P<base>.+?)_(?P<j>\d+)$")
#: Measured outputs, best first.
OUTPUT_BASES = ("y_measured", "y")
REFERENCE_BASE = "reference"
APPLIED_PREFIX = "applied_"
HEAT_BASES = ("u", "disturbance_heat_flow")


@dataclass(frozen=True)
class Series:
    """One plotted signal.

    Attributes
    ----------
    name : str
        Its name on the page (``y_measured_2``; a column j of a 2-D dataset
        ``y_measured`` is named ``y_measured_<j>`` too).
    source : str
        The dataset in the file.
    column : int or None
        Its column in a 2-D dataset (None: the dataset is 1-D).
    unit : str
        Its unit, as the file says.
    channel : str
        Its channel number (``""`` for a signal of one channel).
    """

    name: str
    source: str
    column: int | None
    unit: str
    channel: str


@dataclass(frozen=True)
class Layout:
    """What to plot of a trial with these signals.

    Attributes
    ----------
    outputs : list of (Series, Series or None)
        Each measured output with its reference.
    heat : list of Series
        The heat flows.
    time, late, ambient : Series or None
        The sample times, the late flags and the ambient sensor, if recorded.
    """

    outputs: list[tuple[Series, Series | None]] = field(default_factory=list)
    heat: list[Series] = field(default_factory=list)
    time: Series | None = None
    late: Series | None = None
    ambient: Series | None = None

    @property
    def series(self) -> list[Series]:
        """Every signal the layout plots or uses, each once."""
        out: list[Series] = []
        for y, r in self.outputs:
            out += [y] + ([r] if r is not None else [])
        out += self.heat
        out += [s for s in (self.time, self.late, self.ambient) if s is not None]
        return list({s.name: s for s in out}.values())

    @property
    def channels(self) -> int:
        """The number of measured outputs."""
        return len(self.outputs)


def channel_of(name: str) -> tuple[str, str]:
    """(base, channel) of a signal's name: ``y_measured_2`` -> (``y_measured``, ``2``)."""
    m = _CHANNEL.match(name)
    return (m["base"], m["j"]) if m else (name, "")


def _expand(shapes: Mapping[str, tuple[int, ...]], units: Mapping[str, str]) -> list[Series]:
    """Every 1-D signal, and every column of a 2-D one, as a Series."""
    out: list[Series] = []
    for source, shape in shapes.items():
        unit = units.get(source, "")
        if len(shape) == 2:
            for j in range(shape[1]):
                out.append(Series(f"{source}_{j + 1}", source, j, unit, str(j + 1)))
        elif len(shape) == 1:
            out.append(Series(source, source, None, unit, channel_of(source)[1]))
    return out


def _by_base(series: list[Series]) -> dict[str, list[Series]]:
    groups: dict[str, list[Series]] = {}
    for s in series:
        base = s.source if s.column is not None else channel_of(s.name)[0]
        groups.setdefault(base, []).append(s)
    for group in groups.values():
        group.sort(key=lambda s: (int(s.channel) if s.channel else 0, s.name))
    return groups


def layout(shapes: Mapping[str, tuple[int, ...]], units: Mapping[str, str]) -> Layout:
    """The :class:`Layout` of a trial whose datasets have these shapes and units.

    Parameters
    ----------
    shapes : mapping of str to tuple of int
        Dataset name -> its shape ((P,) or (P, m); others are left out).
    units : mapping of str to str
        Dataset name -> its unit.
    """
    series = _expand(shapes, units)
    groups = _by_base(series)
    plain = {s.name: s for s in series}
    outputs: list[tuple[Series, Series | None]] = []
    base = next((b for b in OUTPUT_BASES if b in groups), None)
    if base is not None:
        refs = {s.channel: s for s in groups.get(REFERENCE_BASE, [])}
        for y in groups[base]:
            ref = refs.get(y.channel) or (refs.get("") if len(refs) == 1 else None)
            outputs.append((y, ref))
    applied = [s for s in series if s.name.startswith(APPLIED_PREFIX)]
    if applied:
        heat = sorted(applied, key=lambda s: (int(s.channel) if s.channel else 0, s.name))
    else:
        heat = [s for b in HEAT_BASES for s in groups.get(b, [])]
    return Layout(outputs, heat, plain.get("time"), plain.get("late"), plain.get("theta_a"))
