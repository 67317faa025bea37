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
import json
import os
import pickle
import shutil
import signal
import subprocess
import sys
import tempfile
import weakref
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
from fmpy import fmi2
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Model, FMU2Slave
from fmpy.fmi3 import FMU3Model, FMU3Slave
from scipy.integrate import solve_ivp

from .. import defaults, interrupt
from ..errors import OptionError, PlantCrashed, PlantFault, PlantTimeout, check_positive
from ..fmu.archive import FmuArchive, extract_fmu, open_fmu
from ..fmu.child import Channel, ChannelClosed, ChannelGarbled, ChannelTimeout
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

    What the child process of an isolated plant runs (:mod:`workbench.fmu.child`).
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


def _how_it_ended(code: int | None) -> str:
    """``killed by SIGSEGV (Segmentation fault)``, ``exited with code 3``."""
    if code is None:
        return "did not exit"
    if code < 0:
        try:
            sig = signal.Signals(-code)
        except ValueError:
            return f"was killed by signal {-code}"
        what = signal.strsignal(sig) or ""
        return f"was killed by {sig.name}" + (f" ({what})" if what else "")
    return f"exited with code {code}"


class _Isolated:
    """The FMU's native code in a child process (:mod:`workbench.fmu.child`), one request
    at a time, each with a timeout. Raises :class:`~workbench.errors.PlantCrashed` when the
    child dies and :class:`~workbench.errors.PlantTimeout` when it does not answer."""

    def __init__(
        self,
        plant: str,
        archive: FmuArchive,
        kind: str,
        unzip_dir: str,
        bound: BoundMap,
        sample_time: float,
        folder: str,
        timeouts: tuple[float, float, float],
    ) -> None:
        self.plant = plant
        self.name = archive.name
        self.start_timeout, self.step_timeout, self.stop_timeout = timeouts
        self.u = np.zeros(len(bound.in_vrs))
        self._ny = len(bound.out_vrs)
        self.t = 0.0
        self.k = 0
        self.busy = False  # a request is out without its reply: the child cannot be asked
        self.messages: list[str] = []
        self._log_path = Path(folder) / "child.log"
        import workbench

        env = dict(os.environ)
        root = str(Path(workbench.__file__).resolve().parents[1])
        env["PYTHONPATH"] = os.pathsep.join(p for p in (root, env.get("PYTHONPATH")) if p)
        to_child_r, to_child_w = os.pipe()
        to_parent_r, to_parent_w = os.pipe()
        try:
            with open(self._log_path, "wb") as log:
                self.proc: subprocess.Popen[bytes] | None = subprocess.Popen(
                    [
                        sys.executable, "-m", "workbench.fmu.child",
                        str(to_child_r), str(to_parent_w), str(os.getpid()),
                    ],
                    pass_fds=(to_child_r, to_parent_w),
                    stdin=subprocess.DEVNULL,
                    stdout=log,
                    stderr=log,
                    env=env,
                    cwd=folder,
                    start_new_session=True,  # Ctrl-C reaches the parent only; it decides
                )  # fmt: skip
        except BaseException:
            for fd in (to_child_r, to_child_w, to_parent_r, to_parent_w):
                os.close(fd)
            raise
        os.close(to_child_r)
        os.close(to_parent_w)
        self.chan = Channel(to_parent_r, to_child_w)
        settings = {
            "path": str(archive.path),
            "kind": kind,
            "unzip_dir": unzip_dir,
            "bound": bound,
            "sample_time": sample_time,
        }
        try:
            self._request(b"I" + pickle.dumps(settings), "loading its binary", self.start_timeout)
        except FmuRuntimeError as exc:  # a binary that cannot be loaded is a bad file
            self.kill()
            raise FmuError(self.name, str(exc).removeprefix(f"{self.name}: ")) from None
        except BaseException:
            self.kill()
            raise

    # -- requests ------------------------------------------------------------------------
    def _request(self, frame: bytes, what: str, timeout: float) -> bytes:
        if self.proc is None:
            raise FmuRuntimeError(self.name, "its process has ended")
        self.busy = True
        try:
            self.chan.send(frame)
            reply = self.chan.recv(timeout, interrupt.check)
        except (ChannelClosed, BrokenPipeError):
            raise self._crashed(what) from None
        except ChannelTimeout:
            self.kill()
            raise PlantTimeout(
                self.plant,
                f"its native code did not return from {what} within {timeout:g} s "
                f"(t = {self.t:g} s); its process was killed",
                self.k,
            ) from None
        except ChannelGarbled as exc:
            self.kill()
            raise PlantCrashed(
                self.plant, f"its process sent {exc} during {what}; it was killed", self.k
            ) from None
        self.busy = False
        if reply[:1] == b"E":
            raise self._error(reply[1:])
        return reply

    def _outputs(self, reply: bytes, what: str) -> np.ndarray:
        body = reply[1:]
        if reply[:1] != b"Y" or len(body) != 8 * self._ny:
            self.kill()
            raise PlantCrashed(self.plant, f"its process sent a garbled reply to {what}", self.k)
        return np.frombuffer(body, dtype=np.float64).copy()

    def _error(self, body: bytes) -> Exception:
        try:
            doc = json.loads(body)
            message = str(doc["message"])
        except (ValueError, KeyError, TypeError):
            self.kill()
            return PlantCrashed(self.plant, "its process sent a garbled error", self.k)
        if doc.get("kind") == "fmu":
            return FmuError(self.name, message, doc.get("variable"))
        t = doc.get("time")
        return FmuRuntimeError(
            self.name, message, doc.get("variable"), t if isinstance(t, float) else None
        )

    def _crashed(self, what: str) -> PlantCrashed:
        code = None
        if self.proc is not None:
            try:
                code = self.proc.wait(timeout=5.0)
            except subprocess.TimeoutExpired:
                pass
        self.kill()
        said = self._last_output()
        return PlantCrashed(
            self.plant,
            f"its native code died during {what} (t = {self.t:g} s): its process "
            f"{_how_it_ended(code)}{said}; the workbench went on without it",
            self.k,
        )

    def _last_output(self) -> str:
        try:
            lines = self._log_path.read_bytes()[-4096:].decode("utf-8", "replace").splitlines()
        except OSError:
            return ""
        lines = [line.strip() for line in lines if line.strip()]
        return f"; its last output: {lines[-1][:200]!r}" if lines else ""

    # -- the driver's verbs ----------------------------------------------------------------
    def start(self, starts: list[tuple[int, float]]) -> np.ndarray:
        self.t = 0.0
        self.k = 0
        reply = self._request(b"R" + pickle.dumps(starts), "initialization", self.start_timeout)
        return self._outputs(reply, "initialization")

    def step(self, h: float) -> np.ndarray:
        reply = self._request(b"S" + self.u.tobytes(), "a step", self.step_timeout)
        self.t += h
        self.k += 1
        return self._outputs(reply, "a step")

    def close(self, hold: np.ndarray | None) -> None:
        """Heaters to zero and free in the child (if it can be asked), then end it."""
        try:
            if self.proc is not None and not self.busy and self.proc.poll() is None:
                payload = b"" if hold is None else np.asarray(hold, np.float64).tobytes()
                self._request(b"Q" + payload, "stop", self.stop_timeout)
                try:
                    self.proc.wait(timeout=self.stop_timeout)
                except subprocess.TimeoutExpired:
                    pass
        finally:
            self.kill()

    def kill(self) -> None:
        """End the child now (SIGKILL) and close the pipes. Idempotent."""
        proc, self.proc = self.proc, None
        if proc is not None:
            if proc.poll() is None:
                proc.kill()
            try:
                proc.wait(timeout=10.0)
            except subprocess.TimeoutExpired:  # pragma: no cover - a process in D state
                pass
        chan = getattr(self, "chan", None)
        if chan is not None:
            self.chan = None  # type: ignore[assignment]
            for fd in (chan.rfd, chan.wfd):
                try:
                    os.close(fd)
                except OSError:
                    pass


def _discard(folder: str, holder: list[Any]) -> None:
    """Last resort (garbage collection, interpreter exit): end the child, remove the files."""
    for drv in holder:
        if isinstance(drv, _Isolated):
            drv.kill()
    shutil.rmtree(folder, ignore_errors=True)


ISOLATION = ("auto", "process", "in-process")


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
    isolation : {"auto", "process", "in-process"}
        Where the FMU's native code runs (:data:`workbench.defaults.FMU_ISOLATION`):
        ``auto`` runs an FMU the workbench exported itself, unchanged
        (:attr:`FmuArchive.own <workbench.fmu.archive.FmuArchive>`: its
        ``resources/workbench.json`` names the workbench and the SHA-256 of
        every binary, and they match) in this process, and any other FMU in a
        child process; ``process`` always uses a child; ``in-process`` never
        (a segfault of the FMU then ends the program).
    step_timeout, start_timeout, stop_timeout : float, optional
        Longest waits for an isolated FMU, s (defaults ``FMU_STEP_TIMEOUT``, ...).

    Raises
    ------
    FmuError
        For a missing or corrupt file, no binary for this platform, or a map
        that does not fit the FMU (unknown variable, wrong unit).

    Notes
    -----
    In a child process, a segfault, abort or exit of the native code raises
    :class:`~workbench.errors.PlantCrashed`, a step that does not return within
    ``step_timeout`` raises :class:`~workbench.errors.PlantTimeout` (the child
    is killed); both name the FMU, what happened and the sample, and the
    workbench goes on (the trial runner keeps the completed trials). Ctrl-C and
    SIGTERM interrupt the wait at once. The extracted files live in a folder the
    plant owns and removes on every way out (stop, an error, a crash of the
    child, garbage collection).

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
        isolation: str = defaults.FMU_ISOLATION,
        step_timeout: float = defaults.FMU_STEP_TIMEOUT,
        start_timeout: float = defaults.FMU_START_TIMEOUT,
        stop_timeout: float = defaults.FMU_STOP_TIMEOUT,
    ) -> None:
        self._driver: _Driver | _Isolated | None = None
        self._sample_time = check_positive("sample_time", sample_time, "s")
        if isolation not in ISOLATION:
            raise OptionError("fmu_isolation", "one of " + ", ".join(ISOLATION), isolation)
        timeouts = (
            check_positive("start_timeout", start_timeout, "s"),
            check_positive("step_timeout", step_timeout, "s"),
            check_positive("stop_timeout", stop_timeout, "s"),
        )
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
        self._last_held = self._bound.in_offset.copy()
        self._isolated = isolation == "process" or (isolation == "auto" and not archive.own)
        # the plant owns its folder: extracted files (and the child's output) are removed
        # on stop, on an error here, on a crash of the child, and at garbage collection
        self._folder: str | None = tempfile.mkdtemp(prefix="wb_fmu_")
        self._holder: list[Any] = []
        self._finalizer = weakref.finalize(self, _discard, self._folder, self._holder)
        self._started = False
        self._k = 0
        try:
            unzip = str(extract_fmu(archive, Path(self._folder) / "fmu"))
            if self._isolated:
                self._driver = _Isolated(
                    f"fmu:{archive.name}", archive, self._kind, unzip, self._bound,
                    self._sample_time, self._folder, timeouts,
                )  # fmt: skip
            else:
                self._driver = make_driver(
                    str(archive.path), self._kind, unzip, self._bound, self._sample_time
                )
            self._holder.append(self._driver)
        except BaseException:
            self._cleanup()
            raise

    # -- what it is --------------------------------------------------------------------
    @property
    def kind(self) -> str:
        """``"cs"`` or ``"me"``: the interface in use."""
        return self._kind

    @property
    def isolated(self) -> bool:
        """Whether the FMU's native code runs in a child process."""
        return self._isolated

    @property
    def folder(self) -> str | None:
        """The folder the plant owns (extracted FMU, the child's output); None once stopped."""
        return self._folder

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

    @property
    def last_inputs(self) -> np.ndarray:
        """The inputs the FMU holds now, in the workbench's units (W, K relative)."""
        b = self._bound
        return (self._held - b.in_offset) / b.in_scale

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
                "isolation": "child process" if self._isolated else "in process",
            },
        )

    # -- the protocol ------------------------------------------------------------------
    def reset(self) -> np.ndarray:
        """Instantiate (or reset) and initialize the FMU; return the outputs at t = 0 (K)."""
        drv = self._live()
        try:
            y = drv.start(self._starts)
        except (FmuRuntimeError, PlantFault):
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
        y = drv.step(self._sample_time)
        self._k += 1
        return self._to_workbench(y)

    def stop(self, success: bool = True) -> None:
        """Every heat flow to zero, terminate and free the FMU, remove its files. Idempotent.

        The heat flows are set to zero before ``terminate`` where FMI allows it:
        not after a call returned Error or Discard (then only ``freeInstance`` is
        called) nor after Fatal (then no FMI function at all); a crashed or hung
        child is killed. A failure to set zero is raised, after everything else
        was done.

        Parameters
        ----------
        success : bool
            Whether the run ended normally (kept for the plant protocol; an FMU
            is switched off the same way either way).
        """
        self._cleanup()

    def __enter__(self) -> FmuPlant:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop(success=exc[0] is None)

    # -- helpers -----------------------------------------------------------------------
    @property
    def _held(self) -> np.ndarray:
        drv = self._driver
        return drv.u.copy() if drv is not None else self._last_held

    def _live(self) -> _Driver | _Isolated:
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
        drv = self._driver
        self._driver = None
        failure: BaseException | None = None
        if drv is not None:
            b = self._bound
            S = b.segments
            hold = drv.u.copy()
            hold[:S] = b.in_offset[:S]  # every heat flow at 0 W, in the FMU's unit
            try:
                drv.close(hold if self._started else None)
                self._last_held = hold
            except (FmuRuntimeError, PlantFault) as exc:
                failure = exc
                self._last_held = drv.u.copy()
            except Exception as exc:  # noqa: BLE001 - a broken FMU: freed as far as it goes
                failure = FmuRuntimeError(self._archive.name, f"stop failed: {exc}")
                self._last_held = drv.u.copy()
        folder = getattr(self, "_folder", None)
        self._folder = None
        if folder:
            shutil.rmtree(folder, ignore_errors=True)
        finalizer = getattr(self, "_finalizer", None)
        if finalizer is not None:
            finalizer.detach()
        if failure is not None:
            raise failure
