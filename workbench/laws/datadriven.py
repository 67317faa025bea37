"""Data-driven ILC: P_wy estimated from the trials themselves, then L designed by (38).

No model of the plant is used. Trial 1 runs with ``v = 0``; the next
``excite_trials`` trials add a seeded random binary excitation (amplitude
``amplitude``, K, held for ``hold`` samples) to v. Since every trial starts
from the same state, the difference of two consecutive trials cancels the
response to the reference: ``-(e_{k+1} - e_k) = G (v_{k+1} - v_k) + noise``,
with G the trial's lifted P_wy. Its impulse response is expanded in
``basis`` discrete Laguerre functions with pole ``pole`` (delayed one sample:
P_wy is strictly proper), a basis suited to the slow, well-damped thermal
loop; the coefficients are estimated by least squares over every consecutive
pair seen so far, with the covariance ``sigma^2 (Psi^T Psi)^-1`` (sigma from
the residuals), which gives the estimate's frequency response and its
standard deviation. L is then designed by (38) (:mod:`workbench.design`, design (iii))
on the estimate, and made robust to it: the update is ``Q(v + a L e)`` with
the largest ``a`` in (0, 1] for which ``|Q| (|1 - a P L| + a r |L|) <= 1``
on the grid, r = ``confidence`` standard deviations. The law keeps the
trials it has seen: a resumed run starts its identification again.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING

import numpy as np

from ..errors import RunFailure
from .base import LawContext, Param, check_params

if TYPE_CHECKING:
    from ..learning import LearningFilter
    from ..qfilter import QFilter

__all__ = ["DataDrivenLaw"]


class DataDrivenLaw:
    """Identify P_wy from excitation trials, design L by (38) on it, learn robustly.

    Parameters
    ----------
    context : LawContext
        Only the trial length and the sample time (``context.loop.model``) are used.
    params : mapping, optional
        ``excite_trials`` (integer in [1, 10], default 2), ``amplitude`` (K, in
        (0, 10], default 2), ``hold`` (samples, integer in [1, 100], default
        10), ``basis`` (Laguerre functions, integer in [1, 60], default 12),
        ``pole`` (their pole, 1, in (0, 1), default 0.98), ``confidence``
        (standard deviations of the uncertainty radius, in [0, 10], default 2),
        ``gamma_max`` (the bound of (38) on the estimate, in (0, 1], default
        1), ``seed`` (integer in [0, 2^31), default 0).

    Attributes
    ----------
    markov : ndarray or None
        The estimated Markov parameters of P_wy (after the identification).
    """

    name = "data-driven"
    needs = ("v", "e_measured")
    PARAMS = {
        "excite_trials": Param(2, 1, 10, "trials", "excitation trials after trial 1", integer=True),
        "amplitude": Param(2.0, 0.0, 10.0, "K", "excitation amplitude", low_open=True),
        "hold": Param(10, 1, 100, "samples", "samples each excitation level is held", integer=True),
        "basis": Param(12, 1, 60, "1", "Laguerre functions of the estimate", integer=True),
        "pole": Param(
            0.98, 0.0, 1.0, "1", "pole of the Laguerre functions", low_open=True, high_open=True
        ),
        "confidence": Param(2.0, 0.0, 10.0, "1", "std devs of the uncertainty radius"),
        "gamma_max": Param(
            1.0, 0.0, 1.0, "1", "bound on |Q(1 - P L)| of (38) on the estimate", low_open=True
        ),
        "seed": Param(0, 0, 2**31 - 1, "1", "seed of the excitation", integer=True),
    }

    def __init__(self, context: LawContext, params: Mapping[str, object] | None = None) -> None:
        self.params = check_params(self.name, self.PARAMS, params or {})
        self.p = context.samples
        self.ts = float(context.loop.model.sample_time)
        self.taps = self.p
        self.basis = self._laguerre(int(self.params["basis"]), float(self.params["pole"]))
        self.history: list[tuple[np.ndarray, np.ndarray]] = []
        self.markov: np.ndarray | None = None
        self.std: np.ndarray | None = None
        self.scale: float | None = None
        self.qfilter: QFilter | None = None
        self.learning: LearningFilter | None = None
        self._cov: np.ndarray | None = None
        self._theta: np.ndarray | None = None

    def excitation(self, i: int) -> np.ndarray:
        """The excitation added after trial ``i`` (K): random binary levels, held."""
        rng = np.random.default_rng([int(self.params["seed"]), i])
        hold = int(self.params["hold"])
        levels = rng.choice([-1.0, 1.0], size=-(-self.p // hold))
        return float(self.params["amplitude"]) * np.repeat(levels, hold)[: self.p]

    def response(self, omega: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The estimate of P_wy at ``omega`` (rad/sample) and its standard deviation."""
        if self._theta is None or self._cov is None:
            raise RunFailure("data-driven ILC: no estimate yet")
        f = np.exp(-1j * np.multiply.outer(np.asarray(omega, float), np.arange(self.taps)))
        fb = f @ self.basis  # the Laguerre functions' responses, (grid, basis)
        var = np.einsum("ij,jk,ik->i", fb, self._cov, fb.conj()).real
        return fb @ self._theta, np.sqrt(np.maximum(var, 0.0))

    def _laguerre(self, n: int, a: float) -> np.ndarray:
        """The first n discrete Laguerre functions with pole a, delayed a sample, shape (P, n)."""
        from scipy.signal import lfilter

        out = np.zeros((self.p, n))
        x = np.zeros(self.p)
        x[1 if self.p > 1 else 0] = 1.0
        x = lfilter([np.sqrt(1 - a * a)], [1.0, -a], x)
        for k in range(n):
            out[:, k] = x
            x = lfilter([-a, 1.0], [1.0, -a], x)
        return out

    def _identify(self) -> None:
        from scipy.signal import fftconvolve

        pairs = list(zip(self.history, self.history[1:], strict=False))
        nb = self.basis.shape[1]
        # The ambient drifts by the same amount from one trial to the next: every pair
        # holds the same unknown response to it, modelled by the step responses of the
        # first four Laguerre functions (shared columns; the pairs' v-differences differ).
        drift = np.cumsum(self.basis[:, :4], axis=0)
        rows, rhs = [], []
        for (v0, e0), (v1, e1) in pairs:
            regress = fftconvolve((v1 - v0)[:, None], self.basis, axes=0)[: self.p]
            rows.append(np.hstack([regress, drift]))
            rhs.append(-(e1 - e0))
        psi, y = np.vstack(rows), np.concatenate(rhs)
        theta, *_ = np.linalg.lstsq(psi, y, rcond=None)
        res = y - psi @ theta
        sigma2 = float(res @ res) / max(y.size - theta.size, 1)
        self._cov = sigma2 * np.linalg.inv(psi.T @ psi)[:nb, :nb]  # of the coefficients
        self._theta = theta[:nb]
        self.markov = self.basis @ self._theta

    def _design(self) -> None:
        from ..design import DesignProblem, DesignSettings, solve

        def pwy(omega: np.ndarray) -> np.ndarray:
            return self.response(np.asarray(omega, float))[0]

        settings = DesignSettings(method="proposed", gamma_max=float(self.params["gamma_max"]))
        problem = DesignProblem(pwy, settings, sample_time=self.ts)
        result = solve(problem, "cvxpy")
        if not result.success:
            raise RunFailure(
                f"data-driven ILC: the design on the estimate failed ({result.status})"
            )
        self.qfilter, self.learning = problem.qfilter, result.learning_filter
        omega = problem.omega
        p_hat, std = self.response(omega)
        q = np.abs(problem.Q)
        lw = self.learning.response(omega)
        r = float(self.params["confidence"]) * std
        for a in np.linspace(1.0, 0.05, 20):
            if np.max(q * (np.abs(1 - a * p_hat * lw) + a * r * np.abs(lw))) <= 1.0 + 1e-6:
                self.scale = float(a)
                break
        else:
            raise RunFailure("data-driven ILC: the estimate is too uncertain for a robust L")
        self.std = std

    def next_input(self, signals: Mapping[str, np.ndarray]) -> np.ndarray:
        """v plus an excitation while identifying, then ``Q(v + a L e)``, K."""
        v = np.asarray(signals["v"], float)
        e = np.asarray(signals["e_measured"], float)
        n_exc = int(self.params["excite_trials"])
        if self.learning is None:
            self.history.append((v.copy(), e.copy()))
            k = len(self.history)
            if k <= n_exc:
                return v + self.excitation(k)
            self._identify()
            self._design()
        assert self.qfilter is not None and self.learning is not None and self.scale is not None
        return self.qfilter.apply(v + self.scale * self.learning.apply(e))

    def describe(self) -> dict[str, object]:
        """Name and parameters."""
        return {"name": self.name, "params": dict(self.params)}
