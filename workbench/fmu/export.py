"""Export the MIDR(M) rod model as an FMU: model exchange through CasADi, co-simulation on top.

Two routes, one model. Both start from :class:`workbench.model.midr.MidrModel`'s
CasADi functions ``rhs`` and ``output`` wrapped in the FMU's interface: its
variable names and units (see :class:`Interface`; the workbench's own names and
SI units by default, or a vendor's, such as degC absolute temperatures and heat
flows in percent of a full scale).

* ``kind="me"`` (FMI 3.0 only): CasADi's ``DaeBuilder.export_fmu`` /
  ``compile_fmu`` / ``pack_fmu``, with the corrections of
  :mod:`workbench.fmu.casadi_patch`. CasADi 3.8 writes FMI 3.0 model exchange
  only, so ``fmi=2`` with ``kind="me"`` is refused.
* ``kind="cs"`` (FMI 2.0 or 3.0): CasADi's code generator writes the model
  functions in C; a small co-simulation layer (``csrc/``) steps them with the
  exact zero-order-hold discretisation of the affine model, computed in the FMU
  for each communication step size. No Python at run time.

The ``fmu/`` folder of the checkout holds the export recipe (``export.toml``);
built FMUs are build outputs.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import os
import re
import shutil
import subprocess
import tomllib
import uuid
import zipfile
from collections.abc import Mapping
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path

import casadi as ca
import fmpy

from ..core import defaults
from ..core.errors import OptionError, check_int, check_positive
from ..core.units import PERCENT, UNITS, Unit, unit_definitions_xml, xml_escape
from ..core.version import __version__
from ..fmi.archive import METADATA_PATH, owned_folder
from ..fmi.errors import ConfigFileError, ExportError
from ..model.midr import MIDR
from ..model.rod import PARAMETERS, Rod, load_rod
from . import casadi_patch

__all__ = [
    "Interface",
    "ExportConfig",
    "FmuModel",
    "load_export_config",
    "build_model",
    "dae_builder",
    "export_fmu",
    "METADATA_PATH",
    "KINDS",
]

#: Kinds of FMU and the FMI versions each can be exported as.
KINDS: dict[str, tuple[int, ...]] = {"me": (3,), "cs": (2, 3)}

_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)*$")
_IDENT = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
_SI = {"heat_flow": "W", "temperature": "K"}
_SOURCES = Path(__file__).with_name("csrc")


def _check_unit(option: str, unit: str, si_unit: str, allow_percent: bool = False) -> Unit:
    u = UNITS.get(unit)
    want = UNITS[si_unit].dims
    if u is None or (u.dims != want and not (allow_percent and unit == PERCENT)):
        allowed = sorted(n for n, v in UNITS.items() if v.dims == want)
        if allow_percent:
            allowed.append(PERCENT)
        raise OptionError(option, "one of " + ", ".join(allowed), unit)
    return u


def _check_name(option: str, name: object) -> str:
    if not isinstance(name, str) or not _NAME.match(name):
        raise OptionError(option, "a name of letters, digits, _ and . (structured FMI name)", name)
    return name


@dataclass(frozen=True)
class Interface:
    """How an FMU names and scales the workbench's signals and parameters.

    Parameters
    ----------
    model_identifier : str
        C identifier of the FMU; ``{order}`` and ``{segments}`` are filled in.
    heat_flow, midpoint : str
        Name patterns of the heat-flow inputs and midpoint-temperature outputs;
        ``{i}`` is the segment number from 1.
    ambient : str
        Name of the ambient-temperature input.
    heat_flow_unit : str
        Unit of the heat-flow inputs (``W``, ``mW``, ``kW`` or ``%`` of ``full_scale``).
    full_scale : float, optional
        Heat flow at 100 %, W; required with ``heat_flow_unit = "%"``.
    temperature_unit : str
        Unit of all temperatures (``K`` or ``degC``).
    ambient_start : float
        Start value of the ambient temperature in ``temperature_unit``; the rod
        starts at this temperature, in equilibrium. 0 K is the workbench's
        convention (temperatures relative to the initial ambient).
    parameters : tuple of (str, str, str)
        (workbench name, FMU name, FMU unit) for each of the physical
        parameters of :data:`workbench.model.rod.PARAMETERS`; the workbench names in
        SI units by default.
    """

    model_identifier: str = defaults.FMU_MODEL_IDENTIFIER
    heat_flow: str = "Qdot_{i}"
    ambient: str = "theta_a"
    midpoint: str = "theta_mid_{i}"
    heat_flow_unit: str = "W"
    full_scale: float | None = None
    temperature_unit: str = "K"
    ambient_start: float = 0.0
    parameters: tuple[tuple[str, str, str], ...] = tuple(
        (p, p, unit) for p, (_, unit, _) in PARAMETERS.items()
    )

    def __post_init__(self) -> None:
        for opt in ("heat_flow", "midpoint"):
            pattern = getattr(self, opt)
            if not isinstance(pattern, str) or "{i}" not in pattern:
                raise OptionError(f"interface.{opt}", "a name pattern containing {i}", pattern)
            _check_name(f"interface.{opt}", pattern.replace("{i}", "1"))
        _check_name("interface.ambient", self.ambient)
        ident = str(self.model_identifier).replace("{order}", "3").replace("{segments}", "4")
        if not _IDENT.match(ident):
            raise OptionError("interface.model_identifier", "a C identifier", self.model_identifier)
        _check_unit("interface.heat_flow_unit", self.heat_flow_unit, "W", allow_percent=True)
        if self.heat_flow_unit == PERCENT:
            object.__setattr__(
                self, "full_scale", check_positive("interface.full_scale", self.full_scale, "W")
            )
        elif self.full_scale is not None:
            raise OptionError(
                "interface.full_scale", "given only with heat_flow_unit = '%'", self.full_scale
            )
        _check_unit("interface.temperature_unit", self.temperature_unit, "K")
        try:
            start = float(self.ambient_start)
        except (TypeError, ValueError):
            start = math.nan
        if not math.isfinite(start):
            raise OptionError("interface.ambient_start", "a finite number", self.ambient_start)
        object.__setattr__(self, "ambient_start", start)
        params = tuple(tuple(p) for p in self.parameters)
        if sorted(p[0] for p in params) != sorted(PARAMETERS) or any(len(p) != 3 for p in params):
            raise OptionError(
                "interface.parameters",
                "one (name, fmu name, unit) for each of " + ", ".join(PARAMETERS),
                self.parameters,
            )
        for wb, name, unit in params:
            _check_name(f"interface.parameters.{wb}", name)
            _check_unit(f"interface.parameters.{wb}.unit", unit, PARAMETERS[wb][1])
        object.__setattr__(self, "parameters", params)

    def heat_flow_to_si(self, value):
        """Heat flow in W of a value in the FMU's unit (floats or CasADi expressions)."""
        if self.heat_flow_unit == PERCENT:
            return value * (self.full_scale / 100.0)
        return UNITS[self.heat_flow_unit].to_si(value)

    @classmethod
    def from_table(cls, table: Mapping[str, object]) -> Interface:
        """An interface from the ``[interface]`` table of an export recipe."""
        table = dict(table)
        params_table = table.pop("parameters", {})
        known = {f for f in cls.__dataclass_fields__ if f != "parameters"}
        for key in table:
            if key not in known:
                raise OptionError("interface", "keys among " + ", ".join(sorted(known)), key)
        if not isinstance(params_table, Mapping):
            raise OptionError("interface.parameters", "a table", params_table)
        for key in params_table:
            if key not in PARAMETERS:
                raise OptionError(
                    "interface.parameters", "names among " + ", ".join(PARAMETERS), key
                )
        params = []
        for p, (_, unit, _) in PARAMETERS.items():
            entry = params_table.get(p, {})
            if not isinstance(entry, Mapping):
                raise OptionError(f"interface.parameters.{p}", "{ name = ..., unit = ... }", entry)
            params.append((p, entry.get("name", p), entry.get("unit", unit)))
        return cls(**table, parameters=tuple(params))  # type: ignore[arg-type]


@dataclass(frozen=True)
class ExportConfig:
    """What to export: model, kind, FMI version and interface.

    Parameters
    ----------
    order, segments : int
        MIDR order M (>= 1) and number of segments S (>= 1).
    kind : {"me", "cs"}
        Model exchange or co-simulation.
    fmi : {2, 3}
        FMI version; model exchange is FMI 3 only (CasADi 3.8).
    rod : Rod
        Start values of the physical parameters; its segment count is replaced by ``segments``.
    interface : Interface
        Variable names and units.
    sample_time : float
        Step size of the FMU's default experiment, s.
    """

    order: int = defaults.ORDER
    segments: int = defaults.SEGMENTS
    kind: str = defaults.FMU_KIND
    fmi: int = defaults.FMU_FMI_VERSION
    rod: Rod = field(default_factory=Rod.paper)
    interface: Interface = field(default_factory=Interface)
    sample_time: float = defaults.SAMPLE_TIME

    def __post_init__(self) -> None:
        object.__setattr__(self, "order", check_int("order", self.order, 1))
        object.__setattr__(self, "segments", check_int("segments", self.segments, 1))
        if self.kind not in KINDS:
            raise OptionError("kind", "one of " + ", ".join(KINDS), self.kind)
        fmi = self.fmi
        if isinstance(fmi, bool) or fmi not in (2, 3):
            raise OptionError("fmi", "2 or 3", fmi)
        if fmi not in KINDS[self.kind]:
            raise OptionError(
                "fmi",
                "3 with --kind me (CasADi 3.8 exports FMI 3.0 model exchange only; "
                "--kind cs offers FMI 2 and 3)",
                fmi,
            )
        if self.rod.segments != self.segments:
            object.__setattr__(self, "rod", self.rod.with_params(segments=self.segments))
        object.__setattr__(
            self, "sample_time", check_positive("sample_time", self.sample_time, "s")
        )

    @property
    def model_identifier(self) -> str:
        """The C identifier of the FMU."""
        return self.interface.model_identifier.format(order=self.order, segments=self.segments)


_MODEL_KEYS = {
    "order": int,
    "segments": int,
    "kind": str,
    "fmi": int,
    "rod": str,
    "sample_time": float,
}
_INTERFACE_KEYS = {
    "model_identifier": str,
    "heat_flow": str,
    "ambient": str,
    "midpoint": str,
    "heat_flow_unit": str,
    "full_scale": float,
    "temperature_unit": str,
    "ambient_start": float,
}
_WORDS = {int: "an integer", str: "a string", float: "a finite number"}


def _check_type(source: str, key: str, value: object, kind: type) -> None:
    """Refuse a value of the wrong TOML type (a list for a unit, NaN for a number, ...)."""
    if kind is float:
        ok = isinstance(value, int | float) and not isinstance(value, bool)
        ok = ok and math.isfinite(value)  # type: ignore[arg-type]
    elif kind is int:
        ok = isinstance(value, int) and not isinstance(value, bool)
    else:
        ok = isinstance(value, kind)
    if not ok:
        raise ConfigFileError(source, key, _WORDS[kind], value)


def _file_key(option: str) -> str:
    """The key of the recipe an option of :class:`ExportConfig`/:class:`Interface` comes from."""
    if option == "interface":
        return "[interface]"
    if option.startswith("interface.parameters."):
        return "[interface.parameters] " + option.removeprefix("interface.parameters.")
    if option.startswith("interface."):
        return "[interface] " + option.removeprefix("interface.")
    return f"[model] {option}"


def _read_recipe(p: Path, source: str) -> dict[str, object]:
    try:
        with p.open("rb") as fh:
            data = tomllib.load(fh)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigFileError(source, "", "", "", message=f"is not valid TOML ({exc})") from None
    except UnicodeDecodeError as exc:
        raise ConfigFileError(
            source, "", "", "", message=f"is not UTF-8 text (byte {exc.start})"
        ) from None
    except OSError as exc:
        raise ConfigFileError(
            source, "", "", "", message=f"cannot be read ({exc.strerror or exc})"
        ) from None
    for key, value in data.items():
        if key not in ("model", "interface"):
            raise ConfigFileError(source, f"[{key}]", "one of the tables [model], [interface]", key)
        if not isinstance(value, dict):
            raise ConfigFileError(source, key, "a table", value)
    for key, value in data.get("model", {}).items():
        if key not in _MODEL_KEYS:
            raise ConfigFileError(
                source, f"[model] {key}", "a key among " + ", ".join(sorted(_MODEL_KEYS)), key
            )
        _check_type(source, f"[model] {key}", value, _MODEL_KEYS[key])
    itf = data.get("interface", {})
    for key, value in itf.items():
        if key == "parameters":
            if not isinstance(value, dict):
                raise ConfigFileError(source, "[interface.parameters]", "a table", value)
            for name, entry in value.items():
                if name not in PARAMETERS:
                    raise ConfigFileError(
                        source,
                        f"[interface.parameters] {name}",
                        "a parameter among " + ", ".join(PARAMETERS),
                        name,
                    )
                if not isinstance(entry, dict) or set(entry) - {"name", "unit"}:
                    raise ConfigFileError(
                        source,
                        f"[interface.parameters] {name}",
                        "{ name = ..., unit = ... }",
                        entry,
                    )
                for sub, v in entry.items():
                    _check_type(source, f"[interface.parameters] {name}.{sub}", v, str)
            continue
        if key not in _INTERFACE_KEYS:
            raise ConfigFileError(
                source,
                f"[interface] {key}",
                "a key among " + ", ".join(sorted([*_INTERFACE_KEYS, "parameters"])),
                key,
            )
        _check_type(source, f"[interface] {key}", value, _INTERFACE_KEYS[key])
    return data


def load_export_config(
    path: str | os.PathLike[str] | None = None, **overrides: object
) -> ExportConfig:
    """Read an export recipe (TOML) and apply command-line overrides.

    Parameters
    ----------
    path : path-like, optional
        The recipe; :data:`workbench.core.defaults.FMU_CONFIG` of the checkout if
        None and it exists, else the defaults.
    **overrides
        ``order``, ``segments``, ``kind``, ``fmi`` or ``sample_time``; None values are ignored.

    Returns
    -------
    ExportConfig

    Raises
    ------
    ConfigFileError
        For a file that cannot be read or is not UTF-8 TOML, an unknown table or
        key, or a bad value (wrong type, NaN or infinite, out of range): one
        line naming the key and the file.
    OptionError
        For a missing file or a bad override (named as its option).
    """
    data: dict[str, object] = {}
    source = "defaults"
    if path is None:
        default = Path(__file__).resolve().parents[2] / defaults.FMU_CONFIG
        path = default if default.is_file() else None
    if path is not None:
        p = Path(path)
        if not p.is_file():
            raise OptionError("config", "an existing export recipe (TOML)", str(path))
        source = str(path)
        data = _read_recipe(p, source)
    allowed = set(_MODEL_KEYS) - {"rod"}
    for key in overrides:
        if key not in allowed:
            raise OptionError("override", "one of " + ", ".join(sorted(allowed)), key)
    model = dict(data.get("model", {}))  # type: ignore[call-overload]
    table = dict(data.get("interface", {}))  # type: ignore[call-overload]
    rod_file = model.pop("rod", None)
    try:
        rod = load_rod(rod_file) if rod_file is not None else Rod.paper()
    except OptionError as exc:
        if exc.option != "rod":  # a key inside the rod file: named by the rod reader
            raise
        raise ConfigFileError(source, "[model] rod", exc.allowed, exc.value) from None
    try:
        interface = Interface.from_table(table)
        config = ExportConfig(rod=rod, interface=interface, **model)
    except OptionError as exc:
        if source == "defaults":
            raise
        raise ConfigFileError(source, _file_key(exc.option), exc.allowed, exc.value) from None
    given = {k: v for k, v in overrides.items() if v is not None}
    return dataclasses.replace(config, **given) if given else config  # type: ignore[arg-type]


@dataclass(frozen=True)
class FmuModel:
    """The rod model in the FMU's variables: CasADi function and names.

    Attributes
    ----------
    function : casadi.Function
        ``wb_model(x, u, p) -> (xdot, y)``: states in K (SI), inputs and
        parameters and outputs in the FMU's units.
    state_names, input_names, output_names, parameter_names : list of str
        FMU variable names, in the order of ``x``, ``u``, ``y``, ``p``.
    input_units, output_units, parameter_units : list of str
    parameter_start : list of float
        Start values in the FMU's units.
    input_start : list of float
    state_start : float
        Initial value of every state, K.
    """

    function: ca.Function
    state_names: list[str]
    input_names: list[str]
    output_names: list[str]
    parameter_names: list[str]
    input_units: list[str]
    output_units: list[str]
    parameter_units: list[str]
    parameter_start: list[float]
    input_start: list[float]
    state_start: float

    @property
    def units(self) -> set[str]:
        """Every unit the FMU's variables use."""
        return {"K"} | set(self.input_units) | set(self.output_units) | set(self.parameter_units)


def build_model(config: ExportConfig) -> FmuModel:
    """The rod model of ``config`` in the FMU's names and units.

    Conversions to SI happen here, at the FMU's edge; the MIDR model inside is
    :class:`workbench.model.midr.MidrModel` unchanged.
    """
    itf = config.interface
    S = config.segments
    midr = MIDR(config.order).build(S)
    temp = UNITS[itf.temperature_unit]
    heat_names = [itf.heat_flow.format(i=i) for i in range(1, S + 1)]
    out_names = [itf.midpoint.format(i=i) for i in range(1, S + 1)]
    in_names = heat_names + [itf.ambient]
    p_names = [name for _, name, _ in itf.parameters]
    all_names = midr.state_names + in_names + out_names + p_names
    dup = sorted({n for n in all_names if all_names.count(n) > 1})
    if dup:
        raise OptionError("interface", "distinct variable names", ", ".join(dup))
    x = ca.SX.sym("theta", midr.n_states)
    u = ca.vertcat(*[ca.SX.sym(n) for n in in_names])
    p = ca.vertcat(*[ca.SX.sym(n) for n in p_names])
    qdot_si = itf.heat_flow_to_si(u[:S])
    theta_a_si = temp.to_si(u[S])
    order = {wb: k for k, (wb, _, _) in enumerate(itf.parameters)}
    p_si = ca.vertcat(
        *[UNITS[itf.parameters[order[wb]][2]].to_si(p[order[wb]]) for wb in PARAMETERS]
    )
    xdot = midr.rhs(x, qdot_si, theta_a_si, p_si)
    y = temp.from_si(midr.output(x))
    function = ca.Function("wb_model", [x, u, p], [xdot, y], ["x", "u", "p"], ["xdot", "y"])
    rod = config.rod
    p_start = [UNITS[unit].from_si(getattr(rod, wb)) for wb, _, unit in itf.parameters]
    return FmuModel(
        function=function,
        state_names=midr.state_names,
        input_names=in_names,
        output_names=out_names,
        parameter_names=p_names,
        input_units=[itf.heat_flow_unit] * S + [itf.temperature_unit],
        output_units=[itf.temperature_unit] * S,
        parameter_units=[unit for _, _, unit in itf.parameters],
        parameter_start=p_start,
        input_start=[0.0] * S + [itf.ambient_start],
        state_start=float(temp.to_si(itf.ambient_start)),
    )


def export_fmu(config: ExportConfig, out: str | os.PathLike[str]) -> Path:
    """Build the FMU of ``config`` and write it to ``out``.

    Parameters
    ----------
    config : ExportConfig
    out : path-like
        The ``.fmu`` file to write; its folder is created.

    Returns
    -------
    Path
        ``out``.

    Raises
    ------
    ExportError
        If no C compiler is found, compilation fails, or CasADi's output has
        changed in a way :mod:`workbench.fmu.casadi_patch` does not know.
    """
    out = Path(out).resolve()
    if out.is_dir():
        raise OptionError("out", "the path of an .fmu file, not a folder", str(out))
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OptionError("out", "a file in a folder that can be made", f"{out} ({exc})") from None
    model = build_model(config)
    # the build folder goes on every way out (an error, Ctrl-C, SIGTERM through the
    # command line's handler); only a SIGKILL can leave it behind in the temporary folder
    work = Path(owned_folder("build"))
    try:
        try:
            if config.kind == "me":
                files = _build_me(config, model, work)
            else:
                files = _build_cs(config, model, work)
            files = {local: arc.removeprefix("./") for local, arc in files.items()}
            meta = work / "workbench.json"
            meta.write_text(json.dumps(_metadata(config, files), indent=2))
            files[str(meta)] = METADATA_PATH
            tmp_out = work / "out.fmu"
            with zipfile.ZipFile(tmp_out, "w", zipfile.ZIP_DEFLATED) as zf:
                for local, arc in sorted(files.items(), key=lambda kv: kv[1]):
                    zf.write(local, arc)
        except OSError as exc:
            raise ExportError(
                f"building the FMU in {work} failed: {exc.strerror or exc} "
                "(free space there or set TMPDIR to another folder)"
            ) from None
        # copied next to its place and renamed: ``out`` is the whole FMU or untouched
        partial = out.with_name(f".{out.name}.{os.getpid()}.partial")
        try:
            shutil.copyfile(tmp_out, partial)
            os.replace(partial, out)
        except OSError as exc:
            partial.unlink(missing_ok=True)
            raise ExportError(f"writing {out} failed: {exc.strerror or exc}") from None
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return out


def _sha256(path: str) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def _metadata(config: ExportConfig, files: Mapping[str, str]) -> dict[str, object]:
    """What ``resources/workbench.json`` records: how the FMU was made, and its binaries.

    ``binaries`` maps every binary's path in the archive to its SHA-256: the
    mark by which :class:`~workbench.fmi.plant.FmuPlant` recognises the
    workbench's own, unchanged FMUs (run in process; any other FMU runs in a
    child process).
    """
    itf = config.interface
    return {
        "generator": f"workbench {__version__}",
        "binaries": {
            arc: _sha256(local) for local, arc in files.items() if arc.startswith("binaries/")
        },
        "casadi": ca.__version__,  # type: ignore[attr-defined]
        "order": config.order,
        "segments": config.segments,
        "kind": config.kind,
        "fmi": config.fmi,
        "sample_time": config.sample_time,
        "rod": config.rod.name,
        "interface": {
            "heat_flow": itf.heat_flow,
            "ambient": itf.ambient,
            "midpoint": itf.midpoint,
            "heat_flow_unit": itf.heat_flow_unit,
            "full_scale": itf.full_scale,
            "temperature_unit": itf.temperature_unit,
            "ambient_start": itf.ambient_start,
            "parameters": [list(p) for p in itf.parameters],
        },
    }


def _fmi_headers() -> str:
    return str(Path(fmpy.__file__).parent / "c-code")


def _description(config: ExportConfig) -> str:
    return (
        f"MIDR(M={config.order}) model of a heated rod with {config.segments} segments "
        f"({config.rod.name}), exported by workbench {__version__}"
    )


# -- model exchange: CasADi's own export -------------------------------------------------


def dae_builder(config: ExportConfig, model: FmuModel | None = None) -> ca.DaeBuilder:
    """The CasADi ``DaeBuilder`` of the model-exchange FMU (before export).

    States ``theta_<segment>_<m>`` (K, ``initial="exact"``), the FMU's inputs,
    tunable parameters and outputs, with their units.
    """
    model = model or build_model(config)
    dae = ca.DaeBuilder(config.model_identifier)
    xs = [
        dae.add(
            n, "local", "continuous", {"initial": "exact", "start": model.state_start, "unit": "K"}
        )
        for n in model.state_names
    ]
    us = [
        dae.add(n, "input", "continuous", {"start": s, "unit": unit})
        for n, s, unit in zip(model.input_names, model.input_start, model.input_units, strict=True)
    ]
    ps = [
        dae.add(n, "parameter", "tunable", {"start": float(s), "unit": unit})
        for n, s, unit in zip(
            model.parameter_names, model.parameter_start, model.parameter_units, strict=True
        )
    ]
    xdot, y = model.function(ca.vertcat(*xs), ca.vertcat(*us), ca.vertcat(*ps))
    for i, xi in enumerate(xs):
        dae.eq(dae.der(xi), xdot[i])
    for i, (name, unit) in enumerate(zip(model.output_names, model.output_units, strict=True)):
        dae.eq(dae.add(name, "output", "continuous", {"unit": unit}), y[i])
    return dae


def _build_me(config: ExportConfig, model: FmuModel, work: Path) -> dict[str, str]:
    ident = config.model_identifier
    dae = dae_builder(config, model)
    n_equations = len(model.state_names) + len(model.output_names)
    cwd = os.getcwd()
    os.chdir(work)  # CasADi writes and compiles in the current directory
    try:
        files = dae.export_fmu({"no_warning": True})
        casadi_patch.patch_export(files, work, ident, n_equations)
        try:
            files = dae.compile_fmu(files, {"include_dirs": [_fmi_headers()]})
        except RuntimeError as exc:
            raise ExportError(f"compiling the model-exchange FMU failed: {exc}") from None
    finally:
        os.chdir(cwd)
    return {str(work / local): arc for local, arc in files.items()}


# -- co-simulation: CasADi-generated C behind the workbench's FMI layer -------------------


def _build_cs(config: ExportConfig, model: FmuModel, work: Path) -> dict[str, str]:
    ident = config.model_identifier
    f = model.function
    x, u, p = (f.sx_in(i) for i in range(3))
    xdot, _ = f(x, u, p)
    if not ca.is_linear(xdot, ca.vertcat(x, u)):
        raise ExportError("the co-simulation layer needs a model affine in states and inputs")
    xu = ca.vertcat(x, u)
    A, B, c = (
        ca.densify(ca.substitute(e, xu, ca.DM.zeros(xu.shape)))
        for e in (ca.jacobian(xdot, x), ca.jacobian(xdot, u), xdot)
    )
    affine = ca.Function("wb_affine", [p], [A, B, c], ["p"], ["A", "B", "c"])
    cg = ca.CodeGenerator("wb_model.c", {"with_header": True})
    cg.add(f)
    cg.add(affine)
    cg.generate(str(work) + os.sep)
    token = "{" + str(uuid.uuid4()) + "}"
    (work / "wb_config.h").write_text(_config_header(model, token, (f, affine)))
    layer = f"cs_fmi{config.fmi}.c"
    for name in ("cs_core.h", layer):
        shutil.copy(_SOURCES / name, work / name)
    lib = work / (ident + fmpy.sharedLibraryExtension)
    _compile(work, [layer, "wb_model.c"], lib)
    md = work / "modelDescription.xml"
    md.write_text(_cs_model_description(config, model, token))
    platform = fmpy.platform if config.fmi == 2 else fmpy.platform_tuple
    sources = ["wb_model.c", "wb_model.h", "wb_config.h", "cs_core.h", layer]
    files = {str(md): "modelDescription.xml", str(lib): f"binaries/{platform}/{lib.name}"}
    files.update({str(work / s): f"sources/{s}" for s in sources})
    if config.fmi == 3:
        bd = work / "buildDescription.xml"
        bd.write_text(_build_description(ident, [layer, "wb_model.c"]))
        files[str(bd)] = "sources/buildDescription.xml"
    return files


def _c_array(values: list[float]) -> str:
    return "{" + ", ".join(repr(float(v)) for v in values) + "}"


def _config_header(model: FmuModel, token: str, functions: tuple[ca.Function, ...]) -> str:
    sizes = {
        "ARG": max(fn.sz_arg() for fn in functions),
        "RES": max(fn.sz_res() for fn in functions),
        "IW": max(fn.sz_iw() for fn in functions),
        "W": max(fn.sz_w() for fn in functions),
    }
    lines = [
        "/* wb_config.h: sizes and start values of this FMU (written by workbench.fmu.export). */",
        "#ifndef WB_CONFIG_H",
        "#define WB_CONFIG_H",
        f'#define WB_INSTANTIATION_TOKEN "{token}"',
        f"#define WB_NX {len(model.state_names)}",
        f"#define WB_NU {len(model.input_names)}",
        f"#define WB_NY {len(model.output_names)}",
        f"#define WB_NP {len(model.parameter_names)}",
        *(f"#define WB_SZ_{k} {v}" for k, v in sizes.items()),
        f"#define WB_X_START {model.state_start!r}",
        f"static const double wb_u_start[WB_NU] = {_c_array(model.input_start)};",
        f"static const double wb_p_start[WB_NP] = {_c_array(model.parameter_start)};",
        "#endif",
        "",
    ]
    return "\n".join(lines)


def _compile(work: Path, sources: list[str], lib: Path) -> None:
    cc = os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc")
    if not cc:
        raise ExportError("no C compiler found (set CC or install gcc) to build the FMU")
    cmd = [cc, "-shared", "-fPIC", "-O2", "-std=c99", "-I", _fmi_headers(), "-I", str(work)]
    cmd += [str(work / s) for s in sources] + ["-o", str(lib), "-lm"]
    proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if proc.returncode != 0:
        first = (proc.stderr.strip().splitlines() or ["(no output)"])[0]
        raise ExportError(f"compiling the co-simulation FMU failed: {first}")


def _variables(model: FmuModel) -> list[tuple[str, str, str, float | None, str]]:
    """(name, causality, unit, start, description) in value-reference order from 1."""
    S = len(model.output_names)
    rows: list[tuple[str, str, str, float | None, str]] = []
    for i, (n, unit, s) in enumerate(
        zip(model.input_names, model.input_units, model.input_start, strict=True)
    ):
        desc = f"heat flow of Peltier element {i + 1}" if i < S else "ambient temperature"
        rows.append((n, "input", unit, s, desc))
    for i, (n, unit) in enumerate(zip(model.output_names, model.output_units, strict=True)):
        rows.append((n, "output", unit, None, f"temperature at the midpoint of segment {i + 1}"))
    for n, unit, s in zip(
        model.parameter_names, model.parameter_units, model.parameter_start, strict=True
    ):
        rows.append((n, "parameter", unit, s, "physical parameter of the rod"))
    return rows


def _header_attrs(config: ExportConfig) -> str:
    now = datetime.now(UTC).strftime("%Y-%m-%dT%H:%M:%SZ")
    return (
        f'modelName="{config.model_identifier}" description="{xml_escape(_description(config))}" '
        f'generationTool="workbench {__version__} (CasADi {ca.__version__})" '  # type: ignore[attr-defined]
        f'generationDateAndTime="{now}" variableNamingConvention="structured"'
    )


def _cs_model_description(config: ExportConfig, model: FmuModel, token: str) -> str:
    rows = _variables(model)
    ident = config.model_identifier
    units = unit_definitions_xml(model.units)
    experiment = f'    <DefaultExperiment startTime="0" stepSize="{config.sample_time!r}"/>'
    outputs = [vr for vr, row in enumerate(rows, start=1) if row[1] == "output"]
    lines = ['<?xml version="1.0" encoding="UTF-8"?>']
    if config.fmi == 2:
        lines += [
            f'<fmiModelDescription fmiVersion="2.0" {_header_attrs(config)} guid="{token}" '
            'numberOfEventIndicators="0">',
            f'    <CoSimulation modelIdentifier="{ident}" '
            'canHandleVariableCommunicationStepSize="true" '
            'canNotUseMemoryManagementFunctions="true"/>',
            units,
            experiment,
            "    <ModelVariables>",
        ]
        for vr, (name, causality, unit, start, desc) in enumerate(rows, start=1):
            var = "fixed" if causality == "parameter" else "continuous"
            init = (
                ' initial="exact"'
                if causality == "parameter"
                else (' initial="calculated"' if causality == "output" else "")
            )
            real = (
                f'<Real unit="{xml_escape(unit)}"'
                + (f' start="{start!r}"' if start is not None else "")
                + "/>"
            )
            lines.append(
                f'        <ScalarVariable name="{name}" valueReference="{vr}" '
                f'description="{xml_escape(desc)}" causality="{causality}" '
                f'variability="{var}"{init}>{real}</ScalarVariable>'
            )
        lines += ["    </ModelVariables>", "    <ModelStructure>", "        <Outputs>"]
        lines += [f'            <Unknown index="{vr}" dependencies=""/>' for vr in outputs]
        lines += ["        </Outputs>", "        <InitialUnknowns>"]
        lines += [f'            <Unknown index="{vr}"/>' for vr in outputs]
        lines += [
            "        </InitialUnknowns>",
            "    </ModelStructure>",
            "</fmiModelDescription>",
            "",
        ]
        return "\n".join(lines)
    lines += [
        f'<fmiModelDescription fmiVersion="3.0" {_header_attrs(config)} '
        f'instantiationToken="{token}">',
        f'    <CoSimulation modelIdentifier="{ident}" '
        'canHandleVariableCommunicationStepSize="true" '
        'hasEventMode="false" providesIntermediateUpdate="false"/>',
        units,
        experiment,
        "    <ModelVariables>",
        '        <Float64 name="time" valueReference="0" causality="independent" '
        'variability="continuous" description="simulation time"/>',
    ]
    for vr, (name, causality, unit, start, desc) in enumerate(rows, start=1):
        extra = ' variability="fixed"' if causality == "parameter" else ""
        extra += f' start="{start!r}"' if start is not None else ""
        lines.append(
            f'        <Float64 name="{name}" valueReference="{vr}" '
            f'description="{xml_escape(desc)}" causality="{causality}"{extra} '
            f'unit="{xml_escape(unit)}"/>'
        )
    lines += ["    </ModelVariables>", "    <ModelStructure>"]
    lines += [f'        <Output valueReference="{vr}" dependencies=""/>' for vr in outputs]
    lines += [f'        <InitialUnknown valueReference="{vr}"/>' for vr in outputs]
    lines += ["    </ModelStructure>", "</fmiModelDescription>", ""]
    return "\n".join(lines)


def _build_description(ident: str, sources: list[str]) -> str:
    files = "\n".join(f'            <SourceFile name="{s}"/>' for s in sources)
    return (
        '<?xml version="1.0" encoding="UTF-8"?>\n<fmiBuildDescription fmiVersion="3.0">\n'
        f'    <BuildConfiguration modelIdentifier="{ident}">\n'
        '        <SourceFileSet language="C99">\n'
        f"{files}\n        </SourceFileSet>\n    </BuildConfiguration>\n</fmiBuildDescription>\n"
    )
