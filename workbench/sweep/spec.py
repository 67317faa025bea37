"""The study spec: a TOML file that says what to vary and what to compute.

::

    [study]
    name = "robustness"
    rod = "paper_rod.toml"            # the nominal rod (models/ or a path)
    compute = ["design", "margin"]    # model, design, margin, held_out, trials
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

from ..core.errors import ConfigError, OptionError
from ..core.version import __version__
from ..model.rod import Rod, load_rod
from .outputs import GROUPS, OUTPUTS
from .params import PARAMS, check_point, defaults_for, did_you_mean, resolve
from .values import check_keys, grid_values, spec_value

__all__ = [
    "Axis",
    "Draw",
    "Task",
    "Study",
    "load_spec",
    "parse_spec",
    "check_name",
    "FIGURE_KINDS",
    "FIGURE_FORMATS",
]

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
#: File name endings of a figure's ``file`` (the format matplotlib writes).
FIGURE_FORMATS = ("png", "pdf", "svg")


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

    def label(self, index: tuple[int, ...]) -> str:
        """Where a task sits, in words: ``method=proposed,sample=19``."""
        coords: list[Any] = [a.values[i] for a, i in zip(self.axes, index, strict=False)]
        if self.draws:
            coords.append(index[-1])
        return ",".join(f"{d}={v}" for d, v in zip(self.dims, coords, strict=True))


def _err(where: str, allowed: str, value: object) -> OptionError:
    return OptionError(where, allowed, value)


def _one_of(where: str, what: str, value: object, known: Sequence[str]) -> OptionError:
    """The error for a name that is not one of ``known``, with the closest known one."""
    hint = did_you_mean(value, known) if isinstance(value, str) else ""
    return OptionError(where, f"{what}{hint}: " + ", ".join(known), value)


def check_name(name: object, where: str, what: str) -> str:
    """``name`` if it is a plain file or folder name (one path component), else OptionError.

    A name from a spec becomes a path (the study's default folder, a figure's file); one
    that is absolute, climbs out with ``..`` or holds a separator could write anywhere.
    """
    if not isinstance(name, str) or not name.strip():
        raise _err(where, f"{what}: a non-empty text", name)
    if (
        "/" in name
        or "\\" in name
        or "\0" in name
        or name in (".", "..")
        or len(name.encode()) > 255
    ):
        raise _err(where, f"{what}: a plain name (no folder, no '/' or '..')", name)
    return name


def _draw(name: str, raw: object, where: str, rod: Rod) -> Draw:
    param = PARAMS[name]
    if param.kind != "float":
        raise _err(where, "a real-valued parameter for a random draw", name)
    if not isinstance(raw, Mapping):
        raise _err(where, "a table { dist = ..., ... }", raw)
    dist = raw.get("dist")
    if dist not in _DISTS:
        raise _one_of(f"{where}.dist", "a distribution", dist, list(_DISTS))
    table = raw
    ka, kb = _DISTS[dist]
    for key in table:
        if key not in ("dist", ka, kb):
            raise _err(f"{where}.{key}", f"{ka} and {kb} for dist = {dist}", key)
    if ka not in table or kb not in table:
        raise _err(where, f"{ka} and {kb} for dist = {dist}", dict(table))
    a = float(spec_value(name, table[ka], f"{where}.{ka}", rod))
    if dist == "lognormal":
        b = table[kb]
        if isinstance(b, bool) or not isinstance(b, int | float):
            raise _err(f"{where}.sigma", "a number > 0 (standard deviation of ln)", b)
        b = float(b)
    else:
        b = float(spec_value(name, table[kb], f"{where}.{kb}", rod))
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
    files: dict[str, str] = {}
    for n, fig in enumerate(raw):
        w = f"{where}[{n}]"
        if not isinstance(fig, Mapping) or fig.get("kind") not in FIGURE_KINDS:
            kind = fig.get("kind") if isinstance(fig, Mapping) else fig
            raise _one_of(f"{w}.kind", "a kind of figure", kind, list(FIGURE_KINDS))
        need, opt = FIGURE_KINDS[fig["kind"]]
        check_keys(fig, ("kind", *need, *opt), w)
        for key in need:
            if key not in fig:
                raise _err(f"{w}.{key}", "given", None)
        names = list(fig.get("values", [])) if "values" in fig else []
        if "value" in fig:
            names.append(fig["value"])
        for v in names:
            if v not in study.outputs:
                key = "values" if "values" in fig and v != fig.get("value") else "value"
                raise _one_of(f"{w}.{key}", "an output the study computes", v, study.outputs)
        for key in ("x", "y", "by"):
            if key in fig and fig[key] not in dims:
                raise _one_of(f"{w}.{key}", "a dimension of the study", fig[key], study.dims)
        select = fig.get("select", {})
        if not isinstance(select, Mapping):
            raise _err(f"{w}.select", "a table { dimension = value }", select)
        for key, val in select.items():
            if key not in dims:
                raise _one_of(f"{w}.select.{key}", "a dimension of the study", key, study.dims)
            axis = next((a for a in study.axes if a.name == key), None)
            if axis is not None and val not in axis.values:
                raise _err(f"{w}.select.{key}", "one of the axis's values", val)
        default = f"{n + 1:02d}_{fig['kind']}_{fig.get('value', 'values')}.png"
        file = check_name(fig.get("file", default), f"{w}.file", "a file name in figures/")
        if file.rpartition(".")[2].lower() not in FIGURE_FORMATS:
            raise _err(f"{w}.file", "a name ending in ." + ", .".join(FIGURE_FORMATS), file)
        if file in files:
            raise _err(f"{w}.file", f"a name no other figure has ({files[file]} has it)", file)
        files[file] = w
        out.append({**fig, "file": file})
    return out


def _summaries(raw: object, study: Study, where: str) -> list[dict[str, Any]]:
    if raw is None:
        return []
    if not isinstance(raw, list):
        raise _err(where, "an array of tables [[summary]]", raw)
    out = []
    for n, s in enumerate(raw):
        w = f"{where}[{n}]"
        check_keys(s, _SUMMARY, w)
        if s.get("value") not in study.outputs:
            raise _one_of(
                f"{w}.value", "an output the study computes", s.get("value"), study.outputs
            )
        if OUTPUTS[s["value"]].kind not in ("float", "int", "bool") or OUTPUTS[s["value"]].dim:
            raise _err(f"{w}.value", "a scalar number", s["value"])
        if "by" in s and s["by"] not in study.dims:
            raise _one_of(f"{w}.by", "a dimension of the study", s["by"], study.dims)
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
    ConfigError
        The first problem, named by the file (``source``) and the key: an unknown
        key or parameter (with the closest known one), a value out of range, an
        impossible range or distribution. A problem in the rod file the spec names
        is that file's :class:`~workbench.core.errors.ConfigError`.
    """
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(source, "", "valid TOML", str(exc).splitlines()[0]) from None
    try:
        return _parse(data, text, source)
    except ConfigError:
        raise  # the rod file's own
    except OptionError as exc:
        raise ConfigError(source, exc.option, exc.allowed, exc.value) from None


def _parse(data: Mapping[str, Any], text: str, source: str) -> Study:
    check_keys(data, _TOP, "")
    head = check_keys(data.get("study", {}), _STUDY, "study")
    try:
        rod = load_rod(head.get("rod", "paper_rod.toml"))
    except ConfigError:
        raise
    except OptionError as exc:
        raise _err("study.rod", exc.allowed, exc.value) from None
    compute = head.get("compute", ["model", "design", "margin"])
    if not isinstance(compute, list) or not compute:
        raise _err("study.compute", "a non-empty list of " + ", ".join(GROUPS), compute)
    for c in compute:
        if c not in GROUPS:
            raise _one_of("study.compute", "a list of groups", c, GROUPS)
    groups = set(compute)
    if groups & {"margin", "held_out", "trials"}:
        groups.add("design")
    ordered = tuple(g for g in GROUPS if g in groups)
    name = check_name(
        head.get("name", Path(source).stem), "study.name", "the study's name (its folder)"
    )

    used: dict[str, str] = {}

    def claim(pname: str, table: str) -> None:
        if pname not in PARAMS:
            raise _one_of(f"{table}.{pname}", "a known parameter", pname, list(PARAMS))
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
            spec_value(pname, raw, f"fixed.{pname}", rod), f"fixed.{pname}"
        )
    axes = []
    grid = data.get("grid", {})
    if not isinstance(grid, Mapping):
        raise _err("grid", "a table", grid)
    for pname, raw in grid.items():
        claim(pname, "grid")
        axes.append(Axis(pname, grid_values(pname, raw, f"grid.{pname}", rod)))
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
        where = f"task {study.label(index)}: " if index else ""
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


def load_spec(path: str | os.PathLike[str]) -> Study:
    """Read and check a spec file (see the module notes).

    Raises
    ------
    OptionError
        ``spec``, for a missing file; :class:`~workbench.core.errors.ConfigError` (named by
        the file as given and the key) for an unreadable file or the first problem in it
        (``studies/x.toml: grid.g ...``).
    """
    p = Path(path)
    if not p.is_file():
        raise OptionError("spec", "an existing study spec (a TOML file)", os.fspath(path))
    try:
        text = p.read_bytes().decode("utf-8")
    except OSError as exc:
        raise ConfigError(
            os.fspath(path), "", "a readable file", exc.strerror or str(exc)
        ) from None
    except UnicodeDecodeError as exc:
        raise ConfigError(
            os.fspath(path), "", "a UTF-8 text file (TOML)", f"byte {exc.start} is not UTF-8"
        ) from None
    return parse_spec(text, os.fspath(path))
