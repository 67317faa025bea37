"""The held-out rods of a robust design's certificate, as tasks of the sweep engine.

A held-out check (:func:`workbench.sweep.robust.held_out_check`) computes, for every
held-out rod, the all-frequency margin ``sup_w |Q (1 - P L)|`` of a design
(:func:`held_out_margin`; a sweep's ``held_out`` group computes the same for its
tasks). Each rod is one task of the sweep engine (:func:`workbench.sweep.run.run_tasks`),
run by :class:`HeldOutRods` in this process, on the local process pool (a dead
worker's rod tried again) or on a Dask cluster, with the sweep's progress line. The
design (loop, Q-filter, taps) travels to the workers with each task as one cloudpickle
payload and is unpickled once per worker process; every rod's margin is computed by the
same code on one BLAS thread, so the margins are the same bits whichever executor ran
them.
"""

from __future__ import annotations

import hashlib
import pickle
import threading
import time
from collections import OrderedDict
from typing import Any

import numpy as np

from ..design.robust import LUMP, held_out_margin, lumped_plant, truth_plant
from .spec import Task
from .threads import limit_threads
from .uncertainty import Uncertainty

__all__ = ["LUMP", "lumped_plant", "held_out_margin", "HeldOutRods"]


#: Designs of held-out checks this process has unpickled, by digest (a worker keeps a few).
_DESIGNS: OrderedDict[str, tuple[Any, ...]] = OrderedDict()
_DESIGNS_KEPT = 2
_lock = threading.Lock()


class HeldOutRods:
    """The task function of a held-out check: :func:`held_out_margin` of one rod per task.

    Picklable whatever the loop holds: the design (loop, Q-filter, taps), the nominal
    rod, the names of the uncertain parameters and the sampling period are one
    cloudpickle payload, unpickled once per worker process (kept by its digest). A
    task's ``params`` are ``{"values": (v_1, ..., v_dim)}``, the rod's uncertain values
    (SI), applied to the nominal rod as :meth:`Uncertainty.rod_at` does.

    Parameters
    ----------
    loop : InnerLoop
        The nominal inner loop.
    qfilter : QFilter
        The design's Q-filter.
    taps : numpy.ndarray
        L's taps.
    uncertainty : Uncertainty
        The nominal rod and the uncertain parameters.
    sample_time : float
        Sampling period, s.
    powers : numpy.ndarray, optional
        The shifts of L's taps for several channels (None for one).
    """

    def __init__(
        self,
        loop: Any,
        qfilter: Any,
        taps: np.ndarray,
        uncertainty: Uncertainty,
        sample_time: float,
        powers: Any = None,
    ) -> None:
        import cloudpickle  # type: ignore[import-untyped]

        design = (loop, qfilter, np.asarray(taps, float), uncertainty.rod, uncertainty.names)
        self.payload: bytes = cloudpickle.dumps((*design, float(sample_time), powers))
        self.digest = hashlib.sha256(self.payload).hexdigest()[:16]

    def _design(self) -> tuple[Any, ...]:
        with _lock:
            found = _DESIGNS.get(self.digest)
            if found is None:
                found = pickle.loads(self.payload)  # our own payload, made by __init__
                _DESIGNS[self.digest] = found
                while len(_DESIGNS) > _DESIGNS_KEPT:
                    _DESIGNS.popitem(last=False)
            return found

    def tasks(self, values: np.ndarray) -> list[Task]:
        """One task per rod of ``values`` (``(n, dim)``, SI), keyed by this design's digest."""
        rows = [{"values": tuple(float(x) for x in v)} for v in np.atleast_2d(values)]
        return [Task(k, (k,), p, ("held_out",), f"{self.digest}-{k}") for k, p in enumerate(rows)]

    def __call__(self, params: dict[str, Any], compute: tuple[str, ...]) -> dict[str, Any]:
        """``margin``, ``lumped`` (K/W) and ``seconds`` of the rod ``params["values"]``."""
        limit_threads()
        t0 = time.perf_counter()
        loop, qfilter, taps, rod, names, ts, powers = self._design()
        rod_k = rod.with_params({n: float(v) for n, v in zip(names, params["values"], strict=True)})
        plant = truth_plant(loop, rod_k, ts)  # on the loop's channels, one or m
        margin, lumped = held_out_margin(loop, qfilter, taps, plant, powers)
        return {"margin": margin, "lumped": lumped, "seconds": time.perf_counter() - t0}
