"""The study spec: a TOML file that says what to vary and what to compute.

::

    [study]
    name = "robustness"
    rod = "paper_rod.toml"            # the nominal rod (models/ or a path)
    compute = ["design", "margin"]    # model, design, margin, trials
    trial_samples = 50                # trials only for the first 50 random samples

    [fixed]                           # one value for every task
    g = 20
    cutoff_hz = "20 mHz"

    [grid]                            # one dimension per key, in this order
    method = ["hinf-bounded", "proposed"]
    omega_r = { start = 0, stop = 0.1, num = 5 }
    order = { start = 1, stop = 12 }  # integers, step 1 unless given

    [random]                          # Monte Carlo: one "sample" dimension
    samples = 1000
    seed = 2026
    truth_convection = { dist = "uniform", low = "80 %", high = "120 %" }
    truth_density = { dist = "normal", mean = "100 %", std = "5 %" }
    truth_conductivity = { dist = "lognormal", median = "55 W/(m K)", sigma = 0.1 }

    [[figure]]                        # see workbench.sweep.figures
    kind = "histogram"
    value = "margin"
    by = "method"

    [[summary]]                       # printed and in summary.json
    value = "margin"
    by = "method"
    below = 1.0

A number is in the parameter's SI unit; a string is ``"VALUE UNIT"`` in one of
the units of :data:`workbench.sweep.params.UNITS`, or ``"VALUE %"`` of the
nominal rod's value. Every key, parameter, unit, range and draw is checked when
the spec is read (:func:`load_spec`); the first problem is one line naming the
file, the key and what is allowed.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import os
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .. import __version__
from ..errors import OptionError
from ..rod import Rod, load_rod
from .outputs import GROUPS, OUTPUTS
from .params import PARAMS, ROD_NAMES, UNITS, check_point, defaults_for, resolve

__all__ = ["Axis", "Draw", "Task", "Study", "load_spec", "parse_spec", "FIGURE_KINDS"]

#: Figure kinds and the keys each takes (required, optional).
FIGURE_KINDS: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {
    "heatmap": (("x", "y", "value"), ("title", "file", "log", "select")),
    "histogram": (("value",), ("by", "threshold", "bins", "title", "file", "select")),
    "envelope": (("value",), ("by", "threshold", "title", "file", "select")),
    "line": (("x", "value"), ("by", "xscale", "yscale", "title", "file", "select")),
    "scatter": (("x", "values"), ("by", "yscale", "hline", "title", "file", "select")),
    "spectrum": (("value",), ("by", "threshold", "title", "file", "select")),
}
_TOP = ("study", "fixed", "grid", "random", "figure", "summary")
_STUDY = ("name", "description", "rod", "compute", "trial_samples")
_SUMMARY = ("value", "by", "below")
_DISTS = {"uniform": ("low", "high"), "normal": ("mean", "std"), "lognormal": ("median", "sigma")}
_MAX_TASKS = 10_000_000


@dataclass(frozen=True)
class Axis:
    """A swept parameter: one dimension of the dataset."""

    name: str
    values: tuple[Any, ...]


@dataclass(frozen=True)
class Draw:
    """A parameter drawn at random, one value per Monte Carlo sample (SI units)."""

    name: str
    dist: str
    a: float
    b: float


@dataclass(frozen=True)
class Task:
    """One task: where it sits in the dataset, its complete parameters and what it computes."""

    number: int
    index: tuple[int, ...]
    params: dict[str, Any]
    compute: tuple[str, ...]
    key: str


@dataclass
class Study:
    """A parsed and checked spec."""

    name: str
    description: str
    text: str
    source: str
    rod: Rod
    fixed: dict[str, Any]
    axes: list[Axis]
    draws: list[Draw]
    samples: int
    seed: int
    compute: tuple[str, ...]
    trial_samples: int | None
    figures: list[dict[str, Any]]
    summaries: list[dict[str, Any]]
    drawn: dict[str, np.ndarray] = field(default_factory=dict)
    tasks: list[Task] = field(default_factory=list)

    @property
    def dims(self) -> tuple[str, ...]:
        """Dimensions of the dataset: the grid axes, then ``sample`` if there are draws."""
        return tuple(a.name for a in self.axes) + (("sample",) if self.draws else ())

    @property
    def shape(self) -> tuple[int, ...]:
        """Size of each dimension."""
        return tuple(len(a.values) for a in self.axes) + ((self.samples,) if self.draws else ())

    @property
    def outputs(self) -> list[str]:
        """The output variables the study computes."""
        return [o.name for o in OUTPUTS.values() if o.group in self.compute]


def _err(where: str, allowed: str, value: object) -> OptionError:
    return OptionError(where, allowed, value)


def _check_keys(table: object, allowed: Sequence[str], where: str) -> Mapping[str, Any]:
    if not isinstance(table, Mapping):
        raise _err(where, "a table", table)
    for key in table:
        if key not in allowed:
            raise _err(
                f"{where}.{key}" if where else key, "a known key: " + ", ".join(allowed), key
            )
    return table


def _value(name: str, raw: object, where: str, rod: Rod) -> Any:
    """A spec value of parameter ``name`` in SI units (not yet range-checked)."""
    param = PARAMS[name]
    if param.kind == "str":
        return raw
    if isinstance(raw, str):
        text = raw.strip()
        num, _, unit = text.partition(" ")
        unit = " ".join(unit.split())
        try:
            x = float(num)
        except ValueError:
            raise _err(where, f"a number or 'VALUE UNIT' ({param.unit})", raw) from None
        if unit == "%":
            base = name[6:] if name.startswith("truth_") else name
            if base not in ROD_NAMES:
                raise _err(where, "a percentage only for rod parameters", raw)
            return x / 100.0 * float(getattr(rod, base))
        factors = UNITS.get(param.unit, {})
        if unit not in factors:
            raise _err(
                where, f"'VALUE UNIT' with a unit of {param.unit}: " + ", ".join(factors), raw
            )
        return x * factors[unit]
    if isinstance(raw, bool) or not isinstance(raw, int | float):
        raise _err(where, param.allowed(), raw)
    return raw


def _grid_values(name: str, raw: object, where: str, rod: Rod) -> tuple[Any, ...]:
    param = PARAMS[name]
    if isinstance(raw, list):
        if not raw:
            raise _err(where, "a non-empty list or a range table", raw)
        values = [_value(name, v, f"{where}[{i}]", rod) for i, v in enumerate(raw)]
    elif isinstance(raw, Mapping):
        if param.kind == "str":
            raise _err(where, "a list of values", dict(raw))
        keys = set(raw)
        _check_keys(raw, ("start", "stop", "num", "step", "scale"), where)
        if not {"start", "stop"} <= keys:
            raise _err(where, "a range with start and stop", dict(raw))
        start = float(_value(name, raw["start"], f"{where}.start", rod))
        stop = float(_value(name, raw["stop"], f"{where}.stop", rod))
        scale = raw.get("scale", "linear")
        if scale not in ("linear", "log"):
            raise _err(f"{where}.scale", "linear or log", scale)
        if not (math.isfinite(start) and math.isfinite(stop)) or stop < start:
            raise _err(where, "a range with finite start <= stop", f"{start:g} .. {stop:g}")
        if "num" in raw and "step" in raw:
            raise _err(where, "num or step, not both", dict(raw))
        if "num" in raw:
            num = raw["num"]
            if isinstance(num, bool) or not isinstance(num, int) or not 1 <= num <= 100_000:
                raise _err(f"{where}.num", "an integer in [1, 100000]", num)
            if scale == "log":
                if start <= 0:
                    raise _err(f"{where}.start", "> 0 on a log scale", start)
                arr = np.geomspace(start, stop, num)
            else:
                arr = np.linspace(start, stop, num)
        else:
            if scale == "log":
                raise _err(f"{where}.scale", "log only with num", scale)
            step = raw.get("step", 1)
            if isinstance(step, bool) or not isinstance(step, int | float) or not step > 0:
                raise _err(f"{where}.step", "a number > 0", step)
            count = int(math.floor((stop - start) / step + 1e-9)) + 1
            if count > 100_000:
                raise _err(where, "a range of at most 100000 values", count)
            arr = np.asarray(start + step * np.arange(count), dtype=float)
        values = [v.item() for v in arr]
        if param.kind == "int":
            if not all(float(v).is_integer() for v in values):
                raise _err(where, "a range of integers", dict(raw))
            values = [int(v) for v in values]
    else:
        raise _err(where, "a list of values or a range { start, stop, num | step }", raw)
    checked = tuple(param.check(v, where) for v in values)
    if len(set(checked)) != len(checked):
        raise _err(where, "distinct values (a dimension's coordinates)", list(checked))
    return checked


def _draw(name: str, raw: object, where: str, rod: Rod) -> Draw:
    param = PARAMS[name]
    if param.kind != "float":
        raise _err(where, "a real-valued parameter for a random draw", name)
    if not isinstance(raw, Mapping):
        raise _err(where, "a table { dist = ..., ... }", raw)
    dist = raw.get("dist")
    if dist not in _DISTS:
        raise _err(f"{where}.dist", "one of " + ", ".join(_DISTS), dist)
    table = raw
    ka, kb = _DISTS[dist]
    for key in table:
        if key not in ("dist", ka, kb):
            raise _err(f"{where}.{key}", f"{ka} and {kb} for dist = {dist}", key)
    if ka not in table or kb not in table:
        raise _err(where, f"{ka} and {kb} for dist = {dist}", dict(table))
    a = float(_value(name, table[ka], f"{where}.{ka}", rod))
    if dist == "lognormal":
        b = table[kb]
        if isinstance(b, bool) or not isinstance(b, int | float):
            raise _err(f"{where}.sigma", "a number > 0 (standard deviation of ln)", b)
        b = float(b)
    else:
        b = float(_value(name, table[kb], f"{where}.{kb}", rod))
    if not (math.isfinite(a) and math.isfinite(b)):
        raise _err(where, "finite parameters of the distribution", (a, b))
    if dist == "uniform":
        if not a < b:
            raise _err(where, "low < high", f"{a:g} .. {b:g}")
        param.check(a, f"{where}.low")
        param.check(b, f"{where}.high")
    elif dist == "normal":
        if not b > 0:
            raise _err(f"{where}.std", "> 0", b)
        param.check(a, f"{where}.mean")
    else:
        if not b > 0:
            raise _err(f"{where}.sigma", "> 0", b)
        if not a > 0:
            raise _err(f"{where}.median", "> 0", a)
        param.check(a, f"{where}.median")
    return Draw(name, str(dist), a, b)


def _sample(draws: list[Draw], samples: int, seed: int, where: str) -> dict[str, np.ndarray]:
    """The draws, one generator per parameter (named in a fixed order: sorted names)."""
    out: dict[str, np.ndarray] = {}
    root = np.random.SeedSequence(seed)
    children = root.spawn(len(draws))
    for child, d in zip(children, sorted(draws, key=lambda d: d.name), strict=True):
        rng = np.random.default_rng(child)
        if d.dist == "uniform":
            x = rng.uniform(d.a, d.b, samples)
        elif d.dist == "normal":
            x = rng.normal(d.a, d.b, samples)
        else:
            x = d.a * np.exp(rng.normal(0.0, d.b, samples))
        param = PARAMS[d.name]
        for i, v in enumerate(x):
            try:
                param.check(float(v), d.name)
            except OptionError:
                raise _err(
                    f"{where}.{d.name}", f"draws inside {param.allowed()} (sample {i})", float(v)
                ) from None
        out[d.name] = x
    return {d.name: out[d.name] for d in draws}


def task_key(params: Mapping[str, Any], compute: Sequence[str]) -> str:
    """Hash of a task's parameters, its groups and the workbench version (hex, 24 digits)."""
    doc = {"params": dict(params), "compute": list(compute), "version": __version__}
    text = json.dumps(doc, sort_keys=True, separators=(",", ":"), allow_nan=True)
    return hashlib.sha256(text.encode()).hexdigest()[:24]


def _figures(raw: object, study: Study, where: str) -> list[dict[str, Any]]:
    if raw is None:
        return []
    if not isinstance(raw, list):
        raise _err(where, "an array of tables [[figure]]", raw)
    out = []
    dims = set(study.dims)
    for n, fig in enumerate(raw):
        w = f"{where}[{n}]"
        if not isinstance(fig, Mapping) or fig.get("kind") not in FIGURE_KINDS:
            kind = fig.get("kind") if isinstance(fig, Mapping) else fig
            raise _err(f"{w}.kind", "one of " + ", ".join(FIGURE_KINDS), kind)
        need, opt = FIGURE_KINDS[fig["kind"]]
        _check_keys(fig, ("kind", *need, *opt), w)
        for key in need:
            if key not in fig:
                raise _err(f"{w}.{key}", "given", None)
        names = list(fig.get("values", [])) if "values" in fig else []
        if "value" in fig:
            names.append(fig["value"])
        for v in names:
            if v not in study.outputs:
                raise _err(
                    f"{w}.value", "an output the study computes: " + ", ".join(study.outputs), v
                )
        for key in ("x", "y", "by"):
            if key in fig and fig[key] not in dims:
                raise _err(
                    f"{w}.{key}", "a dimension of the study: " + ", ".join(study.dims), fig[key]
                )
        for key, val in dict(fig.get("select", {})).items():
            if key not in dims:
                raise _err(f"{w}.select.{key}", "a dimension of the study", key)
            axis = next((a for a in study.axes if a.name == key), None)
            if axis is not None and val not in axis.values:
                raise _err(f"{w}.select.{key}", "one of the axis's values", val)
        out.append(dict(fig))
    return out


def _summaries(raw: object, study: Study, where: str) -> list[dict[str, Any]]:
    if raw is None:
        return []
    if not isinstance(raw, list):
        raise _err(where, "an array of tables [[summary]]", raw)
    out = []
    for n, s in enumerate(raw):
        w = f"{where}[{n}]"
        _check_keys(s, _SUMMARY, w)
        if s.get("value") not in study.outputs:
            raise _err(f"{w}.value", "an output the study computes", s.get("value"))
        if OUTPUTS[s["value"]].kind not in ("float", "int", "bool") or OUTPUTS[s["value"]].dim:
            raise _err(f"{w}.value", "a scalar number", s["value"])
        if "by" in s and s["by"] not in study.dims:
            raise _err(f"{w}.by", "a dimension of the study", s["by"])
        if "below" in s and (
            isinstance(s["below"], bool) or not isinstance(s["below"], int | float)
        ):
            raise _err(f"{w}.below", "a number", s["below"])
        out.append(dict(s))
    return out


def parse_spec(text: str, source: str = "spec") -> Study:
    """Parse and check a spec given as TOML text (``source`` names it in errors).

    Raises
    ------
    OptionError
        The first problem: an unknown key or parameter, a value out of range, an
        impossible range or distribution; its option is ``<source>: <key>``.
    """
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise OptionError(f"{source}", "valid TOML", str(exc).splitlines()[0]) from None
    src = f"{source}: "
    try:
        return _parse(data, text, source)
    except OptionError as exc:
        if exc.option.startswith(src):
            raise
        raise OptionError(src + exc.option, exc.allowed, exc.value) from None


def _parse(data: Mapping[str, Any], text: str, source: str) -> Study:
    _check_keys(data, _TOP, "")
    head = _check_keys(data.get("study", {}), _STUDY, "study")
    rod = load_rod(head.get("rod", "paper_rod.toml"))
    compute = head.get("compute", ["model", "design", "margin"])
    if not isinstance(compute, list) or not compute or any(c not in GROUPS for c in compute):
        raise _err("study.compute", "a non-empty list of " + ", ".join(GROUPS), compute)
    groups = set(compute)
    if groups & {"margin", "trials"}:
        groups.add("design")
    ordered = tuple(g for g in GROUPS if g in groups)
    name = head.get("name", Path(source).stem)
    if not isinstance(name, str) or not name:
        raise _err("study.name", "a non-empty string", name)

    used: dict[str, str] = {}

    def claim(pname: str, table: str) -> None:
        if pname not in PARAMS:
            raise _err(f"{table}.{pname}", "a known parameter: " + ", ".join(PARAMS), pname)
        if pname in used:
            raise _err(f"{table}.{pname}", f"given once (it is in [{used[pname]}] too)", pname)
        used[pname] = table

    fixed: dict[str, Any] = {}
    table = data.get("fixed", {})
    if not isinstance(table, Mapping):
        raise _err("fixed", "a table", table)
    for pname, raw in table.items():
        claim(pname, "fixed")
        fixed[pname] = PARAMS[pname].check(
            _value(pname, raw, f"fixed.{pname}", rod), f"fixed.{pname}"
        )
    axes = []
    grid = data.get("grid", {})
    if not isinstance(grid, Mapping):
        raise _err("grid", "a table", grid)
    for pname, raw in grid.items():
        claim(pname, "grid")
        axes.append(Axis(pname, _grid_values(pname, raw, f"grid.{pname}", rod)))
    rnd = data.get("random", {})
    if not isinstance(rnd, Mapping):
        raise _err("random", "a table", rnd)
    draws = []
    samples: Any = 0
    seed: Any = 0
    if rnd:
        samples = rnd.get("samples")
        if isinstance(samples, bool) or not isinstance(samples, int) or not 1 <= samples <= 10**6:
            raise _err("random.samples", "an integer in [1, 1000000]", samples)
        seed = rnd.get("seed")
        if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
            raise _err("random.seed", "an integer >= 0 (the draws are always seeded)", seed)
        for pname, raw in rnd.items():
            if pname in ("samples", "seed"):
                continue
            claim(pname, "random")
            draws.append(_draw(pname, raw, f"random.{pname}", rod))
        if not draws:
            raise _err("random", "at least one parameter to draw", "none")
    trial_samples = head.get("trial_samples")
    if trial_samples is not None:
        if not draws:
            raise _err("study.trial_samples", "given only with [random] draws", trial_samples)
        if (
            isinstance(trial_samples, bool)
            or not isinstance(trial_samples, int)
            or not (0 <= trial_samples <= samples)
        ):
            raise _err("study.trial_samples", f"an integer in [0, {samples}]", trial_samples)
        if "trials" not in ordered:
            raise _err("study.trial_samples", "given only when compute has trials", trial_samples)
    study = Study(
        name=name,
        description=str(head.get("description", "")),
        text=text,
        source=source,
        rod=rod,
        fixed=fixed,
        axes=axes,
        draws=draws,
        samples=samples,
        seed=seed,
        compute=ordered,
        trial_samples=trial_samples,
        figures=[],
        summaries=[],
    )
    total = math.prod(study.shape)
    if total > _MAX_TASKS:
        raise _err("grid", f"at most {_MAX_TASKS} tasks", total)
    study.figures = _figures(data.get("figure"), study, "figure")
    study.summaries = _summaries(data.get("summary"), study, "summary")
    study.drawn = _sample(draws, samples, seed, "random") if draws else {}
    _expand(study)
    return study


def _expand(study: Study) -> None:
    base = defaults_for(study.rod)
    tasks = []
    ranges = [range(n) for n in study.shape]
    checked_solvers: set[tuple[str, str]] = set()
    for number, index in enumerate(itertools.product(*ranges)):
        values = dict(study.fixed)
        for axis, i in zip(study.axes, index, strict=False):
            values[axis.name] = axis.values[i]
        sample = index[-1] if study.draws else None
        if sample is not None:
            for name, x in study.drawn.items():
                values[name] = float(x[sample])
        params = resolve(values, base)
        where = (
            ""
            if not index
            else "task "
            + ",".join(f"{d}={v}" for d, v in zip(study.dims, _coords(study, index), strict=True))
            + ": "
        )
        check_point(params, where)
        compute = study.compute
        if (
            "trials" in compute
            and sample is not None
            and study.trial_samples is not None
            and sample >= study.trial_samples
        ):
            compute = tuple(g for g in compute if g != "trials")
        solver = (str(params["backend"]), str(params["solver"]))
        if solver[1] and solver not in checked_solvers and "design" in compute:
            from ..design import installed_solvers

            names = installed_solvers(solver[0])
            if solver[1] not in names and solver[1].upper() not in names:
                raise _err(
                    f"{where}solver", f"a solver of {solver[0]}: " + ", ".join(names), solver[1]
                )
            checked_solvers.add(solver)
        tasks.append(Task(number, index, params, compute, task_key(params, compute)))
    study.tasks = tasks


def _coords(study: Study, index: tuple[int, ...]) -> list[Any]:
    out: list[Any] = [a.values[i] for a, i in zip(study.axes, index, strict=False)]
    if study.draws:
        out.append(index[-1])
    return out


def load_spec(path: str | os.PathLike[str]) -> Study:
    """Read and check a spec file (see the module notes).

    Raises
    ------
    OptionError
        For a missing file or the first problem in it (``spec.toml: grid.g ...``).
    """
    p = Path(path)
    if not p.is_file():
        raise OptionError("spec", "an existing study spec (TOML)", str(path))
    try:
        text = p.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise OptionError("spec", "a readable text file", f"{path}: {exc}") from None
    return parse_spec(text, p.name)
