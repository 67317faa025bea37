"""A plant backed by an FMU, driven through fmpy sample by sample.

:class:`FmuPlant` implements :class:`workbench.core.protocols.Plant` for any
FMI 2.0 or 3.0 FMU, ours or a vendor's (through a map, see
:mod:`workbench.fmi.mapping`):

* a co-simulation FMU is stepped with ``doStep`` over each sample, inputs held;
* a model-exchange FMU is integrated over each sample with the inputs held,
  by an explicit Runge-Kutta method of order 8 (DOP853, tolerances
  :data:`workbench.core.defaults.FMU_ME_RTOL` and ``FMU_ME_ATOL``), which matches
  the exact zero-order-hold solution of the rod within 1e-6 K over an hour.

Where the native code runs
--------------------------
An FMU's binary is native code: a segfault or an abort in it ends the process
that loaded it, a hang blocks it beyond the reach of Ctrl-C. So an FMU that the
workbench did not export itself runs in a child process
(:mod:`workbench.fmi.child`), one request per step, each with a timeout: a crash
raises :class:`~workbench.core.errors.PlantCrashed` (naming the signal or the exit
code), a step that does not return raises
:class:`~workbench.core.errors.PlantTimeout` (the child is killed), and the trial
runner records the failure and keeps the completed trials. The workbench's
own FMUs (recognised by the SHA-256 of their binaries, which the exporter
records in ``resources/workbench.json``) run in process by default, at a few
microseconds per step; ``isolation="process"`` forces a child for any FMU.

Faults are one line naming the FMU and the variable: a bad file or map raises
:class:`~workbench.fmi.errors.FmuError` (a ``ValueError``) when the plant is
made; a failing call or a non-finite value during a trial raises
:class:`~workbench.fmi.errors.FmuRuntimeError` (a ``RuntimeError``), so the
trial runner can keep the trials completed before it.
"""

from __future__ import annotations

import json
import os
import pickle
import shutil
import signal
import subprocess
import sys
import weakref
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from ..core import defaults, interrupt
from ..core.errors import OptionError, PlantCrashed, PlantFault, PlantTimeout, check_positive
from ..core.protocols import PlantInfo, heat_flow_inputs, midpoint_outputs
from .archive import FmuArchive, extract_fmu, open_fmu, owned_folder
from .child import Channel, ChannelClosed, ChannelGarbled, ChannelTimeout
from .driver import _Driver, make_driver
from .errors import FmuError, FmuRuntimeError
from .mapping import BoundMap, FmuMap, load_map

__all__ = ["FmuPlant"]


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
    """The FMU's native code in a child process (:mod:`workbench.fmi.child`), one request
    at a time, each with a timeout. Raises :class:`~workbench.core.errors.PlantCrashed` when the
    child dies and :class:`~workbench.core.errors.PlantTimeout` when it does not answer."""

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
        env = dict(os.environ)
        root = str(Path(__file__).resolve().parents[2])  # the folder that holds workbench/
        env["PYTHONPATH"] = os.pathsep.join(p for p in (root, env.get("PYTHONPATH")) if p)
        to_child_r, to_child_w = os.pipe()
        to_parent_r, to_parent_w = os.pipe()
        try:
            with open(self._log_path, "wb") as log:
                self.proc: subprocess.Popen[bytes] | None = subprocess.Popen(
                    [
                        sys.executable, "-m", "workbench.fmi.child",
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
            "path": str(archive.path.resolve()),  # the child runs in its own folder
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
        A map file (TOML, :mod:`workbench.fmi.mapping`); without one the FMU
        must carry the workbench's names and SI units.
    sample_time : float
        T_s, s.
    fmu_map : FmuMap, optional
        A map given as an object instead of a file.
    parameters : mapping, optional
        Physical parameters to set, name -> SI value (names of
        :data:`workbench.model.rod.PARAMETERS`, each mapped to an FMU parameter);
        they override the map's start values.
    kind : {"auto", "cs", "me"}
        Interface to use; ``auto`` prefers co-simulation.
    isolation : {"auto", "process", "in-process"}
        Where the FMU's native code runs (:data:`workbench.core.defaults.FMU_ISOLATION`):
        ``auto`` runs an FMU the workbench exported itself, unchanged
        (:attr:`FmuArchive.own <workbench.fmi.archive.FmuArchive>`: its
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
    :class:`~workbench.core.errors.PlantCrashed`, a step that does not return within
    ``step_timeout`` raises :class:`~workbench.core.errors.PlantTimeout` (the child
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
        self._folder: str | None = owned_folder()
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
        y = drv.step(self._sample_time)  # type: ignore[attr-defined]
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
            hold[:S] = b.in_offset[:S] + 0.0  # every heat flow at 0 W, in the FMU's unit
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
