"""One task of a study: a complete parameter set in, plain numbers out.

:func:`run_task` is what every executor calls (the loop in this process, a
local process pool, a Dask worker): it receives parameters, never models, and
builds what it needs. What repeats between the tasks a worker runs is kept in
a per-process cache keyed by exactly the parameters it depends on: the design
model of one rod and order, its inner loop, the design of one problem and
solver, the truth plant of one rod, and the margin's grid of one design (the
loop's terms, Q and L on the dense grid, and the design's nominal margin;
:class:`workbench.model.truth.MarginGrid`), so that a task of a Monte Carlo study
computes only what its truth rod changes. A cached object is the one a fresh build
gives (the builds are deterministic), so a result does not depend on which
worker ran the task or what it ran before. BLAS runs on one thread in every
process that runs tasks, so that N workers use N cores and no more, and so
that sums are formed in the same order everywhere.
"""

from __future__ import annotations

import threading
import time
from collections import OrderedDict
from collections.abc import Callable, Hashable, Mapping
from typing import Any

import numpy as np

from .heldout import held_out_margin
from .outputs import BAND, MODEL_OMEGA
from .threads import limit_threads

__all__ = ["run_task", "limit_threads", "cache_info", "clear_cache", "DESIGNS"]

_lock = threading.Lock()
_caches: dict[str, OrderedDict[Hashable, Any]] = {}
_key_locks: dict[tuple[str, Hashable], threading.Lock] = {}
#: Entries kept per cache (the study's distinct design models, designs, truth rods).
_CACHE_SIZE = 64
#: Fewer of the caches whose entries are arrays over the margin's grid (about 9 MB at 1e5 points).
_CACHE_SIZES = {"loop_grid": 2, "margin_grid": 4}
_stats = {"hits": 0, "misses": 0}


def _cached(name: str, key: Hashable, build: Callable[[], Any]) -> Any:
    """``build()`` once per ``(name, key)`` in this process; thread safe (Dask threads)."""
    with _lock:
        cache = _caches.setdefault(name, OrderedDict())
        if key in cache:
            cache.move_to_end(key)
            _stats["hits"] += 1
            return cache[key]
        klock = _key_locks.setdefault((name, key), threading.Lock())
    with klock:
        with _lock:
            if key in cache:
                _stats["hits"] += 1
                return cache[key]
        value = build()
        with _lock:
            _stats["misses"] += 1
            cache[key] = value
            while len(cache) > _CACHE_SIZES.get(name, _CACHE_SIZE):
                old, _ = cache.popitem(last=False)
                _key_locks.pop((name, old), None)
    return value


def cache_info() -> dict[str, int]:
    """Hits and misses of this process's caches (for the benchmark and tests)."""
    with _lock:
        return dict(_stats)


def clear_cache() -> None:
    """Forget every cached model, loop, design and truth plant of this process."""
    with _lock:
        _caches.clear()
        _key_locks.clear()
        _stats.update(hits=0, misses=0)


# -- what a task depends on --------------------------------------------------------------------
_ROD = ("length", "width", "height", "density", "specific_heat", "convection", "conductivity")


def _rod(p: Mapping[str, Any], prefix: str = ""):  # noqa: ANN202 - a Rod
    from ..model.rod import Rod

    values: dict[str, Any] = {n: float(p[prefix + n]) for n in _ROD}
    return Rod(**values, segments=int(p["segments"]))


def _model_key(p: Mapping[str, Any]) -> tuple:
    return (
        tuple(float(p[n]) for n in _ROD),
        int(p["segments"]),
        int(p["order"]),
        int(p["input_segment"]),
        int(p["output_segment"]),
        float(p["sample_time"]),
    )


def _design_model(p: Mapping[str, Any]):  # noqa: ANN202
    from ..model.analysis import design_model

    def build():  # noqa: ANN202
        return design_model(
            _rod(p),
            int(p["order"]),
            int(p["input_segment"]),
            int(p["output_segment"]),
            float(p["sample_time"]),
        )

    return _cached("model", _model_key(p), build)


def _loop(p: Mapping[str, Any]):  # noqa: ANN202
    from ..control.innerloop import InnerLoop

    return _cached("loop", _model_key(p), lambda: InnerLoop.design(_design_model(p)))


_DESIGN = ("method", "backend", "solver", "g", "omega_r", "taps", "grid", "q_order", "cutoff_hz")


#: Designs of a task beyond those of the design problem (38), by method:
#: ``build(params, settings, solver, loop, rod) -> (DesignProblem, DesignResult)`` with design
#: (iii)'s settings of the task, the task's inner loop and design rod. Registered by the module
#: that owns each (``robust``: :mod:`workbench.sweep.robusttask`), imported with the package.
DESIGNS: dict[str, Callable[..., tuple[Any, Any]]] = {}


def _design(p: Mapping[str, Any]):  # noqa: ANN202 - (DesignProblem, DesignResult)
    from ..design import DesignProblem, DesignSettings, solve

    method = str(p["method"])

    def build():  # noqa: ANN202
        settings = DesignSettings(
            method="proposed" if method in DESIGNS else method,
            g=float(p["g"]),
            omega_r=float(p["omega_r"]),
            taps=int(p["taps"]),
            grid=int(p["grid"]),
            q_order=int(p["q_order"]),
            cutoff_hz=float(p["cutoff_hz"]),
        )
        solver = str(p["solver"]) or None
        if method in DESIGNS:
            return DESIGNS[method](p, settings, solver, _loop(p), _rod(p))
        problem = DesignProblem.from_loop(_loop(p), settings)
        return problem, solve(problem, str(p["backend"]), solver)

    key = (_model_key(p), tuple(p[n] for n in _DESIGN))
    return _cached("design", key, build)


def _truth(p: Mapping[str, Any]):  # noqa: ANN202 - a ModalPlant
    from ..model.truth import exact_plant, midr_plant

    order, segs = int(p["truth_order"]), int(p["truth_segments"]) or int(p["segments"])
    args = (int(p["input_segment"]), int(p["output_segment"]), float(p["sample_time"]))

    def build():  # noqa: ANN202
        rod = _rod(p, "truth_")
        if order == 0:
            return exact_plant(rod, *args)
        return midr_plant(rod, order, segs, *args)

    key = (tuple(float(p["truth_" + n]) for n in _ROD), int(p["segments"]), order, segs, args)
    return _cached("truth", key, build)


# -- the groups of outputs ----------------------------------------------------------------------
def _sorted(values: np.ndarray) -> np.ndarray:
    v = np.asarray(values, dtype=complex)
    return v[np.lexsort((v.imag, v.real))]


def _model_facts(p: Mapping[str, Any]) -> dict[str, object]:
    from ..model import exact

    t0 = time.perf_counter()
    dm = _design_model(p)
    rod = dm.rod
    g = dm.full_response(MODEL_OMEGA)  # continuous model against the PDE, rad/s
    z = rod.midpoints[dm.output_segment - 1]
    ref = exact.transfer(rod, 1j * MODEL_OMEGA, dm.input_segment, z)
    rel = np.abs(g - ref) / np.abs(ref)
    poles, zeros, rhp = _sorted(dm.poles), _sorted(dm.zeros), _sorted(dm.rhp_zeros)
    seconds = dm.build_seconds + (time.perf_counter() - t0)
    return {
        "states": int(dm.full.nstates),
        "minimal_states": int(dm.continuous.nstates),
        "cancelled": len(dm.minimal.cancelled),
        "rhp_zero_count": int(rhp.size),
        "dc_gain": dm.dc_gain,
        "dc_exact": float(ref[0].real),
        "dc_rel_error": float(rel[0]),
        "max_rel_error_band": float(rel[MODEL_OMEGA <= BAND].max()),
        "max_rel_error_nyquist": float(rel.max()),
        "poles_real": poles.real.tolist(),
        "poles_imag": poles.imag.tolist(),
        "zeros_real": zeros.real.tolist(),
        "zeros_imag": zeros.imag.tolist(),
        "rhp_zeros_real": rhp.real.tolist(),
        "rhp_zeros_imag": rhp.imag.tolist(),
        "rel_error": rel.tolist(),
        "build_seconds": seconds,
    }


def _none(x: float | None) -> float:
    return float("nan") if x is None else float(x)


def _design_facts(p: Mapping[str, Any]) -> dict[str, object]:
    _, r = _design(p)
    return {
        "success": bool(r.success),
        "solver_status": str(r.status),
        "objective": _none(r.objective),
        "hinf": _none(r.hinf),
        "max_abs_L": _none(r.max_abs_L),
        "convergence_at_omega_r": _none(r.convergence_at_omega_r),
        "dual_bound": _none(r.dual_bound),
        "gap": _none(r.gap),
        "l": [] if r.l is None else np.asarray(r.l, float).tolist(),
        "solve_seconds": float(r.solve_seconds),
    }


def _loop_grid(p: Mapping[str, Any]):  # noqa: ANN202 - a LoopGrid
    from ..model.truth import LoopGrid

    freq = int(p["frequencies"])

    def build():  # noqa: ANN202
        return LoopGrid(_loop(p), np.linspace(0.0, np.pi, freq))

    return _cached("loop_grid", (_model_key(p), freq), build)


def _margin_grid(p: Mapping[str, Any]):  # noqa: ANN202 - (MarginGrid, nominal margin)
    """The design's margin grid and its margin on the design model (once per design)."""
    from ..model.truth import MarginGrid, ModalPlant

    def build():  # noqa: ANN202
        problem, r = _design(p)
        grid = MarginGrid(_loop_grid(p), problem.qfilter, r.l)
        d = _loop(p).model.siso_discrete  # the design model itself, as a modal plant
        lam, V = np.linalg.eig(np.asarray(d.A))
        res = (np.asarray(d.C)[0] @ V) * np.linalg.solve(V, np.asarray(d.B)[:, 0])
        nominal = ModalPlant(lam, res, 0.0, _loop(p).model.sample_time, "design model")
        return grid, grid.margin(nominal)[0]

    key = (_model_key(p), tuple(p[n] for n in _DESIGN), int(p["frequencies"]))
    return _cached("margin_grid", key, build)


def _margin(p: Mapping[str, Any]) -> dict[str, object]:
    _, r = _design(p)
    if r.l is None:
        nan = float("nan")
        return {"nominal_margin": nan, "margin": nan, "margin_omega": nan, "monotonic": False}
    grid, nominal_margin = _margin_grid(p)
    margin, omega = grid.margin(_truth(p))
    return {
        "nominal_margin": nominal_margin,
        "margin": margin,
        "margin_omega": omega,
        "monotonic": bool(margin < 1.0),
    }


def _held_out(p: Mapping[str, Any]) -> dict[str, object]:
    """The margin over all frequencies on the truth plant, as a held-out check computes it."""
    problem, r = _design(p)
    if r.l is None:
        return {"held_out_margin": float("nan"), "held_out_lumped": float("nan")}
    margin, lumped = held_out_margin(_loop(p), problem.qfilter, r.l, _truth(p))
    return {"held_out_margin": margin, "held_out_lumped": lumped}


def _trials(p: Mapping[str, Any]) -> dict[str, object]:
    from ..core import defaults
    from ..core.errors import PlantFault
    from ..laws import ConvergenceError
    from ..plants import make_plant
    from ..runner.trials import Trial, TrialRun, TrialSettings, run_trials
    from ..signals.disturbances import DisturbanceSettings
    from ..signals.reference import default_reference

    k = int(p["trials"])
    problem, r = _design(p)
    if k == 0 or r.l is None:
        return {
            "trials_to_threshold": float("nan"),
            "final_rms": float("nan"),
            "trials_completed": 0,
            "trials_stop": "" if k == 0 else "not run: the design gave no learning filter",
        }
    ts = float(p["sample_time"])
    plant = make_plant(
        str(p["plant"]),
        rod=_rod(p, "truth_"),
        sample_time=ts,
        order=int(p["order"]),
        input_segment=int(p["input_segment"]),
        output_segment=int(p["output_segment"]),
    )
    settings = TrialSettings(trials=k)
    done: list[Trial] = []  # the completed trials, kept if a later one stops
    stop = ""
    try:
        run_trials(
            plant,
            _loop(p),
            problem.qfilter,
            r.learning_filter,
            default_reference(defaults.TRIAL_SAMPLES, ts),
            DisturbanceSettings(noise_std=float(p["noise"]), seed=int(p["seed"])),
            settings,
            progress=lambda trial, total: done.append(trial),
        )
    except PlantFault as exc:  # an interlock or a plant fault: the trials stop, the task not
        text = " ".join(str(exc).split())
        stop = f"trial {len(done) + 1}: {type(exc).__name__}: {text}"[:500]
    except ConvergenceError as exc:  # the law refuses L before trial 1: a result, not a crash
        stop = f"not run: {' '.join(str(exc).split())}"[:500]
    run = TrialRun(str(p["plant"]), settings, done)
    first = run.trials_to_threshold
    rms = run.metric("rms")
    return {
        "rms": rms.tolist(),
        "rms_measured": run.metric("rms_measured").tolist(),
        "max_abs_u": run.metric("max_abs_u").tolist(),
        "trials_to_threshold": float("nan") if first is None else float(first),
        "final_rms": float(rms[-1]) if len(done) == k else float("nan"),
        "trials_completed": len(done),
        "trials_stop": stop,
    }


_GROUPS: dict[str, Callable[[Mapping[str, Any]], dict[str, object]]] = {
    "model": _model_facts,
    "design": _design_facts,
    "margin": _margin,
    "held_out": _held_out,
    "trials": _trials,
}


def run_task(params: Mapping[str, Any], compute: tuple[str, ...]) -> dict[str, object]:
    """Compute the groups ``compute`` of one task.

    Parameters
    ----------
    params : mapping
        A complete parameter set (:data:`workbench.sweep.params.PARAMS`), SI units.
    compute : tuple of str
        Groups of :data:`workbench.sweep.outputs.GROUPS`.

    Returns
    -------
    dict
        Output name -> number, string or list of numbers
        (:data:`workbench.sweep.outputs.OUTPUTS`), ``seconds``, the task's wall time,
        and ``cpu_seconds``, the CPU time of the thread that ran it.
        A failure raises; the executor records it with the task.
    """
    limit_threads()
    t0, c0 = time.perf_counter(), time.thread_time()
    out: dict[str, object] = {}
    for group in compute:
        out.update(_GROUPS[group](params))
    out["seconds"] = time.perf_counter() - t0
    out["cpu_seconds"] = time.thread_time() - c0
    return out
