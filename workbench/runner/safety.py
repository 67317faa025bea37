"""A run's safety on the way out: heaters to zero (confirmed), the plant stopped.

:func:`safe_exit` is the one way out of every run (error, Ctrl-C, SIGTERM,
interlock, success): no more keep-alives, every heater of the plant commanded
to zero and confirmed by reading back, then ``stop(success)``; nothing there is
cut short by a signal. :func:`check_limits` refuses limits the interlocks would
trip on at once; :func:`freeze_heap` and :func:`no_gc` keep the collector's
pauses out of a real-time trial.
"""

from __future__ import annotations

import contextlib
import gc

import numpy as np

from ..core.errors import OptionError
from ..core.protocols import Plant
from ..signals.disturbances import DisturbanceSettings
from .keepalive import Feeder
from .persample import HeatersOff, shielded, switch_off
from .records import TrialSettings

__all__ = [
    "safe_exit",
    "switch_off_now",
    "heaters_off",
    "check_limits",
    "freeze_heap",
    "thaw_heap",
    "no_gc",
]


def check_limits(settings: TrialSettings, disturbances: DisturbanceSettings) -> None:
    """Refuse, before any work, limits the interlocks would trip on at once."""
    cap = settings.interlocks.max_heat_flow
    for name in ("u_min", "u_max"):
        val = getattr(settings, name)
        if val is not None and abs(val) > cap:
            raise OptionError(
                name, f"within the plausible heat-flow range +-{cap:g} W (--max-heat-flow)", val
            )
    if abs(disturbances.heat_flow) > cap:
        raise OptionError(
            "disturbance_heat_flow",
            f"within the plausible heat-flow range +-{cap:g} W (--max-heat-flow)",
            disturbances.heat_flow,
        )


def freeze_heap(realtime: bool) -> bool:
    """Before a real-time run: move every object into the collector's permanent
    generation (:func:`gc.freeze`), so that the collections of the run scan only what
    the run makes.

    A full collection of the heap a design leaves (cvxpy, CasADi) takes seconds on a
    loaded machine (2.7 s measured) and holds the GIL all along: the keep-alive thread
    could not feed the device's watchdog meanwhile. Not collected first, for the same
    reason (the design's garbage waits until the run ends: :func:`thaw_heap`). Returns
    whether it froze (a heap frozen by the caller is left as it is).
    """
    if not realtime or gc.get_freeze_count():
        return False
    gc.freeze()
    return True


def thaw_heap(froze: bool) -> None:
    """Undo :func:`freeze_heap`: the objects go back to the oldest generation (and the
    design's garbage is collected with it, once the plant is stopped)."""
    if froze:
        gc.unfreeze()


@contextlib.contextmanager
def no_gc(realtime: bool):
    """No cyclic garbage collection within a real-time trial (its pauses take tens of ms);
    what piled up is collected after the trial, in the cool-down's time (quick: the heap
    of before the run is frozen, :func:`freeze_heap`)."""
    was = gc.isenabled()
    if realtime:
        gc.disable()
    try:
        yield
    finally:
        if realtime and was:
            gc.enable()
            gc.collect()


def safe_exit(
    plant: Plant, feeder: Feeder | None, realtime: bool, success: bool
) -> tuple[np.ndarray | None, BaseException | None]:
    """No more keep-alives, every heater to zero (confirmed on a real-time plant),
    then ``stop(success)``.

    Nothing here is cut short by Ctrl-C or SIGTERM. Returns the heat flows read
    back (None if no switch-off was made) and the first failure (to be raised by
    the caller once the reason is recorded), None if all went well.
    """
    failure: BaseException | None = None
    back = None
    with shielded():
        if feeder is not None:
            feeder.stop()  # nothing keeps the device alive once the run lets go of it
        if realtime:
            try:
                back = switch_off(plant)
            except BaseException as exc:  # noqa: BLE001 - recorded and raised by the caller
                failure = exc
        try:
            plant.stop(success=success and failure is None)
        except BaseException as exc:  # noqa: BLE001
            failure = failure or exc
    return back, failure


def switch_off_now(plant: Plant) -> tuple[np.ndarray | None, BaseException | None]:
    """:func:`switch_off`, not cut short by a signal; its failure returned, not raised."""
    with shielded():
        try:
            return switch_off(plant), None
        except Exception as exc:  # noqa: BLE001 - raised by the caller once the trial is kept
            return None, exc


def heaters_off(
    back: np.ndarray | None, failure: BaseException | None, connected: bool, plant: str
) -> HeatersOff:
    """How the run left the heaters, for :class:`HeatersOff`'s closing line."""
    if failure is not None:
        return HeatersOff.not_confirmed(failure, plant)
    read_back = tuple(float(x) for x in back) if back is not None else ()
    return HeatersOff(True, read_back=read_back, connected=connected)
