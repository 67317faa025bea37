"""The parameters a study can vary, with their units, defaults and allowed ranges.

Every task of a study is one complete set of these parameters (defaults
filled in), so a task's identity is its parameter values, whatever the spec
that produced it. Rod parameters come twice: ``<name>`` is the rod the design
model is built on, ``truth_<name>`` the rod the truth plant (convergence
margin, trials) stands for; a ``truth_`` parameter not given takes the value
of the design rod's, so the plant is the nominal rod unless perturbed.
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from decimal import Decimal

from ..core import defaults
from ..core.errors import OptionError
from ..design import BACKENDS, METHODS, DesignSettings
from ..model.rod import PARAMETERS as ROD_PARAMETERS
from ..model.rod import Rod

__all__ = [
    "Param",
    "PARAMS",
    "SWEEP_METHODS",
    "ROD_NAMES",
    "TRUTH_NAMES",
    "UNITS",
    "check_point",
    "defaults_for",
    "did_you_mean",
    "resolve",
]


def _units(table: dict[str, str]) -> dict[str, Decimal]:
    return {name: Decimal(factor) for name, factor in table.items()}


#: Unit spellings accepted in a spec, per SI unit: spelling -> exact factor to SI.
UNITS: dict[str, dict[str, Decimal]] = {
    "m": _units({"m": "1", "cm": "0.01", "mm": "0.001"}),
    "kg/m^3": _units({"kg/m^3": "1", "g/cm^3": "1000"}),
    "J/(kg K)": _units({"J/(kg K)": "1", "J/(kg*K)": "1", "kJ/(kg K)": "1000"}),
    "W/(m^2 K)": _units({"W/(m^2 K)": "1", "W/(m^2*K)": "1"}),
    "W/(m K)": _units({"W/(m K)": "1", "W/(m*K)": "1"}),
    "s": _units({"s": "1", "ms": "0.001", "min": "60"}),
    "Hz": _units({"Hz": "1", "mHz": "0.001"}),
    "K": _units({"K": "1", "mK": "0.001"}),
    "rad/sample": _units({"rad/sample": "1"}),
    "1": _units({"1": "1"}),
}


def did_you_mean(name: str, known: Iterable[str]) -> str:
    """`` (did you mean 'x'?)`` for the known name closest to a misspelt ``name``, or ''."""
    by_lower = {k.lower(): k for k in known}
    close = difflib.get_close_matches(name.lower(), list(by_lower), n=1, cutoff=0.6)
    return f" (did you mean {by_lower[close[0]]!r}?)" if close else ""


@dataclass(frozen=True)
class Param:
    """One parameter of a task.

    Parameters
    ----------
    name : str
        Its name in a spec.
    kind : str
        ``int``, ``float`` or ``str``.
    unit : str
        SI unit (``1`` for none).
    meaning : str
        What it is.
    low, high : float
        Allowed closed range (numbers).
    low_open : bool
        Whether ``low`` itself is excluded.
    choices : tuple of str
        Allowed values (strings), empty for any.
    """

    name: str
    kind: str
    unit: str
    meaning: str
    low: float = -math.inf
    high: float = math.inf
    low_open: bool = False
    choices: tuple[str, ...] = ()

    def allowed(self) -> str:
        """The allowed range in words."""
        if self.choices:
            return "one of " + ", ".join(self.choices)
        lo = "(" if self.low_open else "["
        what = "an integer" if self.kind == "int" else "a number"
        return f"{what} in {lo}{self.low:g}, {self.high:g}]" + (
            f" {self.unit}" if self.unit != "1" else ""
        )

    def check(self, value: object, where: str) -> object:
        """``value`` validated (ints stay ints, floats become float), else OptionError."""
        if self.kind == "str":
            if not isinstance(value, str) or (self.choices and value not in self.choices):
                hint = did_you_mean(value, self.choices) if isinstance(value, str) else ""
                raise OptionError(where, self.allowed() + hint, value)
            return value
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise OptionError(where, self.allowed(), value)
        if self.kind == "int":
            if isinstance(value, float) and not value.is_integer():
                raise OptionError(where, self.allowed(), value)
            value = int(value)
        else:
            value = float(value)
        ok = math.isfinite(value) and (value > self.low if self.low_open else value >= self.low)
        if not (ok and value <= self.high):
            raise OptionError(where, self.allowed(), value)
        return value


def _p(name: str, kind: str, unit: str, meaning: str, **kw: object) -> Param:
    return Param(name, kind, unit, meaning, **kw)  # type: ignore[arg-type]


_TRIAL_PLANTS = "pde, design or midr:M"

#: The designs of a task: those of the design problem (38) and the robust design
#: (:func:`workbench.sweep.robust.robust_design`, design (iii)'s problem over a scenario set).
SWEEP_METHODS = (*METHODS, "robust")

#: Every parameter of a task, in the order of the table and the dataset.
PARAMS: dict[str, Param] = {
    p.name: p
    for p in [
        _p(
            "order",
            "int",
            "1",
            "Bernstein order M of the design model",
            low=1,
            high=defaults.MAX_ORDER,
        ),
        _p(
            "segments",
            "int",
            "1",
            "segments (Peltier elements) of the rod",
            low=1,
            high=defaults.MAX_SEGMENTS,
        ),
        _p(
            "input_segment",
            "int",
            "1",
            "segment of the control input u",
            low=1,
            high=defaults.MAX_SEGMENTS,
        ),
        _p(
            "output_segment",
            "int",
            "1",
            "segment whose midpoint is y",
            low=1,
            high=defaults.MAX_SEGMENTS,
        ),
        _p("sample_time", "float", "s", "sampling period T_s", low=0.0, low_open=True, high=1e4),
        *[_p(n, "float", u, m, low=0.0, low_open=True) for n, (_, u, m) in ROD_PARAMETERS.items()],
        _p(
            "truth_order",
            "int",
            "1",
            "truth plant: 0 = the exact PDE, M >= 1 = MIDR(M)",
            low=0,
            high=defaults.MAX_ORDER,
        ),
        _p(
            "truth_segments",
            "int",
            "1",
            "MIDR segments of a MIDR truth plant (odd multiple of segments; 0 = segments)",
            low=0,
            high=defaults.MAX_SEGMENTS,
        ),
        *[
            _p("truth_" + n, "float", u, "truth rod: " + m, low=0.0, low_open=True)
            for n, (_, u, m) in ROD_PARAMETERS.items()
        ],
        _p(
            "method",
            "str",
            "1",
            "ILC design (i), (ii), (iii), or robust (over alpha, lambda, c_p, rho within +-20 % "
            "of the design rod; gamma_max 0.99)",
            choices=SWEEP_METHODS,
        ),
        _p("backend", "str", "1", "design backend", choices=BACKENDS),
        _p("solver", "str", "1", "solver of the backend ('' = its default)"),
        _p(
            "g",
            "float",
            "1",
            "bound g on |L|",
            low=defaults.DESIGN_G_RANGE[0],
            high=defaults.DESIGN_G_RANGE[1],
        ),
        _p(
            "omega_r",
            "float",
            "rad/sample",
            "frequency of the convergence term",
            low=0.0,
            high=math.pi,
        ),
        _p("taps", "int", "1", "FIR length s of L", low=1, high=defaults.MAX_LEARNING_TAPS),
        _p("grid", "int", "1", "design grid size K", low=2, high=defaults.MAX_DESIGN_GRID),
        _p("q_order", "int", "1", "order n of the Q-filter", low=1, high=20),
        _p("cutoff_hz", "float", "Hz", "Q-filter cutoff", low=0.0, low_open=True),
        _p(
            "frequencies",
            "int",
            "1",
            "dense grid of the convergence margin",
            low=2,
            high=1_000_000,
        ),
        _p("plant", "str", "1", f"plant of the trials ({_TRIAL_PLANTS}), on the truth rod"),
        _p("trials", "int", "1", "number K of trials (0: none)", low=0, high=1000),
        _p("noise", "float", "K", "measurement noise std", low=0.0, high=10.0),
        _p("seed", "int", "1", "seed of the noise", low=0, high=2**63 - 1),
    ]
}

#: Rod parameters of the design rod and of the truth rod.
ROD_NAMES = tuple(ROD_PARAMETERS)
TRUTH_NAMES = tuple("truth_" + n for n in ROD_PARAMETERS)


def defaults_for(rod: Rod) -> dict[str, object]:
    """Default value of every parameter but the ``truth_`` rod ones (which follow the rod)."""
    out: dict[str, object] = {
        "order": defaults.ORDER,
        "segments": rod.segments,
        "input_segment": defaults.INPUT_SEGMENT,
        "output_segment": defaults.OUTPUT_SEGMENT,
        "sample_time": defaults.SAMPLE_TIME,
        **{n: float(getattr(rod, n)) for n in ROD_NAMES},
        "truth_order": 0,
        "truth_segments": 0,
        "method": defaults.TRIAL_DESIGN,
        "backend": defaults.DESIGN_BACKEND,
        "solver": "",
        "g": defaults.DESIGN_G,
        "omega_r": defaults.DESIGN_OMEGA_R,
        "taps": defaults.LEARNING_TAPS,
        "grid": defaults.DESIGN_GRID,
        "q_order": defaults.QFILTER_ORDER,
        "cutoff_hz": defaults.QFILTER_CUTOFF_HZ,
        "frequencies": defaults.CERTIFY_FREQUENCIES,
        "plant": defaults.PLANT,
        "trials": defaults.TRIALS,
        "noise": defaults.NOISE_STD,
        "seed": defaults.SEED,
    }
    return out


def resolve(values: Mapping[str, object], base: Mapping[str, object]) -> dict[str, object]:
    """A complete task: ``base`` (defaults) overridden by ``values``; truth rod follows the rod."""
    out = {**base, **values}
    for n in ROD_NAMES:
        out.setdefault("truth_" + n, out[n])
    return {k: out[k] for k in PARAMS}


def check_point(point: Mapping[str, object], where: str) -> None:
    """Consistency of one complete task (ranges between parameters), else OptionError."""
    segs = int(point["segments"])  # type: ignore[call-overload]
    for name in ("input_segment", "output_segment"):
        if int(point[name]) > segs:  # type: ignore[call-overload]
            raise OptionError(
                f"{where}{name}", f"an integer in [1, {segs}] (segments)", point[name]
            )
    nyquist = 0.5 / float(point["sample_time"])  # type: ignore[arg-type]
    if not float(point["cutoff_hz"]) < nyquist:  # type: ignore[arg-type]
        raise OptionError(
            f"{where}cutoff_hz", f"below the Nyquist frequency {nyquist:g} Hz", point["cutoff_hz"]
        )
    ts = int(point["truth_segments"])  # type: ignore[call-overload]
    if int(point["truth_order"]) == 0 and ts not in (0, segs):  # type: ignore[call-overload]
        raise OptionError(
            f"{where}truth_segments",
            "0 (or equal to segments) when truth_order = 0 (the exact PDE)",
            ts,
        )
    if ts and (ts % segs or (ts // segs) % 2 == 0):
        raise OptionError(f"{where}truth_segments", f"an odd multiple of segments = {segs}", ts)
    plant = str(point["plant"])
    kind, sep, arg = plant.partition(":")
    if not (
        (kind in ("pde", "design") and not sep)
        or (kind == "midr" and arg.isdigit() and int(arg) >= 1)
    ):
        raise OptionError(f"{where}plant", _TRIAL_PLANTS, plant)
    for n in (*ROD_NAMES, *TRUTH_NAMES):
        v = float(point[n])  # type: ignore[arg-type]
        if not (math.isfinite(v) and v > 0):
            raise OptionError(f"{where}{n}", "a finite number > 0", v)
    _check_design(point, where)


def _check_design(point: Mapping[str, object], where: str) -> None:
    """The design settings of a task, validated by the design itself (one set of ranges)."""
    names = ("method", "g", "omega_r", "taps", "grid", "q_order", "cutoff_hz")
    values = {n: point[n] for n in names}
    if values["method"] == "robust":  # design (iii)'s problem, over a scenario set
        values["method"] = "proposed"
    try:
        DesignSettings(**values)  # type: ignore[arg-type]
    except OptionError as e:
        raise OptionError(f"{where}{e.option}", e.allowed, e.value, e.hint or None) from None
