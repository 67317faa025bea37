"""Data-driven ILC: P_wy estimated from the trials, L designed by a robust (38) on it.

No model of the plant is used (only the trial length and the sample time).

**Excitation.** Trial 1 runs with ``v = 0``; each of the next
``excite_trials`` trials runs with its own seeded random binary excitation
(amplitude ``amplitude``, K, each level held ``hold`` samples) as v, so no
trial's v exceeds the amplitude.

**Estimate.** Every trial starts from the same state, so the difference of two
consecutive trials cancels the response to the reference and to any
disturbance that repeats: ``-(e_{j+1} - e_j) = G (v_{j+1} - v_j) + n_j``, G
the trial's lifted (lower-triangular Toeplitz) P_wy. Its impulse response is
expanded in ``basis`` discrete Laguerre functions with pole ``pole`` (delayed
one sample: P_wy is strictly proper), and the coefficients are estimated by
least squares over every usable pair of consecutive trials seen so far
(the excitation pairs first, then the natural data of the learning trials):

* the ambient drift adds the same response to every pair: it is estimated
  with them (the step responses of the first four Laguerre functions, shared);
* a pair is cut at its first sample where either trial hit an actuator limit
  (``u != u_demand``): G is causal, so the samples before it are exact;
* a new pair is first checked against the estimate of the pairs before it:
  when its residual RMS is above ``outlier`` times what the estimate allows
  (the pairs' noise and the prediction's own variance) and above 5 % of the
  RMS of its predicted response, it is left out for good (a disturbance that
  does not repeat, as the Peltier disturbance switched on between two trials).

**Uncertainty.** ``W(w)`` bounds ``|P - P_hat|``: the noise part is the
standard deviation of ``P_hat`` from the covariance ``sigma^2 (Psi^T Psi)^-1``
(sigma from the residuals), the bias part a model-error model (Ljung's):
the residuals are regressed on ``error_basis`` Laguerre functions with pole
``error_pole`` of the same input differences, giving the unmodelled dynamics
``E_hat`` and their standard deviation. ``W = |E_hat| + confidence *
sqrt(std_P^2 + std_E^2)``.

**Design.** L is the solution of the robust counterpart of (38) on the
estimate (:mod:`workbench.laws._robust`): minimise ``gamma`` (plus the
worst-case convergence term at ``omega_r``) with
``|Q(1 - P_hat L)| + |Q| W |L| <= gamma <= gamma_max`` and ``|L| <= g`` on a
:class:`workbench.design.DesignProblem` (its Q-filter, taps, grid matrices)
whose grid is 300 frequencies up to 5 Q cutoffs and 200 beyond; the bound
``gamma`` of the design is then measured on 20,000 uniform frequencies.
For every P within the bound, ``|Q(1 - P L)| <= gamma``: monotonic convergence.
The update is ``v_{k+1} = Q(v_k + L e_k)``. A design with ``gamma >= gamma_max``
(an estimate too uncertain, e.g. from trials too short to see the DC gain) is
not used: the law keeps its L, or before the first runs another excitation
trial and estimates again.

**Re-estimation.** After every learning trial the new pair joins the
estimate. L is redesigned when the estimate changed enough: when the current
L's worst case under the new estimate reaches ``gamma_max``, or when the
Q-weighted change ``max_w |Q|(|P_new - P_used| + |W_new - W_used|)`` exceeds
``redesign_tol`` times ``max_w |Q| |P_used|``. :attr:`DataDrivenLaw.log`
records each update (pairs used and left out, the change, whether it
redesigned, gamma).

**Resume.** The law's state is a function of the trials it has seen:
:meth:`DataDrivenLaw.restore` rebuilds it from a run folder's trials
(deterministically, the same floating-point operations), so a resumed run
gives the same next input as an uninterrupted one.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING

import numpy as np

from .. import defaults
from ..errors import RunFailure
from ._convergence import Convergence
from ._robust import robust_design, worst_case
from .base import LawContext, Param, check_params

if TYPE_CHECKING:
    from ..design import DesignProblem
    from ..learning import LearningFilter
    from ..qfilter import QFilter

__all__ = ["DataDrivenLaw", "laguerre", "laguerre_response"]

#: Laguerre functions of the ambient drift's response (shared by all pairs).
_DRIFT_FUNCTIONS = 4
#: Design grid: frequencies in Q's pass band (up to 5 cutoffs) and beyond it.
_GRID_PASS, _GRID_STOP = 300, 200
#: The dense uniform grid on which the robust bound of a design is measured.
_GRID_CHECK = 20_000
#: A pair whose residual RMS is below this fraction of its predicted response is kept
#: whatever the other pairs' residuals (without noise, the residuals are model error).
_MODEL_ERROR = 0.05


def laguerre(samples: int, n: int, a: float) -> np.ndarray:
    """The first ``n`` discrete Laguerre functions with pole ``a``, delayed a sample, (P, n)."""
    from scipy.signal import lfilter

    out = np.zeros((samples, n))
    x = np.zeros(samples)
    x[1 if samples > 1 else 0] = 1.0
    x = lfilter([np.sqrt(1 - a * a)], [1.0, -a], x)
    for k in range(n):
        out[:, k] = x
        x = lfilter([-a, 1.0], [1.0, -a], x)
    return out


def laguerre_response(omega: np.ndarray, n: int, a: float) -> np.ndarray:
    """Their frequency responses at ``omega`` (rad/sample), (grid, n), in closed form.

    ``z^-1 sqrt(1 - a^2) / (1 - a z^-1) ((z^-1 - a) / (1 - a z^-1))^k``: the
    infinite-horizon functions (the trial's truncation differs by ``a^P``).
    """
    zi = np.exp(-1j * np.asarray(omega, float))
    first = zi * np.sqrt(1 - a * a) / (1 - a * zi)
    allpass = (zi - a) / (1 - a * zi)
    return first[:, None] * allpass[:, None] ** np.arange(n)


class _Fit:
    """A least-squares fit ``y = Psi theta`` over stacked trial pairs, and its covariance.

    ``sizes`` are the rows of each pair and ``chained[i]`` says whether pair i+1
    shares its first trial with pair i (the second trial of pair i): their
    noises are then correlated, ``cov(n_i, n_{i+1}) = -sigma^2`` sample by
    sample, each pair's own variance ``2 sigma^2`` (sigma: the measurement
    noise of one trial, from the residuals). The covariance of ``theta`` is the
    sandwich ``G^-1 Psi^T Sigma Psi G^-1`` (G = Psi^T Psi) with that Sigma;
    only its first ``nb`` coefficients are kept.
    """

    def __init__(
        self,
        psi: np.ndarray,
        y: np.ndarray,
        nb: int,
        sizes: Sequence[int] | None = None,
        chained: Sequence[bool] | None = None,
    ) -> None:
        theta, *_ = np.linalg.lstsq(psi, y, rcond=None)
        self.residual = y - psi @ theta
        dof = max(y.size - theta.size, 1)
        self.sigma2 = float(self.residual @ self.residual) / dof  # of a pair: 2 sigma^2
        gram_inv = np.linalg.pinv(psi.T @ psi)
        meat = psi.T @ psi
        if sizes is not None and chained is not None and any(chained):
            starts = np.concatenate([[0], np.cumsum(sizes)])
            for i, linked in enumerate(chained):
                if linked:
                    n = min(sizes[i], sizes[i + 1])
                    a = psi[starts[i] : starts[i] + n]
                    b = psi[starts[i + 1] : starts[i + 1] + n]
                    cross = -0.5 * (a.T @ b)  # -sigma^2 against the pair variance 2 sigma^2
                    meat = meat + cross + cross.T
        self.theta_full = theta
        self.cov_full = self.sigma2 * gram_inv @ meat @ gram_inv
        self.theta = theta[:nb]
        self.cov = self.cov_full[:nb, :nb]

    def response(self, fb: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Value and standard deviation at the basis responses ``fb`` (grid, nb)."""
        var = np.einsum("ij,jk,ik->i", fb, self.cov, fb.conj()).real
        return fb @ self.theta, np.sqrt(np.maximum(var, 0.0))


def _significant(fit: _Fit, efit: _Fit, extra: int, level: float) -> bool:
    """Whether the model-error model explains a significant part of the residuals (F-test)."""
    from scipy.stats import f as fisher

    n = fit.residual.size
    rss0 = float(fit.residual @ fit.residual)
    rss1 = float(efit.residual @ efit.residual)
    dof = max(n - extra, 1)
    if rss1 <= 0.0:
        return rss0 > 0.0
    stat = (rss0 - rss1) / extra / (rss1 / dof)
    return bool(fisher.sf(stat, extra, dof) < level)


class DataDrivenLaw:
    """Identify P_wy from the trials, design L by a robust (38) on it, re-estimate as it learns.

    Parameters
    ----------
    context : LawContext
        Only the trial length and the sample time (``context.loop.model``) are used.
    params : mapping, optional
        See :attr:`PARAMS` (``workbench simulate --law data-driven --law-param KEY=VALUE``).

    Attributes
    ----------
    markov : ndarray or None
        The estimated Markov parameters of P_wy (after the identification), K/K.
    learning : LearningFilter or None
        The L in use.
    gamma : float or None
        Its guaranteed worst-case ``max |Q(1 - P L)|`` over the uncertainty set.
    log : list of dict
        One entry per estimate: ``trial``, ``pairs``, ``left_out``, ``change``,
        ``attempted`` (the redesign rule fired), ``redesigned`` (a new L is in
        use), ``gamma`` (of the L in use), ``current`` (the worst case of the L
        that was in use, under the new estimate).
    convergence : Convergence
        The robust bound of the L in use (pending before the first design).
    """

    name = "data-driven"
    needs = ("v", "e_measured", "u", "u_demand")
    uses: tuple[str, ...] = ()
    PARAMS = {
        "excite_trials": Param(2, 1, 10, "trials", "excitation trials after trial 1", integer=True),
        "amplitude": Param(2.0, 0.0, 10.0, "K", "excitation amplitude", low_open=True),
        "hold": Param(10, 1, 100, "samples", "samples each excitation level is held", integer=True),
        "basis": Param(12, 1, 60, "1", "Laguerre functions of the estimate", integer=True),
        "pole": Param(
            0.98, 0.0, 1.0, "1", "pole of the Laguerre functions", low_open=True, high_open=True
        ),
        "error_basis": Param(
            24, 0, 120, "1", "Laguerre functions of the model-error model (0: none)", integer=True
        ),
        "error_pole": Param(
            0.9, 0.0, 1.0, "1", "pole of the model-error model", low_open=True, high_open=True
        ),
        "error_level": Param(
            0.01,
            0.0,
            1.0,
            "1",
            "significance level of the model-error model's F-test",
            high_open=True,
        ),
        "confidence": Param(3.0, 0.0, 10.0, "1", "std devs in the uncertainty bound W"),
        "outlier": Param(
            1.2, 1.0, 1e3, "1", "residual RMS ratio at which a pair is left out", low_open=True
        ),
        "g": Param(defaults.DESIGN_G, 0.0, 1e4, "1", "bound on |L| of (38)", low_open=True),
        "taps": Param(30, 1, defaults.MAX_LEARNING_TAPS, "1", "taps of L", integer=True),
        "gamma_max": Param(
            1.0, 0.0, 1.0, "1", "bound on the worst-case |Q(1 - P L)|", low_open=True
        ),
        "redesign_tol": Param(
            0.05, 0.0, 10.0, "1", "relative change of the estimate that redesigns L"
        ),
        "seed": Param(0, 0, 2**31 - 1, "1", "seed of the excitation", integer=True),
    }

    def __init__(self, context: LawContext, params: Mapping[str, object] | None = None) -> None:
        self.params = check_params(self.name, self.PARAMS, params or {})
        self.p = context.samples
        self.ts = float(context.loop.model.sample_time)
        self.basis = laguerre(self.p, int(self.params["basis"]), float(self.params["pole"]))
        ne = int(self.params["error_basis"])
        self.error_basis = laguerre(self.p, ne, float(self.params["error_pole"])) if ne else None
        self.drift = np.cumsum(self.basis[:, :_DRIFT_FUNCTIONS], axis=0)
        self._problem: DesignProblem | None = None
        self.reset()

    def reset(self) -> None:
        """Forget every trial (as built)."""
        self.history: list[tuple[np.ndarray, np.ndarray, int]] = []  # v, e, samples unsaturated
        self._regressors: list[tuple[np.ndarray, np.ndarray | None]] = []
        self.markov: np.ndarray | None = None
        self.qfilter: QFilter | None = None
        self.learning: LearningFilter | None = None
        self.gamma: float | None = None
        self.log: list[dict[str, object]] = []
        self.left_out: list[int] = []  # pairs found inconsistent, by their first trial
        self.checks: list[dict[str, float]] = []  # the consistency checks of new pairs
        self._verdict: dict[int, bool] = {}  # pair j (trials j+1, j+2) used or not
        self.failed_designs = 0  # designs without a guarantee (the estimate too uncertain)
        self._fit: _Fit | None = None
        self._efit: _Fit | None = None
        self._used: tuple[np.ndarray, np.ndarray] | None = None  # P_hat, W of the design

    # -- the signals ---------------------------------------------------------------------------

    def excitation(self, i: int) -> np.ndarray:
        """The excitation added after trial ``i`` (K): random binary levels, held."""
        rng = np.random.default_rng([int(self.params["seed"]), i])
        hold = int(self.params["hold"])
        levels = rng.choice([-1.0, 1.0], size=-(-self.p // hold))
        return float(self.params["amplitude"]) * np.repeat(levels, hold)[: self.p]

    @staticmethod
    def _unsaturated(u: np.ndarray, u_demand: np.ndarray) -> int:
        """Samples before the first one at which the actuator limits acted."""
        hit = np.flatnonzero(np.abs(np.asarray(u, float) - np.asarray(u_demand, float)) > 1e-9)
        return int(hit[0]) if hit.size else len(u)

    # -- the estimate --------------------------------------------------------------------------

    def response(self, omega: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The estimate of P_wy at ``omega`` (rad/sample) and its standard deviation (noise)."""
        if self._fit is None:
            raise RunFailure("data-driven ILC: no estimate yet")
        fb = laguerre_response(omega, self.basis.shape[1], float(self.params["pole"]))
        return self._fit.response(fb)

    def uncertainty(self, omega: np.ndarray) -> np.ndarray:
        """``W(omega)``, the bound on ``|P - P_hat|`` (see the module notes), >= 0."""
        _, std = self.response(omega)
        if self._efit is None or self.error_basis is None:
            return float(self.params["confidence"]) * std
        ne, pole = self.error_basis.shape[1], float(self.params["error_pole"])
        fe = laguerre_response(omega, ne, pole)
        e_hat, std_e = self._efit.response(fe)
        conf = float(self.params["confidence"])
        return np.abs(e_hat) + conf * np.sqrt(std**2 + std_e**2)

    def _pair_regressors(self, j: int) -> None:
        """The regressors of the pair (j, j+1) of the history, computed once."""
        from scipy.signal import fftconvolve

        (v0, _, _), (v1, _, _) = self.history[j], self.history[j + 1]
        dv = (v1 - v0)[:, None]
        x = fftconvolve(dv, self.basis, axes=0)[: self.p]
        xe = None
        if self.error_basis is not None:
            xe = fftconvolve(dv, self.error_basis, axes=0)[: self.p]
        self._regressors.append((x, xe))

    def _stack(self, pairs: Sequence[int]) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[int]]:
        rows, rhs, err_rows, sizes = [], [], [], []
        for j in pairs:
            (_, e0, n0), (_, e1, n1) = self.history[j], self.history[j + 1]
            n = min(n0, n1)
            x, xe = self._regressors[j]
            rows.append(np.hstack([x[:n], self.drift[:n]]))
            rhs.append(-(e1 - e0)[:n])
            if xe is not None:
                err_rows.append(xe[:n])
            sizes.append(n)
        err = np.vstack(err_rows) if err_rows else np.zeros((0, 0))
        return np.vstack(rows), np.concatenate(rhs), err, sizes

    def _identify(self) -> bool:
        """Fit the pairs accepted so far (a new one checked first); False when none is usable."""
        nb = self.basis.shape[1]
        need = nb + _DRIFT_FUNCTIONS
        for j in range(len(self.history) - 1):
            if j in self._verdict:
                continue
            usable = min(self.history[j][2], self.history[j + 1][2]) > need
            if not usable:
                self._verdict[j] = False
            elif self._fit is None:
                self._verdict[j] = True  # nothing to check it against yet
            else:
                self._verdict[j] = self._consistent(j)
                if not self._verdict[j]:
                    self.left_out.append(j + 1)
        keep = [j for j, ok in sorted(self._verdict.items()) if ok]
        if not keep:
            return False
        psi, y, err, sizes = self._stack(keep)
        chained = [b == a + 1 for a, b in zip(keep, keep[1:], strict=False)]
        self._fit = _Fit(psi, y, nb, sizes, chained)
        self._efit = None
        if self.error_basis is not None and err.shape[0] > 2 * err.shape[1]:
            efit = _Fit(err, self._fit.residual, err.shape[1], sizes, chained)
            if _significant(self._fit, efit, err.shape[1], float(self.params["error_level"])):
                self._efit = efit
        self.markov = self.basis @ self._fit.theta
        return True

    def _consistent(self, j: int) -> bool:
        """Whether pair j is explained by the current estimate (before it joins the fit).

        Its residual under the estimate (with the shared drift response) is compared
        with what the estimate allows: the pairs' noise variance plus the variance of
        the prediction. Inconsistent: RMS above ``outlier`` times that and above 5 %
        of the predicted response's RMS.
        """
        fit = self._fit
        assert fit is not None
        psi, y, _, _ = self._stack([j])
        pred = psi @ fit.theta_full
        res = y - pred
        var_pred = np.einsum("ij,jk,ik->i", psi, fit.cov_full, psi)
        allowed = np.sqrt(fit.sigma2 + float(np.mean(np.maximum(var_pred, 0.0))))
        rms = float(np.sqrt(np.mean(res**2)))
        size = float(np.sqrt(np.mean((psi[:, : self.basis.shape[1]] @ fit.theta) ** 2)))
        self.checks.append({"pair": j + 1, "rms": rms, "allowed": allowed, "response": size})
        return rms <= float(self.params["outlier"]) * allowed or rms <= _MODEL_ERROR * size

    # -- the design ----------------------------------------------------------------------------

    def _design_problem(self) -> DesignProblem:
        from ..design import DesignProblem, DesignSettings

        settings = DesignSettings(
            method="proposed",
            g=float(self.params["g"]),
            taps=int(self.params["taps"]),
            gamma_max=float(self.params["gamma_max"]),
        )

        def pwy(omega: np.ndarray) -> np.ndarray:
            return self.response(np.asarray(omega, float))[0]

        problem = DesignProblem(pwy, settings, sample_time=self.ts)
        # where Q passes (up to 5 cutoffs, Q there ~ 2e-3) the robust constraint binds:
        # dense there; beyond, only |L| <= g matters (L has s taps: smooth on 2 pi / s)
        edge = min(5.0 * problem.qfilter.cutoff_rad_per_sample, np.pi / 2)
        low = np.linspace(0.0, edge, _GRID_PASS)
        high = np.linspace(edge, np.pi, _GRID_STOP + 1)[1:]
        return problem.on_frequencies(np.r_[low, high])

    def _design(self) -> None:
        """Design L robust to the estimate; without a guarantee (``gamma >= gamma_max``),
        keep the L in use (None before the first: the law then excites again)."""
        problem = self._design_problem()
        radius = self.uncertainty(problem.omega)
        radius_r = float(self.uncertainty(np.array([problem.settings.omega_r]))[0])
        result = robust_design(problem, radius, radius_r)
        gamma = None if result is None else self._dense_gamma(problem, result.learning)
        if result is None or gamma is None or not gamma < problem.settings.gamma_max:
            self.failed_designs += 1
            return
        self._problem = problem
        self.qfilter, self.learning, self.gamma = problem.qfilter, result.learning, gamma
        self._used = (problem.P, radius)

    def _dense_gamma(self, problem: DesignProblem, learning: LearningFilter) -> float:
        """The worst case of ``learning`` on a dense uniform grid (``|L| <= g`` is, as in
        (38), a constraint on the design grid only)."""
        omega = np.linspace(0.0, np.pi, _GRID_CHECK)
        lw = learning.response(omega)
        q = problem.qfilter.response(omega)
        p_hat = self.response(omega)[0]
        return float(np.max(worst_case(q, p_hat, self.uncertainty(omega), lw)))

    def _update(self, trial: int) -> None:
        """Re-estimate with the newest pair; redesign when the estimate changed enough."""
        if not self._identify():
            return
        entry: dict[str, object] = {
            "trial": trial,
            "pairs": int(sum(self._verdict.values())),
            "left_out": list(self.left_out),
        }
        if self.learning is None or self._used is None or self._problem is None:
            self._design()
            found = self.learning is not None
            entry.update(change=None, attempted=True, redesigned=found, gamma=self.gamma)
            self.log.append(entry)
            return
        omega, q = self._problem.omega, np.abs(self._problem.Q)
        p_new = self.response(omega)[0]
        w_new = self.uncertainty(omega)
        p_old, w_old = self._used
        scale = float(np.max(q * np.abs(p_old)))
        change = float(np.max(q * (np.abs(p_new - p_old) + np.abs(w_new - w_old)))) / scale
        lw = self.learning.response(omega)
        current = float(np.max(worst_case(q, p_new, w_new, lw)))
        redesign = change > float(self.params["redesign_tol"]) or current >= float(
            self.params["gamma_max"]
        )
        before = self.learning
        if redesign:
            self._design()  # keeps the L in use when the new one has no guarantee
        entry.update(
            change=change,
            attempted=redesign,
            redesigned=self.learning is not before,
            gamma=self.gamma,
            current=current,
        )
        self.log.append(entry)

    # -- the law -------------------------------------------------------------------------------

    def next_input(self, signals: Mapping[str, np.ndarray]) -> np.ndarray:
        """v plus an excitation while identifying, then ``Q(v + L e)``, K."""
        v = np.asarray(signals["v"], float)
        e = np.asarray(signals["e_measured"], float)
        n = self._unsaturated(signals["u"], signals["u_demand"])
        self.history.append((v.copy(), e.copy(), n))
        if len(self.history) > 1:
            self._pair_regressors(len(self.history) - 2)
        k = len(self.history)
        start = self.history[0][0]  # the first trial's input (0 in a run from scratch)
        if k <= int(self.params["excite_trials"]):
            return start + self.excitation(k)
        self._update(k)
        if self.learning is None:  # nothing usable yet, or too uncertain for a robust L: excite
            return start + self.excitation(k)
        assert self.qfilter is not None
        return self.qfilter.apply(v + self.learning.apply(e))

    def restore(self, trials: Sequence[Mapping[str, np.ndarray]]) -> np.ndarray:
        """Rebuild the state from the signals of trials 1..j (a resumed run); the input of j+1."""
        self.reset()
        v = np.zeros(self.p)
        for signals in trials:
            v = self.next_input(signals)
        return v

    @property
    def convergence(self) -> Convergence:
        """The robust (38) bound of the L in use on the estimate (pending before the first).

        There is no model before trial 1: the condition is checked at every design,
        ``max_w |Q|(|1 - P_hat L| + W |L|) < gamma_max`` on 20,000 uniform frequencies
        (a dense grid, not an all-frequency supremum), and an L that fails it is never
        used. It bounds ``|Q(1 - P L)|`` for every P within W of the estimate.
        """
        gmax = float(self.params["gamma_max"])
        condition = "max_w |Q|(|1 - P_hat L| + W |L|) < gamma_max (robust (38))"
        sense = "||v_k - v_inf||_2 over an infinite trial, by (29), for every P within W"
        method = "20,000-frequency grid on the law's estimate and its bound W"
        if self.gamma is None:
            where = "(pending: no estimate before its excitation trials; an L without it is "
            where += "never used)"
            return Convergence(self.name, condition, None, gmax, None, where, None, None, sense,
                               method)  # fmt: skip
        ok = self.gamma < gmax
        return Convergence(
            self.name, condition, self.gamma, gmax, ok, "(on the estimate)", None,
            self.gamma if ok else None, sense, method,
        )  # fmt: skip

    def describe(self) -> dict[str, object]:
        """Name and parameters (the bound of each design is in :attr:`log`)."""
        return {"name": self.name, "params": dict(self.params)}
