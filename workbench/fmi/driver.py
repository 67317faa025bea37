"""The in-process drivers of an FMU instance: FMI 2 and 3, co-simulation and model exchange.

fmpy instantiates and initializes the FMU; the per-sample calls (set inputs,
step, get outputs) go straight to the FMU's C functions through ctypes with
preallocated arrays, because fmpy's wrappers cost tens of microseconds per call.

Every call's status is checked: Discard and Error put the driver in the
``error`` state (FMI then allows only reset and ``freeInstance``), Fatal and a
status FMI does not define in the ``fatal`` state (no FMI function at all);
:meth:`_Driver.close` follows those rules. This module is what the child process
of an isolated plant imports (:mod:`workbench.fmi.child`), so it imports little:
fmpy, numpy, and scipy only for model exchange, when it is used.
"""

from __future__ import annotations

import ctypes
import itertools
import os
import weakref
from typing import Any

import numpy as np
from fmpy import fmi2
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Model, FMU2Slave
from fmpy.fmi3 import FMU3Model, FMU3Slave

from ..core import defaults
from .archive import FmuArchive, open_fmu
from .errors import FmuError, FmuRuntimeError
from .mapping import BoundMap

__all__ = ["make_driver"]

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
    _set: Any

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
        self.initialized = False
        #: "ok", "error" (a call returned Discard or Error: only reset or free are
        #: allowed) or "fatal" (Fatal, or a status FMI does not define: no call at all)
        self.state = "ok"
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
        """The error of a call that returned ``status``; records the state FMI leaves it in."""
        if status == 4 or status not in (2, 3, 5):
            self.state = "fatal"
        elif self.state == "ok":
            self.state = "error"
        if 0 <= status < len(_STATUS):
            word = _STATUS[status]
        else:
            word = f"the status {status}, which FMI does not define"
        said = f" (FMU: {self.messages[-1]})" if self.messages else ""
        return FmuRuntimeError(
            self.name, f"{call} returned {word} at t = {self.t:g} s{said}", time=self.t
        )

    def _wrapped(self, call: str, fn: Any, *args: Any) -> Any:
        """An fmpy wrapper call; its exception for a failed status becomes :meth:`fail`'s."""
        try:
            return fn(*args)
        except FMICallException as exc:
            raise self.fail(call, int(exc.status)) from None

    def set_starts(self, values: list[tuple[int, float]]) -> None:
        if values:
            setter = self.fmu.setFloat64 if self.v3 else self.fmu.setReal
            self._wrapped(
                "set start values", setter, [vr for vr, _ in values], [v for _, v in values]
            )

    def initialize(self, starts: list[tuple[int, float]]) -> None:
        """(Re)instantiate, set the start values and run the initialization mode."""
        fmu = self.fmu
        if self.state == "fatal":
            raise FmuRuntimeError(
                self.name, "the FMU reported a fatal error; it cannot be used again"
            )
        if self.instantiated:
            self._wrapped("reset", fmu.reset)  # allowed after Error too
            self.state = "ok"
        else:
            self.instantiate()
        self.initialized = False
        self.c = fmu.component
        self.t = 0.0
        if self.v3:
            self.set_starts(starts)
            self._wrapped("enter initialization mode", fmu.enterInitializationMode, None, 0.0)
        else:
            self._wrapped("setup experiment", fmu.setupExperiment, None, 0.0)
            self.set_starts(starts)
            self._wrapped("enter initialization mode", fmu.enterInitializationMode)
        self._wrapped("exit initialization mode", fmu.exitInitializationMode)
        self.initialized = True

    def _io(self, fn: Any, ptr_vr: int, n: int, ptr_val: int, what: str) -> None:
        st = fn(self.c, ptr_vr, n, ptr_val, n) if self.v3 else fn(self.c, ptr_vr, n, ptr_val)
        if st & ~1:  # anything but OK (0) and Warning (1), a negative status too
            raise self.fail(what, st)

    def outputs(self) -> np.ndarray:
        """Read the mapped outputs into ``self.y`` (FMU units)."""
        self._io(self._get, self._pout, self._ny, self._py, "get outputs")
        return self.y

    def close(self, hold: np.ndarray | None) -> None:
        """Heaters to zero, terminate and free, as far as the FMI state allows; unload.

        ``hold`` are the inputs to hold while it terminates (FMU units: every heat
        flow at zero W); None sets nothing. After a call returned Error or Discard,
        FMI allows only ``freeInstance`` (or reset): nothing is set and terminate
        is not called. After Fatal (or a status FMI does not define) no FMI
        function may be called at all: the library is unloaded only.

        Raises
        ------
        FmuRuntimeError
            If the FMU refused the zero heat flows (raised after it was freed).
        """
        failure: FmuRuntimeError | None = None
        try:
            if self.instantiated and self.state == "ok":
                if self.initialized and hold is not None:
                    self.u[:] = hold
                    try:
                        self.set_inputs()
                    except FmuRuntimeError as exc:
                        failure = FmuRuntimeError(
                            self.name, f"could not set the heat flows to zero on stop: {exc}"
                        )
                if self.initialized and self.state == "ok":
                    try:
                        self._wrapped("terminate", self.fmu.terminate)
                    except FmuRuntimeError as exc:
                        failure = failure or exc
            if self.instantiated and self.state != "fatal":
                self.fmu.freeInstance()
            self.instantiated = self.initialized = False
        finally:
            self.fmu.freeLibrary()
        if failure is not None:
            raise failure

    def set_inputs(self) -> None:
        """Write ``self.u`` (FMU units) to the mapped inputs."""
        self._io(self._set, self._pin, self._nu, self._pu, "set inputs")

    def start(self, starts: list[tuple[int, float]]) -> np.ndarray:
        """Initialize with the start values; return the outputs at t = 0 (FMU units)."""
        raise NotImplementedError

    def step(self, h: float) -> np.ndarray:
        """One step of ``h`` s with ``self.u`` held; return the outputs (FMU units)."""
        raise NotImplementedError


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
        if st & ~1:
            raise self.fail("fmi2SetReal", st)
        st = self._do(c, self.t, h, 1)
        if st & ~1:
            raise self.fail("fmi2DoStep", st)
        self.t += h
        st = self._get(c, self._pout, self._ny, self._py)
        if st & ~1:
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
        if st & ~1:
            raise self.fail("fmi3SetFloat64", st)
        e, term, early, last = self._pflags
        st = self._do(c, self.t, h, True, e, term, early, last)
        if st & ~1:
            raise self.fail("fmi3DoStep", st)
        if self._flags[1] or self._flags[2]:
            raise FmuRuntimeError(
                self.name, f"fmi3DoStep stopped early at t = {self.t:g} s", time=self.t
            )
        self.t += h
        st = self._get(c, self._pout, self._ny, self._py, self._ny)
        if st & ~1:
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
            need, term, _, _, next_defined, _ = self._wrapped("update discrete states", update)
            if term:
                raise FmuRuntimeError(self.name, "the FMU asked to terminate", time=self.t)
            if not need:
                break
        if next_defined:
            raise FmuError(self.name, "has time events; they are not supported for model exchange")

    def start(self, starts: list[tuple[int, float]]) -> np.ndarray:
        self.initialize(starts)
        self._event_iteration()
        self._wrapped("enter continuous-time mode", self.fmu.enterContinuousTimeMode)
        st = self._getx(self.c, self._px, self.nx)
        if st & ~1:
            raise self.fail("get continuous states", st)
        return self.outputs()

    def _put(self, t: float, x: np.ndarray) -> None:
        self.x[:] = x
        st = self._time(self.c, t)
        if st & ~1:
            raise self.fail("set time", st)
        st = self._setx(self.c, self._px, self.nx)
        if st & ~1:
            raise self.fail("set continuous states", st)

    def _rhs(self, t: float, x: np.ndarray) -> np.ndarray:
        self._put(t, x)
        st = self._getdx(self.c, self._pdx, self.nx)
        if st & ~1:
            raise self.fail("get derivatives", st)
        return self.dx.copy()

    def step(self, h: float) -> np.ndarray:
        self.set_inputs()
        from scipy.integrate import solve_ivp  # only here: it takes a second to import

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
        if st & ~1:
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


def make_driver(
    path: str,
    kind: str,
    unzip_dir: str,
    bound: BoundMap,
    sample_time: float = defaults.SAMPLE_TIME,
) -> _Driver:
    """The in-process driver of one FMU instance, its binary loaded from ``unzip_dir``.

    What the child process of an isolated plant runs (:mod:`workbench.fmi.child`).
    """
    archive = open_fmu(path)
    cls = {("2", "cs"): _Cs2, ("3", "cs"): _Cs3, ("2", "me"): _Me2, ("3", "me"): _Me3}[
        (archive.fmi_version[0], kind)
    ]
    cwd = os.getcwd()
    try:
        if kind == "me":
            return cls(
                archive, kind, unzip_dir, bound,
                rtol=defaults.FMU_ME_RTOL, atol=defaults.FMU_ME_ATOL,
            )  # fmt: skip
        return cls(archive, kind, unzip_dir, bound)
    except FmuError:
        raise
    except Exception as exc:  # fmpy raises a bare Exception for a library it cannot load
        raise FmuError(archive.name, f"its binary cannot be loaded: {exc}") from None
    finally:
        # fmpy changes into the binaries folder to load the library and does not change
        # back when that fails
        os.chdir(cwd)
