"""The uncertainty of a robust design: an uncertain rod as a sweep spec, its box, its draws.

The uncertainty is a sweep spec (:mod:`workbench.sweep.spec`) whose ``[random]``
table names the uncertain rod parameters (``truth_NAME``) with their
distributions, parsed and drawn by the sweep engine's own parser and sampler
(:func:`load_uncertainty`). Its box is each parameter's range (uniform: low to
high; normal: mean +- 3 std; lognormal: median e^(+-3 sigma)); its draws (the
spec's ``samples`` and ``seed``) are the held-out rods of
:func:`workbench.sweep.robust.held_out_check`.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..core.errors import ConfigError, OptionError
from ..model.rod import PARAMETERS, RANGES, Rod
from .spec import Study, parse_spec

__all__ = [
    "Uncertainty",
    "load_uncertainty",
    "parse_uncertainty",
    "DEFAULT_UNCERTAINTY",
    "BOX_SIGMAS",
]

#: Width of the box of a normal or lognormal draw, in standard deviations.
BOX_SIGMAS = 3.0
_TABLES = ("study", "random")

#: The default uncertainty: alpha, lambda, c_p and rho each uniform within +-20 % of the
#: nominal rod, the 1000 held-out rods of the robustness study (studies/robustness.toml).
DEFAULT_UNCERTAINTY = """\
[study]
name = "rod-20-percent"
description = "alpha, lambda, c_p, rho within +-20 % of the nominal rod"

[random]
samples = 1000
seed = 20261215
truth_convection = { dist = "uniform", low = "80 %", high = "120 %" }
truth_conductivity = { dist = "uniform", low = "80 %", high = "120 %" }
truth_specific_heat = { dist = "uniform", low = "80 %", high = "120 %" }
truth_density = { dist = "uniform", low = "80 %", high = "120 %" }
"""


@dataclass(frozen=True)
class Uncertainty:
    """The uncertain rod: the nominal rod, the box of its uncertain parameters, held-out rods.

    Parameters
    ----------
    source : str
        Where it was read from.
    study : Study
        The parsed spec (the sweep engine's draws of the held-out rods).
    names : tuple of str
        The uncertain rod parameters (names of :data:`workbench.model.rod.PARAMETERS`).
    low, high : numpy.ndarray
        The box, SI units of each parameter.
    """

    source: str
    study: Study
    names: tuple[str, ...]
    low: np.ndarray
    high: np.ndarray

    @property
    def rod(self) -> Rod:
        """The nominal rod (the design's)."""
        return self.study.rod

    @property
    def dim(self) -> int:
        """Number of uncertain parameters."""
        return len(self.names)

    @property
    def seed(self) -> int:
        """Seed of the held-out draws (the spec's ``random.seed``)."""
        return int(self.study.seed)

    def values(self, x: np.ndarray) -> np.ndarray:
        """SI values of the points ``x`` of the unit cube, ``(..., dim)``."""
        return self.low + np.clip(np.asarray(x, float), 0.0, 1.0) * (self.high - self.low)

    def rod_at(self, values: np.ndarray) -> Rod:
        """The rod with the uncertain parameters set to ``values`` (SI)."""
        params = {n: float(v) for n, v in zip(self.names, np.ravel(values), strict=True)}
        return self.rod.with_params(params)

    def held_out(self) -> np.ndarray:
        """The held-out rods' values, ``(draws, dim)`` SI, as the sweep engine drew them."""
        tasks = self.study.tasks
        return np.array([[float(t.params["truth_" + n]) for n in self.names] for t in tasks])

    def describe(self, values: np.ndarray) -> dict[str, float]:
        """Parameter name -> value (SI) of one rod."""
        return {n: float(v) for n, v in zip(self.names, np.ravel(values), strict=True)}


def _box(study: Study, source: str) -> tuple[tuple[str, ...], np.ndarray, np.ndarray]:
    names, low, high = [], [], []
    known = ", ".join("truth_" + n for n in PARAMETERS)
    for d in study.draws:
        where = f"random.{d.name}"
        name = d.name.removeprefix("truth_")
        if not d.name.startswith("truth_") or name not in PARAMETERS:
            raise ConfigError(source, where, f"an uncertain rod parameter: one of {known}", d.name)
        if d.dist == "uniform":
            lo, hi = d.a, d.b
        elif d.dist == "normal":
            lo, hi = d.a - BOX_SIGMAS * d.b, d.a + BOX_SIGMAS * d.b
        else:
            lo, hi = d.a * math.exp(-BOX_SIGMAS * d.b), d.a * math.exp(BOX_SIGMAS * d.b)
        r_lo, r_hi = RANGES[name]
        unit = PARAMETERS[name][1]
        if not (r_lo <= lo < hi <= r_hi):
            raise ConfigError(
                source, where, f"a range inside the plausible [{r_lo:g}, {r_hi:g}] {unit}",
                f"{lo:g} .. {hi:g}",
            )  # fmt: skip
        names.append(name)
        low.append(lo)
        high.append(hi)
    return tuple(names), np.array(low), np.array(high)


def parse_uncertainty(text: str, source: str = "uncertainty") -> Uncertainty:
    """Parse an uncertainty spec (a sweep spec with ``[study]`` and ``[random]`` only).

    Raises
    ------
    ConfigError
        The first problem, one line naming the file and the key: what the sweep
        spec parser refuses (an unknown parameter, an empty range ``low >= high``,
        a bad distribution), a table other than ``[study]`` and ``[random]``, a
        drawn parameter that is not a truth rod parameter, a box or a draw outside
        the rod's plausible range (:data:`workbench.model.rod.RANGES`).
    """
    study = parse_spec(text, source)
    data = tomllib.loads(text)  # valid: parse_spec read it
    for key in data:
        if key not in _TABLES:
            raise ConfigError(
                source, key, "only [study] and [random] in an uncertainty spec", f"[{key}]"
            )
    if not study.draws:
        raise ConfigError(source, "random", "the uncertain rod parameters (truth_NAME)", None)
    names, low, high = _box(study, source)
    u = Uncertainty(source, study, names, low, high)
    drawn = u.held_out()
    for j, name in enumerate(names):
        r_lo, r_hi = RANGES[name]
        bad = np.flatnonzero((drawn[:, j] < r_lo) | (drawn[:, j] > r_hi))
        if bad.size:
            raise ConfigError(
                source, f"random.truth_{name}", f"draws inside the plausible [{r_lo:g}, {r_hi:g}]",
                f"{drawn[bad[0], j]:g} (sample {bad[0]})",
            )  # fmt: skip
    return u


def load_uncertainty(path: str | Path) -> Uncertainty:
    """Read an uncertainty spec file (:func:`parse_uncertainty`).

    Raises
    ------
    OptionError
        ``uncertainty`` for a missing or unreadable file; ConfigError for its contents.
    """
    p = Path(path)
    if not p.is_file():
        raise OptionError("uncertainty", "an existing uncertainty spec (TOML)", str(path))
    try:
        text = p.read_bytes().decode("utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise OptionError("uncertainty", "a readable UTF-8 TOML file", f"{path} ({exc})") from None
    return parse_uncertainty(text, str(path))
