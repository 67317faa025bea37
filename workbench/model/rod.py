"""The heated rod: geometry and material, the problem that every method discretizes.

The rod of Fig. 1 of the paper is a bar of length ``l`` (m), width ``b`` (m) and
height ``h`` (m), heated from below by one Peltier element per segment and
cooled by convection from its top surface; its ends and sides are insulated.
Its temperature obeys the PDE (1)-(5)::

    kappa1 * d(theta)/dt = lambda * d2(theta)/dz2 - kappa2 * theta
                           + sum_i a_ci(z) * Qdot_i + kappa2 * theta_a,

with ``kappa1 = rho * c_p`` (J/(m^3 K)), ``kappa2 = alpha / h`` (W/(m^3 K)) and
``a_ci = 1 / (b h l_seg)`` (1/m^3) on segment i. This module knows nothing of
how the PDE is solved: :mod:`workbench.model.midr` and :mod:`workbench.model.exact` do that.

Rod definitions are data files with units in ``models/`` (TOML); SI units
inside, conversion only when a file is read.
"""

from __future__ import annotations

import dataclasses
import os
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..core import defaults
from ..core.errors import ConfigError, OptionError, check_int, check_positive, check_range

__all__ = ["Rod", "PARAMETERS", "models_dir", "load_rod"]

#: Physical parameters of a rod: name -> (symbol, SI unit, meaning).
PARAMETERS: dict[str, tuple[str, str, str]] = {
    "length": ("l", "m", "length of the rod"),
    "width": ("b", "m", "width of the rod"),
    "height": ("h", "m", "height of the rod"),
    "density": ("rho", "kg/m^3", "density"),
    "specific_heat": ("c_p", "J/(kg K)", "specific heat capacity"),
    "convection": ("alpha", "W/(m^2 K)", "convective heat transfer coefficient, top surface"),
    "conductivity": ("lambda", "W/(m K)", "heat conductivity"),
}

#: Plausible range of each parameter (SI units): beyond it the model's rates leave what
#: double precision represents well (``density = 1e308`` made the heat inputs vanish).
RANGES: dict[str, tuple[float, float]] = {
    "length": (1e-3, 100.0),
    "width": (1e-4, 10.0),
    "height": (1e-4, 10.0),
    "density": (1.0, 1e5),
    "specific_heat": (1.0, 1e5),
    "convection": (1e-3, 1e6),
    "conductivity": (1e-3, 1e4),
}

# Units a rod file may use, per SI unit: spelling -> factor to SI.
_UNITS: dict[str, dict[str, float]] = {
    "m": {"m": 1.0, "cm": 1e-2, "mm": 1e-3},
    "kg/m^3": {"kg/m^3": 1.0, "g/cm^3": 1e3},
    "J/(kg K)": {"J/(kg K)": 1.0, "J/(kg*K)": 1.0, "kJ/(kg K)": 1e3},
    "W/(m^2 K)": {"W/(m^2 K)": 1.0, "W/(m^2*K)": 1.0},
    "W/(m K)": {"W/(m K)": 1.0, "W/(m*K)": 1.0},
}


def _norm_unit(unit: str) -> str:
    return " ".join(unit.replace("·", " ").split())


@dataclass(frozen=True)
class Rod:
    """Geometry and material of a heated rod, in SI units.

    Parameters
    ----------
    length : float
        Length l of the rod, m.
    width : float
        Width b of the rod, m.
    height : float
        Height h of the rod, m.
    density : float
        Density rho, kg/m^3.
    specific_heat : float
        Specific heat capacity c_p, J/(kg K).
    convection : float
        Convective heat transfer coefficient alpha of the top surface, W/(m^2 K).
    conductivity : float
        Heat conductivity lambda, W/(m K).
    segments : int
        Number of equal segments, each under one Peltier element (>= 1).
    name : str
        A label for reports.

    Raises
    ------
    OptionError
        If a parameter is not a finite positive number or ``segments < 1``.
    """

    length: float
    width: float
    height: float
    density: float
    specific_heat: float
    convection: float
    conductivity: float
    segments: int = defaults.SEGMENTS
    name: str = "rod"

    def __post_init__(self) -> None:
        for pname, (_, unit, _) in PARAMETERS.items():
            value = check_positive(pname, getattr(self, pname), unit)
            low, high = RANGES[pname]
            object.__setattr__(self, pname, check_range(pname, value, low, high, unit=unit))
        object.__setattr__(self, "segments", check_int("segments", self.segments, 1))
        if not isinstance(self.name, str):
            raise OptionError("name", "a text", self.name)

    # -- derived quantities -------------------------------------------------
    @property
    def kappa1(self) -> float:
        """Volumetric heat capacity kappa1 = rho c_p, J/(m^3 K)."""
        return self.density * self.specific_heat

    @property
    def kappa2(self) -> float:
        """Convective loss coefficient kappa2 = alpha / h, W/(m^3 K)."""
        return self.convection / self.height

    @property
    def segment_length(self) -> float:
        """Length of one segment, m."""
        return self.length / self.segments

    @property
    def edges(self) -> np.ndarray:
        """Segment edges z_0 = 0, ..., z_S = l, m."""
        return np.linspace(0.0, self.length, self.segments + 1)

    @property
    def midpoints(self) -> np.ndarray:
        """Sensor positions, the geometric midpoints of the segments, m."""
        e = self.edges
        return 0.5 * (e[:-1] + e[1:])

    def parameter_vector(self) -> np.ndarray:
        """The physical parameters in the order of :data:`PARAMETERS`, SI units."""
        return np.array([getattr(self, p) for p in PARAMETERS])

    def check_segment(self, option: str, segment: int) -> int:
        """Validate a segment number (1 to ``segments``) and return it 0-based."""
        return check_int(option, segment, 1, self.segments) - 1

    def with_params(self, params: Mapping[str, float] | None = None, **changes: object) -> Rod:
        """A copy with some parameters replaced.

        Parameters
        ----------
        params : mapping, optional
            Physical parameter name -> new value in SI units (names of :data:`PARAMETERS`).
        **changes
            ``segments`` or ``name``.

        Raises
        ------
        OptionError
            For an unknown parameter name or a value out of range.
        """
        params = dict(params or {})
        for key in params:
            if key not in PARAMETERS:
                raise OptionError("param", "one of " + ", ".join(PARAMETERS), key)
        for key in changes:
            if key not in ("segments", "name"):
                raise OptionError("rod field", "segments or name", key)
        return dataclasses.replace(self, **params, **changes)  # type: ignore[arg-type]

    def describe(self) -> dict[str, dict[str, object]]:
        """Parameters with units, for reports and run folders."""
        out: dict[str, dict[str, object]] = {
            p: {"value": getattr(self, p), "unit": PARAMETERS[p][1]} for p in PARAMETERS
        }
        out["segments"] = {"value": self.segments, "unit": "1"}
        return out

    @classmethod
    def paper(cls) -> Rod:
        """The rod of the paper's case study, read from ``models/paper_rod.toml``."""
        return load_rod(defaults.ROD_FILE)


def models_dir() -> Path:
    """The folder of rod definitions: ``$WORKBENCH_MODELS`` or ``models/`` of the checkout."""
    env = os.environ.get("WORKBENCH_MODELS")
    return Path(env) if env else Path(__file__).resolve().parents[2] / "models"


def load_rod(path: str | os.PathLike[str]) -> Rod:
    """Read a rod definition (TOML with a unit on every number).

    Parameters
    ----------
    path : path-like
        A file, or a file name inside :func:`models_dir`.

    Returns
    -------
    Rod
        The rod in SI units.

    Raises
    ------
    OptionError
        If the file is missing, a parameter is missing, or a unit is not known.
    """
    p = Path(path)
    if not p.exists() and not p.is_absolute():
        p = models_dir() / p
    if not p.is_file():
        raise OptionError("rod", "an existing rod file (TOML)", str(path))
    name = str(path)
    try:
        text = p.read_bytes().decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(
            name, "", "a UTF-8 text file (TOML)", f"byte {exc.start} is not UTF-8"
        ) from None
    except OSError as exc:
        raise OptionError("rod", "a readable rod file (TOML)", f"{path} ({exc.strerror})") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(name, "", "valid TOML", str(exc)) from None
    table = data.get("parameters")
    if not isinstance(table, Mapping):
        raise ConfigError(name, "parameters", "a table of the rod's parameters", table)
    values: dict[str, float] = {}
    for pname, (_, si_unit, _) in PARAMETERS.items():
        key = f"parameters.{pname}"
        if pname not in table:
            raise ConfigError(name, key, "given with a unit: { value = ..., unit = ... }", None)
        entry = table[pname]
        if not isinstance(entry, Mapping) or "value" not in entry or "unit" not in entry:
            raise ConfigError(name, key, "{ value = ..., unit = ... }", entry)
        factors = _UNITS[si_unit]
        raw_unit = entry["unit"]
        unit = _norm_unit(raw_unit) if isinstance(raw_unit, str) else None
        if unit not in factors:
            raise ConfigError(name, f"{key}.unit", "one of " + ", ".join(factors), raw_unit)
        raw = entry["value"]
        if isinstance(raw, bool) or not isinstance(raw, int | float):
            raise ConfigError(name, f"{key}.value", f"a number in {unit}", raw)
        value = float(raw) * factors[unit]
        low, high = RANGES[pname]
        if not (low <= value <= high):  # NaN and inf too
            f = factors[unit]
            raise ConfigError(
                name, f"{key}.value", f"a number in [{low / f:g}, {high / f:g}] {unit}", raw
            )
        values[pname] = value
    segments = data.get("segments", defaults.SEGMENTS)
    if (
        isinstance(segments, bool)
        or not isinstance(segments, int)
        or not (1 <= segments <= defaults.MAX_SEGMENTS)
    ):
        raise ConfigError(
            name, "segments", f"an integer from 1 to {defaults.MAX_SEGMENTS}", segments
        )
    label = data.get("name", p.stem)
    if not isinstance(label, str):
        raise ConfigError(name, "name", "a text", label)
    return Rod(**values, segments=segments, name=label)
