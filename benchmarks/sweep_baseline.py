"""The task function of a study as it was before issue 20 (commit 7ff9183), kept as a baseline.

``bench_sweep.py`` runs a subset of ``studies/robustness.toml`` through the local
pool twice in the same run: with today's :func:`workbench.sweep.task.run_task` and
with :func:`run_task` here, whose margin is computed as it was then: both margins
of every task (the design model's and the truth plant's) on the whole dense grid,
the loop's terms, Q and L evaluated again for each, each mode of the plant adding
temporaries of the grid's size. The models, the loop, the design and the truth
plant come from the same per-process caches as today's (they did then too), the
trials are today's. Not a benchmark itself (``run_all.py`` runs ``bench_*.py``).
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from typing import Any

import numpy as np

from workbench.model.truth import ModalPlant, _bilinear
from workbench.sweep import task

__all__ = ["run_task", "COMMIT"]

#: The commit whose margin this is.
COMMIT = "7ff9183cde0031e76fa6fac2d8720e6c1f7727d0"


def _response(plant: ModalPlant, omega: np.ndarray) -> np.ndarray:
    q = np.exp(1j * np.atleast_1d(np.asarray(omega, dtype=float)))
    out = plant.delay_gain / q
    for g, p in zip(plant.gains, plant.poles, strict=True):
        out = out + g / (q - p)
    return out


def _loop_response(loop: Any, plant: np.ndarray, omega: np.ndarray) -> np.ndarray:
    A, B, C = loop.A, loop.B, loop.C
    Ks, KL, N = loop.Ks, loop.KL, float(loop.N)
    n = A.shape[0]
    KL1, KL2 = KL[:n], float(KL[n, 0])
    F = A - B @ Ks - KL1 @ C
    q = np.exp(1j * np.atleast_1d(np.asarray(omega, dtype=float)))
    m = _bilinear(F, np.vstack([Ks, C]), np.hstack([B, KL1]), q)
    ks_b, ks_kl, c_b, c_kl = m[0, 0], m[0, 1], m[1, 0], m[1, 1]
    g = np.asarray(plant, dtype=complex)
    d = q - 1.0
    num = g * N * (d * (1.0 - ks_b) + KL2 * c_b)
    den = d * (1.0 + g * ks_kl) + g * KL2 * (1.0 - c_kl)
    return num / den


def _convergence_margin(
    loop: Any, qfilter: Any, coefficients: np.ndarray, plant: ModalPlant, frequencies: int
) -> tuple[float, float]:
    omega = np.linspace(0.0, np.pi, frequencies)
    P = _loop_response(loop, _response(plant, omega), omega)
    taps = np.asarray(coefficients, dtype=float)
    z = np.exp(1j * omega)
    L = np.zeros_like(z)
    for lj in taps[::-1]:
        L = z * (lj + L)
    value = np.abs(qfilter.response(omega) * (1.0 - P * L))
    k = int(np.argmax(value))
    return float(value[k]), float(omega[k])


def _margin(p: Mapping[str, Any]) -> dict[str, object]:
    problem, r = task._design(p)
    if r.l is None:
        nan = float("nan")
        return {"nominal_margin": nan, "margin": nan, "margin_omega": nan, "monotonic": False}
    loop = task._loop(p)
    freq = int(p["frequencies"])
    d = loop.model.siso_discrete
    lam, V = np.linalg.eig(np.asarray(d.A))
    res = (np.asarray(d.C)[0] @ V) * np.linalg.solve(V, np.asarray(d.B)[:, 0])
    nominal = ModalPlant(lam, res, 0.0, loop.model.sample_time, "design model")
    nominal_margin, _ = _convergence_margin(loop, problem.qfilter, r.l, nominal, freq)
    margin, omega = _convergence_margin(loop, problem.qfilter, r.l, task._truth(p), freq)
    return {
        "nominal_margin": nominal_margin,
        "margin": margin,
        "margin_omega": omega,
        "monotonic": bool(margin < 1.0),
    }


def run_task(params: Mapping[str, Any], compute: tuple[str, ...]) -> dict[str, object]:
    """:func:`workbench.sweep.task.run_task` with the margin of commit :data:`COMMIT`."""
    task.limit_threads()
    t0, c0 = time.perf_counter(), time.thread_time()
    out: dict[str, object] = {}
    for group in compute:
        out.update(_margin(params) if group == "margin" else task._GROUPS[group](params))
    out["seconds"] = time.perf_counter() - t0
    out["cpu_seconds"] = time.thread_time() - c0
    return out
