"""A plant backed by an FMU, driven through fmpy sample by sample.

:class:`FmuPlant` implements :class:`workbench.plants.protocol.Plant` for any
FMI 2.0 or 3.0 FMU, ours or a vendor's (through a map, see
:mod:`workbench.fmu.mapping`):

* a co-simulation FMU is stepped with ``doStep`` over each sample, inputs held;
* a model-exchange FMU is integrated over each sample with the inputs held,
  by an explicit Runge-Kutta method of order 8 (DOP853, tolerances
  :data:`workbench.defaults.FMU_ME_RTOL` and ``FMU_ME_ATOL``), which matches
  the exact zero-order-hold solution of the rod within 1e-6 K over an hour.

fmpy instantiates and initializes the FMU; the per-sample calls (set inputs,
step, get outputs) go straight to the FMU's C functions through ctypes with
preallocated arrays, because fmpy's wrappers cost tens of microseconds per call.

Faults are one line naming the FMU and the variable: a bad file or map raises
:class:`~workbench.fmu.errors.FmuError` (a ``ValueError``) when the plant is
made; a failing call or a non-finite value during a trial raises
:class:`~workbench.fmu.errors.FmuRuntimeError` (a ``RuntimeError``), so the
trial runner can keep the trials completed before it.
"""

from __future__ import annotations

import ctypes
import itertools
import os
import shutil
import weakref
from collections.abc import Mapping
from typing import Any

import numpy as np
from fmpy import extract, fmi2
from fmpy.fmi2 import FMU2Model, FMU2Slave
from fmpy.fmi3 import FMU3Model, FMU3Slave
from scipy.integrate import solve_ivp

from .. import defaults
from ..errors import check_positive
from ..fmu.archive import FmuArchive, open_fmu
from ..fmu.errors import FmuError, FmuRuntimeError
from ..fmu.mapping import BoundMap, FmuMap, load_map
from .protocol import PlantInfo, heat_flow_inputs, midpoint_outputs

__all__ = ["FmuPlant"]

_P = ctypes.c_void_p
_STATUS = ("OK", "Warning", "Discard", "Error", "Fatal", "Pending")


def _raw(fmu: Any, name: str, *argtypes: Any) -> Any:
    """A fresh ctypes handle on the FMU's C function ``name`` (not fmpy's wrapper)."""
    f = fmu.dll[name]
    f.argtypes = list(argtypes)
    f.restype = ctypes.c_int
    return f


#: FMI 2 drivers by instance name, for :func:`_fmi2_log`.
_FMI2_SINKS: weakref.WeakValueDictionary[str, _Driver] = weakref.WeakValueDictionary()
_INSTANCES = itertools.count(1)


def _fmi2_log(env: object, name: bytes, status: int, category: bytes, message: bytes) -> None:
    """The one FMI 2 logger: hands a message to the driver of the instance that sent it.

    fmpy's proxy that formats FMI 2 messages (``fmpy.logging.addLoggerProxy``) keeps a
    single Python logger for every instance, the last one given to it; a logger per
    plant would steal the messages of the others and, once its plant is gone, leave the
    proxy calling freed memory. So every plant gives the proxy this same function, alive
    as long as the module, and is found again by its unique instance name.
    """
    driver = _FMI2_SINKS.get((name or b"").decode("utf-8", "replace"))
    if driver is not None:
        driver._log(status, message)
    else:  # an instance that is not a plant's (fmpy's own callbacks also land here)
        fmi2.printLogMessage(env, name, status, category, message)


_FMI2_LOGGER = fmi2.fmi2CallbackLoggerTYPE(_fmi2_log)


class _Driver:
    """Runs one FMU instance: start, step with inputs held, outputs. One per FMI flavour."""

    v3: bool
    _get: Any

    def __init__(self, archive: FmuArchive, kind: str, unzip_dir: str, bound: BoundMap) -> None:
        md = archive.model_description
        self.name = archive.name
        cls = {
            ("2", "cs"): FMU2Slave,
            ("2", "me"): FMU2Model,
            ("3", "cs"): FMU3Slave,
            ("3", "me"): FMU3Model,
        }[(archive.fmi_version[0], kind)]
        self.fmu = cls(
            guid=md.guid,
            unzipDirectory=unzip_dir,
            modelIdentifier=archive.model_identifier(kind),
            instanceName=f"workbench-{next(_INSTANCES)}",
        )
        self.bound = bound
        self.t = 0.0
        self.instantiated = False
        self.messages: list[str] = []
        self._callbacks = self._make_callbacks(archive.fmi_version[0])
        self.u = np.zeros(len(bound.in_vrs))
        self.y = np.zeros(len(bound.out_vrs))
        self._in_vrs = np.ascontiguousarray(bound.in_vrs)
        self._out_vrs = np.ascontiguousarray(bound.out_vrs)
        self._pu = self.u.ctypes.data
        self._py = self.y.ctypes.data
        self._pin = self._in_vrs.ctypes.data
        self._pout = self._out_vrs.ctypes.data
        self._nu = len(self.u)
        self._ny = len(self.y)

    def _log(self, status: int, message: bytes) -> None:
        if status >= 1:  # warnings and worse, for the error messages
            self.messages = [*self.messages[-4:], message.decode("utf-8", "replace").strip()]

    def _make_callbacks(self, version: str) -> Any:
        """Log callbacks that keep the FMU's messages instead of printing them."""
        if version == "3":
            return lambda env, status, category, message: self._log(status, message)
        _FMI2_SINKS[self.fmu.instanceName] = self
        cb = fmi2.fmi2CallbackFunctions()
        cb.logger = _FMI2_LOGGER
        cb.allocateMemory = fmi2.fmi2CallbackAllocateMemoryTYPE(fmi2.calloc)
        cb.freeMemory = fmi2.fmi2CallbackFreeMemoryTYPE(fmi2.free)
        try:
            from fmpy.logging import addLoggerProxy

            addLoggerProxy(ctypes.byref(cb))  # formats the FMU's printf-style messages
        except Exception:  # noqa: BLE001 - without the proxy, messages stay unformatted
            pass
        return cb

    def instantiate(self) -> None:
        """Instantiate the FMU with the message-keeping callbacks."""
        if isinstance(self.fmu, FMU2Model | FMU2Slave):
            self.fmu.instantiate(callbacks=self._callbacks)
        else:
            self.fmu.instantiate(logMessage=self._callbacks)
        self.instantiated = True

    def fail(self, call: str, status: int) -> FmuRuntimeError:
        word = _STATUS[status] if 0 <= status < len(_STATUS) else str(status)
        said = f" (FMU: {self.messages[-1]})" if self.messages else ""
        return FmuRuntimeError(
            self.name, f"{call} returned {word} at t = {self.t:g} s{said}", time=self.t
        )

    def set_starts(self, values: list[tuple[int, float]]) -> None:
        if values:
            setter = self.fmu.setFloat64 if self.v3 else self.fmu.setReal
            setter([vr for vr, _ in values], [v for _, v in values])

    def initialize(self, starts: list[tuple[int, float]]) -> None:
        """(Re)instantiate, set the start values and run the initialization mode."""
        fmu = self.fmu
        if self.instantiated:
            fmu.reset()
        else:
            self.instantiate()
        self.c = fmu.component
        self.t = 0.0
        if self.v3:
            self.set_starts(starts)
            fmu.enterInitializationMode(startTime=0.0)
        else:
            fmu.setupExperiment(startTime=0.0)
            self.set_starts(starts)
            fmu.enterInitializationMode()
        fmu.exitInitializationMode()

    def _io(self, fn: Any, ptr_vr: int, n: int, ptr_val: int, what: str) -> None:
        st = fn(self.c, ptr_vr, n, ptr_val, n) if self.v3 else fn(self.c, ptr_vr, n, ptr_val)
        if st > 1:
            raise self.fail(what, st)

    def outputs(self) -> np.ndarray:
        """Read the mapped outputs into ``self.y`` (FMU units)."""
        self._io(self._get, self._pout, self._ny, self._py, "get outputs")
        return self.y

    def free(self) -> None:
        if self.instantiated:
            try:
                self.fmu.terminate()
            except Exception:  # noqa: BLE001 - an FMU in error may refuse; free it anyway
                pass
            self.fmu.freeInstance()
            self.instantiated = False
        self.fmu.freeLibrary()

    # per flavour: start, step


class _Cs2(_Driver):
    v3 = False

    def __init__(self, *args: Any) -> None:
        super().__init__(*args)
        self._set = _raw(self.fmu, "fmi2SetReal", _P, _P, ctypes.c_size_t, _P)
        self._get = _raw(self.fmu, "fmi2GetReal", _P, _P, ctypes.c_size_t, _P)
        self._do = _raw(self.fmu, "fmi2DoStep", _P, ctypes.c_double, ctypes.c_double, ctypes.c_int)

    def start(self, starts: list[tuple[int, float]]) -> np.ndarray:
        self.initialize(starts)
        return self.outputs()

    def step(self, h: float) -> np.ndarray:
        c = self.c
        st = self._set(c, self._pin, self._nu, self._pu)
        if st > 1:
            raise self.fail("fmi2SetReal", st)
        st = self._do(c, self.t, h, 1)
        if st > 1:
            raise self.fail("fmi2DoStep", st)
        self.t += h
        st = self._get(c, self._pout, self._ny, self._py)
        if st > 1:
            raise self.fail("fmi2GetReal", st)
        return self.y


class _Cs3(_Driver):
    v3 = True

    def __init__(self, *args: Any) -> None:
        super().__init__(*args)
        size = ctypes.c_size_t
        self._set = _raw(self.fmu, "fmi3SetFloat64", _P, _P, size, _P, size)
        self._get = _raw(self.fmu, "fmi3GetFloat64", _P, _P, size, _P, size)
        self._do = _raw(
            self.fmu, "fmi3DoStep", _P, ctypes.c_double, ctypes.c_double, ctypes.c_bool,
            _P, _P, _P, _P,
        )  # fmt: skip
        self._flags = (ctypes.c_bool * 3)()
        self._last = ctypes.c_double()
        base = ctypes.addressof(self._flags)
        self._pflags = (base, base + 1, base + 2, ctypes.addressof(self._last))

    def start(self, starts: list[tuple[int, float]]) -> np.ndarray:
        self.initialize(starts)
        return self.outputs()

    def step(self, h: float) -> np.ndarray:
        c = self.c
        st = self._set(c, self._pin, self._nu, self._pu, self._nu)
        if st > 1:
            raise self.fail("fmi3SetFloat64", st)
        e, term, early, last = self._pflags
        st = self._do(c, self.t, h, True, e, term, early, last)
        if st > 1:
            raise self.fail("fmi3DoStep", st)
        if self._flags[1] or self._flags[2]:
            raise FmuRuntimeError(
                self.name, f"fmi3DoStep stopped early at t = {self.t:g} s", time=self.t
            )
        self.t += h
        st = self._get(c, self._pout, self._ny, self._py, self._ny)
        if st > 1:
            raise self.fail("fmi3GetFloat64", st)
        return self.y


class _Me(_Driver):
    """Model exchange: the FMU gives derivatives, DOP853 integrates over each sample."""

    def __init__(self, archive: FmuArchive, *args: Any, rtol: float, atol: float) -> None:
        super().__init__(archive, *args)
        md = archive.model_description
        if md.numberOfEventIndicators:
            raise FmuError(
                archive.name,
                f"has {md.numberOfEventIndicators} event indicators; state events are not "
                "supported for model exchange here (use its co-simulation interface)",
            )
        self.nx = len(md.derivatives)
        self.x = np.zeros(self.nx)
        self.dx = np.zeros(self.nx)
        self.rtol, self.atol = rtol, atol
        size = ctypes.c_size_t
        v = "fmi3" if self.v3 else "fmi2"
        real = "Float64" if self.v3 else "Real"
        io = (_P, _P, size, _P, size) if self.v3 else (_P, _P, size, _P)
        self._set = _raw(self.fmu, f"{v}Set{real}", *io)
        self._get = _raw(self.fmu, f"{v}Get{real}", *io)
        self._time = _raw(self.fmu, f"{v}SetTime", _P, ctypes.c_double)
        self._setx = _raw(self.fmu, f"{v}SetContinuousStates", _P, _P, size)
        self._getx = _raw(self.fmu, f"{v}GetContinuousStates", _P, _P, size)
        deriv = "GetContinuousStateDerivatives" if self.v3 else "GetDerivatives"
        self._getdx = _raw(self.fmu, f"{v}{deriv}", _P, _P, size)
        # fmi3Boolean is a C bool, fmi2Boolean an int
        flag = ctypes.c_bool if self.v3 else ctypes.c_int
        self._done = _raw(self.fmu, f"{v}CompletedIntegratorStep", _P, flag, _P, _P)
        self._flags = (flag * 2)()
        self._pflags = (
            ctypes.addressof(self._flags),
            ctypes.addressof(self._flags) + ctypes.sizeof(flag),
        )
        self._px = self.x.ctypes.data
        self._pdx = self.dx.ctypes.data

    def _event_iteration(self) -> None:
        update = self.fmu.updateDiscreteStates if self.v3 else self.fmu.newDiscreteStates
        while True:
            need, term, _, _, next_defined, _ = update()
            if term:
                raise FmuRuntimeError(self.name, "the FMU asked to terminate", time=self.t)
            if not need:
                break
        if next_defined:
            raise FmuError(self.name, "has time events; they are not supported for model exchange")

    def start(self, starts: list[tuple[int, float]]) -> np.ndarray:
        self.initialize(starts)
        self._event_iteration()
        self.fmu.enterContinuousTimeMode()
        st = self._getx(self.c, self._px, self.nx)
        if st > 1:
            raise self.fail("get continuous states", st)
        return self.outputs()

    def _put(self, t: float, x: np.ndarray) -> None:
        self.x[:] = x
        if self._time(self.c, t) > 1 or self._setx(self.c, self._px, self.nx) > 1:
            raise self.fail("set time and states", 3)

    def _rhs(self, t: float, x: np.ndarray) -> np.ndarray:
        self._put(t, x)
        st = self._getdx(self.c, self._pdx, self.nx)
        if st > 1:
            raise self.fail("get derivatives", st)
        return self.dx.copy()

    def step(self, h: float) -> np.ndarray:
        self._io(self._set, self._pin, self._nu, self._pu, "set inputs")
        sol = solve_ivp(
            self._rhs, (self.t, self.t + h), self.x.copy(), method="DOP853",
            rtol=self.rtol, atol=self.atol,
        )  # fmt: skip
        if not sol.success:
            raise FmuRuntimeError(
                self.name, f"integration failed at t = {self.t:g} s: {sol.message}", time=self.t
            )
        self.t += h
        self._put(self.t, sol.y[:, -1])
        self._flags[0] = self._flags[1] = 0
        st = self._done(self.c, True, *self._pflags)
        if st > 1:
            raise self.fail("completed integrator step", st)
        if self._flags[1]:
            raise FmuRuntimeError(self.name, "the FMU asked to terminate", time=self.t)
        if self._flags[0]:
            raise FmuRuntimeError(
                self.name, f"the FMU asked for an event at t = {self.t:g} s (not supported)",
                time=self.t,
            )  # fmt: skip
        return self.outputs()


class _Me2(_Me):
    v3 = False


class _Me3(_Me):
    v3 = True


class FmuPlant:
    """A plant whose dynamics are an FMU.

    Parameters
    ----------
    path : path-like
        The ``.fmu`` file.
    map_path : path-like, optional
        A map file (TOML, :mod:`workbench.fmu.mapping`); without one the FMU
        must carry the workbench's names and SI units.
    sample_time : float
        T_s, s.
    fmu_map : FmuMap, optional
        A map given as an object instead of a file.
    parameters : mapping, optional
        Physical parameters to set, name -> SI value (names of
        :data:`workbench.rod.PARAMETERS`, each mapped to an FMU parameter);
        they override the map's start values.
    kind : {"auto", "cs", "me"}
        Interface to use; ``auto`` prefers co-simulation.

    Raises
    ------
    FmuError
        For a missing or corrupt file, no binary for this platform, or a map
        that does not fit the FMU (unknown variable, wrong unit).

    Examples
    --------
    >>> plant = FmuPlant("build/rod.fmu")  # doctest: +SKIP
    >>> y0 = plant.reset()  # doctest: +SKIP
    >>> y1 = plant.step(np.array([5.0, 0, 0, 0, 0]))  # doctest: +SKIP
    >>> plant.stop()  # doctest: +SKIP
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        map_path: str | os.PathLike[str] | None = None,
        sample_time: float = defaults.SAMPLE_TIME,
        *,
        fmu_map: FmuMap | None = None,
        parameters: Mapping[str, float] | None = None,
        kind: str = "auto",
    ) -> None:
        self._sample_time = check_positive("sample_time", sample_time, "s")
        archive = open_fmu(path)
        self._archive = archive
        self._kind = archive.choose_kind(kind)
        md = archive.model_description
        if fmu_map is None:
            fmu_map = (
                load_map(map_path)
                if map_path is not None
                else FmuMap.for_fmu(md, archive.name, archive.metadata)
            )
        self._map = fmu_map
        self._bound = fmu_map.bind(md, archive.name)
        starts = [(vr, v) for vr, _, v in self._bound.start_values]
        for name, value in (parameters or {}).items():
            entry = fmu_map.parameter(name)
            if entry is None:
                raise FmuError(
                    archive.name, f"parameter {name!r} is not mapped to a variable", name
                )
            vr = next(v.valueReference for v in md.modelVariables if v.name == entry.variable)
            starts = [(r, v) for r, v in starts if r != vr] + [(vr, entry.from_si(float(value)))]
            self._bound.parameters[name] = float(value)
        self._starts = starts
        self._unzip: str | None = extract(str(archive.path))
        # the extracted files go even if stop() is never called
        self._finalizer = weakref.finalize(self, shutil.rmtree, self._unzip, True)
        version = archive.fmi_version[0]
        cls = {("2", "cs"): _Cs2, ("3", "cs"): _Cs3, ("2", "me"): _Me2, ("3", "me"): _Me3}[
            (version, self._kind)
        ]
        cwd = os.getcwd()
        try:
            if self._kind == "me":
                self._driver: _Driver | None = cls(
                    archive, self._kind, self._unzip, self._bound,
                    rtol=defaults.FMU_ME_RTOL, atol=defaults.FMU_ME_ATOL,
                )  # fmt: skip
            else:
                self._driver = cls(archive, self._kind, self._unzip, self._bound)
        except FmuError:
            self._cleanup()
            raise
        except Exception as exc:  # fmpy raises a bare Exception for a library it cannot load
            # fmpy changes into the binaries folder to load the library and does not change
            # back when that fails
            os.chdir(cwd)
            self._cleanup()
            raise FmuError(archive.name, f"its binary cannot be loaded: {exc}") from None
        self._started = False
        self._k = 0

    # -- what it is --------------------------------------------------------------------
    @property
    def kind(self) -> str:
        """``"cs"`` or ``"me"``: the interface in use."""
        return self._kind

    @property
    def fmi_version(self) -> str:
        """``"2.0"`` or ``"3.0"``."""
        return self._archive.fmi_version

    @property
    def bound_map(self) -> BoundMap:
        """The map as checked against this FMU (conversions, reference temperature)."""
        return self._bound

    @property
    def parameters(self) -> dict[str, float]:
        """The physical parameters the FMU runs with (mapped ones), SI."""
        return dict(self._bound.parameters)

    def describe(self) -> PlantInfo:
        """Name, sample time and signals; details name the file, FMI version and kind."""
        md = self._archive.model_description
        S = self._bound.segments
        return PlantInfo(
            name=f"fmu:{self._archive.name}",
            sample_time=self._sample_time,
            inputs=heat_flow_inputs(S),
            outputs=midpoint_outputs(S),
            details={
                "file": str(self._archive.path),
                "fmi_version": self._archive.fmi_version,
                "kind": self._kind,
                "model_name": md.modelName,
                "generation_tool": md.generationTool,
                "map": self._map.source,
                "reference_temperature_K": self._bound.reference_temperature,
                "parameters": self.parameters,
                "exported_by_workbench": dict(self._archive.metadata),
            },
        )

    # -- the protocol ------------------------------------------------------------------
    def reset(self) -> np.ndarray:
        """Instantiate (or reset) and initialize the FMU; return the outputs at t = 0 (K)."""
        drv = self._live()
        try:
            y = drv.start(self._starts)  # type: ignore[attr-defined]
        except FmuRuntimeError:
            raise
        except Exception as exc:  # fmpy raises bare Exceptions for failed calls
            raise FmuRuntimeError(self._archive.name, f"initialization failed: {exc}") from None
        self._started = True
        self._k = 0
        return self._to_workbench(y)

    def step(self, inputs: np.ndarray) -> np.ndarray:
        """Hold ``inputs`` (W, K relative) for one sample; return the outputs at its end (K)."""
        drv = self._live()
        if not self._started:
            raise RuntimeError("FmuPlant.step called before reset")
        b = self._bound
        u = np.asarray(inputs, dtype=float)
        if u.shape != drv.u.shape:
            raise ValueError(f"inputs must have shape {drv.u.shape}, got {u.shape}")
        np.multiply(u, b.in_scale, out=drv.u)
        drv.u += b.in_offset
        y = drv.step(self._sample_time)  # type: ignore[attr-defined]
        self._k += 1
        return self._to_workbench(y)

    def stop(self) -> None:
        """Free the FMU instance and its files. Idempotent."""
        self._cleanup()

    def __enter__(self) -> FmuPlant:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    # -- helpers -----------------------------------------------------------------------
    def _live(self) -> _Driver:
        if self._driver is None:
            raise RuntimeError(f"{self._archive.name}: the plant has been stopped")
        return self._driver

    def _to_workbench(self, y: np.ndarray) -> np.ndarray:
        b = self._bound
        out = b.out_scale * y + b.out_offset
        if not np.isfinite(out).all():
            bad = int(np.flatnonzero(~np.isfinite(out))[0])
            t = self._k * self._sample_time
            raise FmuRuntimeError(
                self._archive.name,
                f"output {b.out_names[bad]!r} is {y[bad]} at t = {t:g} s",
                variable=b.out_names[bad],
                time=t,
            )
        return out

    def _cleanup(self) -> None:
        drv = getattr(self, "_driver", None)
        self._driver = None
        if drv is not None:
            try:
                drv.free()
            except Exception:  # noqa: BLE001 - stop must not fail on a broken FMU
                pass
        unzip = getattr(self, "_unzip", None)
        self._unzip = None
        if unzip:
            shutil.rmtree(unzip, ignore_errors=True)
