"""The frequency-domain ILC design problem (38) on a grid, apart from any solver.

With ``L(e^{j w}) = phi(w)^T l``, ``phi(w) = (e^{j w}, ..., e^{j s w})``, the
problem on the grid ``0 = w_1 < ... < w_K = pi`` (rad/sample) is::

    minimize    gamma + c |Q(w_r) (1 - P(w_r) L(w_r))|
    subject to  |Q(w_i) (1 - P(w_i) L(w_i))| <= gamma <= gamma_max,
                |L(w_i)| <= g                              (bounded methods),

for the three designs of the paper: ``hinf`` (i: c = 0, no bound on L),
``hinf-bounded`` (ii, (39): c = 0) and ``proposed`` (iii, (38): c = 1). The
strict ``gamma < 1`` of (38) is posed as ``gamma <= gamma_max`` with
``gamma_max = 1`` by default; lower it to ask for a margin (and to see an
infeasible problem: with ``gamma_max = 1`` the problem is always feasible,
since ``L = 0`` gives ``gamma = max Q = 1``).

Each |.| is the Euclidean norm of a (real, imaginary) pair, so the problem is a
second-order cone program in the taps. Well conditioned it is not: for design
(i) the optimal taps are of order 1e7, because Q is below 1e-70 near
``w = pi`` and only a huge L can matter there. The problem is therefore posed
in coordinates ``y`` with ``l = T y`` where ``T = V S^{-1}`` comes from the SVD
``U S V^T`` of the stacked real grid matrix of the constraints, ``[Q P phi]``
for (i) and ``[Q P phi; phi / g]`` for (ii) and (iii). In ``y`` the
constraint matrix has orthonormal columns, and every backend reaches the same
optimum.

:meth:`DesignProblem.dual_bound` turns approximate multipliers from any backend
into a rigorous lower bound on the optimum (weak duality after restoring dual
feasibility exactly), the certificate of a result.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from functools import cached_property
from typing import TYPE_CHECKING

import numpy as np

from ..control.learning import LearningFilter
from ..control.qfilter import QFilter
from ..core import defaults
from ..core.errors import OptionError, check_int, check_positive, check_range

if TYPE_CHECKING:
    from .hinfnorm import ExactNorm

__all__ = ["METHODS", "DesignSettings", "DesignProblem", "GridData", "Evaluation"]

#: The three designs of the paper, Section V: (i), (ii) and (iii).
METHODS = ("hinf", "hinf-bounded", "proposed")


@dataclass(frozen=True)
class DesignSettings:
    """Options of the design problem (38), validated when built.

    Parameters
    ----------
    method : str
        One of :data:`METHODS`.
    g : float
        Bound on ``|L(e^{j w})|`` (dimensionless, > 0); unused by ``hinf``.
    omega_r : float
        Frequency of the convergence term of ``proposed``, in rad/sample, in
        ``[0, pi]``.
    taps : int
        Number s of coefficients of L (27), >= 1.
    grid : int
        Number K of grid frequencies, equally spaced in ``[0, pi]``, >= 2.
    q_order : int
        Order n of the one-way Butterworth Q-filter (26).
    cutoff_hz : float
        Cutoff of the Q-filter, in Hz, below the Nyquist frequency.
    gamma_max : float
        Upper bound on gamma standing for ``gamma < 1`` of (38), in (0, 1].
    """

    method: str = "proposed"
    g: float = defaults.DESIGN_G
    omega_r: float = defaults.DESIGN_OMEGA_R
    taps: int = defaults.LEARNING_TAPS
    grid: int = defaults.DESIGN_GRID
    q_order: int = defaults.QFILTER_ORDER
    cutoff_hz: float = defaults.QFILTER_CUTOFF_HZ
    gamma_max: float = defaults.DESIGN_GAMMA_MAX

    def __post_init__(self) -> None:
        if self.method not in METHODS:
            raise OptionError("method", "one of " + ", ".join(METHODS), self.method)
        set_ = object.__setattr__
        g = check_positive("g", self.g)
        set_(self, "g", check_range("g", g, defaults.DESIGN_G_RANGE[0], defaults.DESIGN_G_RANGE[1]))
        set_(self, "omega_r", check_range("omega_r", self.omega_r, 0.0, np.pi, unit="rad/sample"))
        set_(self, "taps", check_int("taps", self.taps, 1, defaults.MAX_LEARNING_TAPS))
        set_(self, "grid", check_int("grid", self.grid, 2, defaults.MAX_DESIGN_GRID))
        set_(self, "q_order", check_int("q_order", self.q_order, 1, 20))
        set_(self, "cutoff_hz", check_positive("cutoff_hz", self.cutoff_hz, "Hz"))
        set_(
            self,
            "gamma_max",
            check_range("gamma_max", self.gamma_max, 0.0, 1.0, low_open=True),
        )

    @property
    def bounded(self) -> bool:
        """Whether ``|L| <= g`` is a constraint (designs (ii) and (iii))."""
        return self.method != "hinf"

    @property
    def convergence_term(self) -> bool:
        """Whether the cost has the convergence term at ``omega_r`` (design (iii))."""
        return self.method == "proposed"


@dataclass(frozen=True)
class GridData:
    """The problem in the well-conditioned coordinates ``y`` (``l = T y``).

    Per grid point i the residual ``b_i - A_i y`` (a real/imaginary pair) is
    ``Q (1 - P L)`` and ``F_i y`` is L.

    Parameters
    ----------
    T : numpy.ndarray
        ``(s, r)`` change of variables, ``l = T y``; r = s unless the grid is
        too coarse to tell all taps apart.
    b : numpy.ndarray
        ``(2, K)``: ``Q(w_i)`` and 0.
    A : numpy.ndarray
        ``(2, K, r)``: real and imaginary parts of ``Q P phi^T T``.
    F : numpy.ndarray
        ``(2, K, r)``: real and imaginary parts of ``phi^T T``.
    """

    T: np.ndarray
    b: np.ndarray
    A: np.ndarray
    F: np.ndarray

    @property
    def n(self) -> int:
        """Number r of free coordinates ``y``."""
        return int(self.T.shape[1])


@dataclass(frozen=True)
class Evaluation:
    """A learning filter measured on the grid of a problem.

    Parameters
    ----------
    hinf : float
        ``max_i |Q (1 - P L)|`` over the grid.
    max_abs_L : float
        ``max_i |L|`` over the grid.
    convergence_at_omega_r : float
        ``|Q (1 - P L)|`` at ``omega_r``.
    violation : float
        Largest violation of a constraint of (38) on the grid by ``l`` with
        ``gamma`` set to the value given (0 if none).
    """

    hinf: float
    max_abs_L: float
    convergence_at_omega_r: float
    violation: float


class DesignProblem:
    """The design problem (38) of the learning filter L on a frequency grid.

    Parameters
    ----------
    pwy : callable
        ``pwy(omega) -> complex array``: the frequency response of the inner
        loop P_wy (30) at normalised frequencies ``omega`` in rad/sample.
    settings : DesignSettings, optional
        The options; the defaults are the paper's design (iii).
    sample_time : float
        Sampling period T_s, in s (sets the Q-filter's Nyquist frequency).
    pwy_ss : tuple of numpy.ndarray, optional
        ``(A, b, c)`` of a discrete state-space realisation
        ``P_wy(z) = c (zI - A)^{-1} b`` of the same P_wy; with it, results carry
        the H-infinity norm over all frequencies (:mod:`workbench.design.hinfnorm`).
    """

    #: ``(A, b, c)`` of P_wy, or None (then no all-frequency norm).
    pwy_ss: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None

    def __init__(
        self,
        pwy: Callable[[np.ndarray], np.ndarray],
        settings: DesignSettings | None = None,
        sample_time: float = defaults.SAMPLE_TIME,
        pwy_ss: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
    ) -> None:
        settings = settings if settings is not None else DesignSettings()
        self._setup(pwy, settings, check_positive("sample_time", sample_time, "s"))
        if pwy_ss is not None:
            a, b, c = (np.atleast_2d(np.asarray(m, float)) for m in pwy_ss)
            n = a.shape[0]
            if a.shape != (n, n) or b.size != n or c.size != n:
                raise OptionError("pwy_ss", "(A, b, c) of a SISO system, A square", a.shape)
            self.pwy_ss = (a, b.reshape(n, 1), c.reshape(1, n))

    def _setup(
        self,
        pwy: Callable[[np.ndarray], np.ndarray],
        settings: DesignSettings,
        sample_time: float,
        omega: np.ndarray | None = None,
        P: np.ndarray | None = None,
    ) -> None:
        self.settings, self.sample_time, self.pwy = settings, sample_time, pwy
        self.qfilter = QFilter(settings.q_order, settings.cutoff_hz, sample_time)

        self.omega = np.linspace(0.0, np.pi, settings.grid) if omega is None else omega
        if P is not None:
            self.__dict__["P"] = P

    @cached_property
    def P(self) -> np.ndarray:
        """P_wy (30) on the grid (complex), evaluated when first needed."""
        return np.asarray(self.pwy(self.omega), complex).reshape(-1)

    @cached_property
    def Q(self) -> np.ndarray:
        """The zero-phase Q-filter's (real) response on the grid."""
        return self.qfilter.response(self.omega)

    @classmethod
    def from_loop(cls, loop: object, settings: DesignSettings | None = None) -> DesignProblem:
        """The problem for an inner loop with ``Pwy(omega_rad_per_s)`` and ``model.sample_time``."""
        ts = float(loop.model.sample_time)  # type: ignore[attr-defined]

        def pwy(omega: np.ndarray) -> np.ndarray:
            return loop.Pwy(np.asarray(omega) / ts)  # type: ignore[attr-defined]

        # P_wy = N C (qI - A + B K_s)^{-1} B, the plant modes of the closed loop (see InnerLoop.Pwy)
        ss = None
        if all(hasattr(loop, k) for k in ("A", "B", "C", "Ks", "N")):
            a_cl = loop.A - loop.B @ loop.Ks  # type: ignore[attr-defined]
            ss = (a_cl, loop.B * loop.N, loop.C)  # type: ignore[attr-defined]
        return cls(pwy, settings, sample_time=ts, pwy_ss=ss)

    @classmethod
    def paper(cls, settings: DesignSettings | None = None) -> DesignProblem:
        """The problem for the paper's inner loop (:meth:`InnerLoop.paper`)."""
        from ..control.innerloop import InnerLoop

        return cls.from_loop(InnerLoop.paper(), settings)

    def with_settings(self, **changes: object) -> DesignProblem:
        """A copy with other settings; the plant's response is re-used when the grid is kept."""
        settings = replace(self.settings, **changes)  # type: ignore[arg-type]
        new = object.__new__(DesignProblem)
        new.pwy_ss = self.pwy_ss
        if settings.grid == self.settings.grid:
            new._setup(self.pwy, settings, self.sample_time, self.omega, self.__dict__.get("P"))
        else:
            new._setup(self.pwy, settings, self.sample_time)
        return new

    def on_frequencies(self, omega: np.ndarray, P: np.ndarray | None = None) -> DesignProblem:
        """The same problem on other frequencies (a working set, a dense grid).

        Parameters
        ----------
        omega : array_like
            At least 2 distinct frequencies in ``[0, pi]``, in rad/sample.
        P : array_like, optional
            P_wy at those frequencies, if known already.

        Returns
        -------
        DesignProblem
            A problem whose ``settings.grid`` is the number of frequencies.
        """
        w = np.asarray(omega, float).reshape(-1)
        if w.size < 2 or np.unique(w).size != w.size or w.min() < 0 or w.max() > np.pi:
            raise OptionError("omega", "at least 2 distinct frequencies in [0, pi]", w.size)
        new = object.__new__(DesignProblem)
        new.pwy_ss = self.pwy_ss
        P = None if P is None else np.asarray(P, complex).reshape(-1)
        settings = replace(self.settings)  # the bound on grid is for a user's grid, not this
        object.__setattr__(settings, "grid", w.size)
        new._setup(self.pwy, settings, self.sample_time, w, P)
        return new

    # -- the grid matrices ---------------------------------------------------------------------

    @property
    def taps(self) -> int:
        """Number s of learning filter coefficients."""
        return self.settings.taps

    def basis(self, omega: np.ndarray) -> np.ndarray:
        """``phi(w)^T``: rows ``(e^{j w}, ..., e^{j s w})`` for each ``w``, in rad/sample."""
        z = np.exp(1j * np.atleast_1d(np.asarray(omega, float)))
        # powers by repeated products: far cheaper than s complex exponentials on a dense grid
        return np.cumprod(np.repeat(z[:, None], self.taps, axis=1), axis=1)

    def pwy_at(self, omega: float) -> complex:
        """P_wy at one frequency in rad/sample (remembered: sweeps ask for the same few)."""
        cache = self.__dict__.setdefault("_pwy_cache", {})
        key = float(omega)
        if key not in cache:
            cache[key] = complex(np.asarray(self.pwy(np.array([key])), complex).reshape(-1)[0])
        return cache[key]

    def q_at(self, omega: float) -> float:
        """The Q-filter's gain at one frequency in rad/sample (remembered, like :meth:`pwy_at`)."""
        cache = self.__dict__.setdefault("_q_cache", {})
        key = float(omega)
        if key not in cache:
            cache[key] = float(self.qfilter.response(key))
        return cache[key]  # type: ignore[no-any-return]

    @cached_property
    def _phi(self) -> np.ndarray:
        return self.basis(self.omega)

    @cached_property
    def data(self) -> GridData:
        """The grid matrices in the coordinates ``y`` (see the module notes)."""
        phi = self._phi
        a = (self.Q * self.P)[:, None] * phi
        a_st = np.vstack([a.real, a.imag])
        f_st = np.vstack([phi.real, phi.imag])
        stack = np.vstack([a_st, f_st / self.settings.g]) if self.settings.bounded else a_st
        u, sv, vt = np.linalg.svd(stack, full_matrices=False)
        # A coarse grid cannot tell all taps apart: keep the directions it sees (l of least norm).
        keep = sv > sv[0] * 1e-13
        T = vt[keep].T / sv[keep]
        K, r = self.omega.size, T.shape[1]
        # stack @ T is U, orthonormal to rounding (a_st @ T would lose cond(stack) * eps)
        u = u[:, keep]
        A = u[: 2 * K].reshape(2, K, r)
        F = (u[2 * K :] * self.settings.g if self.settings.bounded else f_st @ T).reshape(2, K, r)
        b = np.vstack([self.Q, np.zeros(K)])
        return GridData(T=T, b=b, A=A, F=F)

    def convergence_data(self, omega_r: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        """``(b_r, A_r)`` of the convergence term at ``omega_r`` in the coordinates ``y``.

        Parameters
        ----------
        omega_r : float, optional
            Frequency in rad/sample (default: the settings' ``omega_r``).

        Returns
        -------
        tuple of numpy.ndarray
            ``b_r`` of shape ``(2,)`` and ``A_r`` of shape ``(2, r)``: the
            residual ``Q (1 - P L)`` at ``omega_r`` is ``b_r - A_r y``.
        """
        _, w = self.values(None, omega_r)
        q = self.q_at(w)
        a = q * self.pwy_at(w) * self.basis(np.array([w]))[0]
        return np.array([q, 0.0]), np.vstack([a.real, a.imag]) @ self.data.T

    # -- measuring a result --------------------------------------------------------------------

    def values(self, g: float | None = None, omega_r: float | None = None) -> tuple[float, float]:
        """``g`` and ``omega_r`` validated, the settings' values where not given."""
        st = self.settings
        g = st.g if g is None else check_positive("g", g)
        w = st.omega_r if omega_r is None else check_range("omega_r", omega_r, 0.0, np.pi)
        return g, w

    def evaluate(
        self,
        coefficients: np.ndarray,
        gamma: float | None = None,
        g: float | None = None,
        omega_r: float | None = None,
    ) -> Evaluation:
        """Measure the learning filter with the given taps on the grid.

        Parameters
        ----------
        coefficients : array_like
            The taps ``l_1 .. l_s``.
        gamma : float, optional
            The solver's gamma, against which the violation is measured
            (default: the measured H-infinity norm, so only ``|L| <= g`` and
            ``gamma <= gamma_max`` count).
        g : float, optional
            The bound on ``|L|`` (default: the settings' ``g``).
        omega_r : float, optional
            Frequency of the convergence term, in rad/sample (default: the
            settings' ``omega_r``).

        Returns
        -------
        Evaluation
        """
        filt = LearningFilter(coefficients)
        L = self._phi @ filt.coefficients
        resid = np.abs(self.Q * (1.0 - self.P * L))
        g, w = self.values(g, omega_r)
        q_r = self.q_at(w)
        p_r = self.pwy_at(w)
        conv = abs(q_r * (1.0 - p_r * complex(filt.response(w))))
        hinf = float(resid.max())
        gam = hinf if gamma is None else float(gamma)
        viol = [hinf - gam, gam - self.settings.gamma_max]
        if self.settings.bounded:
            viol.append(float(np.abs(L).max()) - g)
        return Evaluation(
            hinf=hinf,
            max_abs_L=float(np.abs(L).max()),
            convergence_at_omega_r=conv,
            violation=max(0.0, *viol),
        )

    def hinf_exact(self, coefficients: np.ndarray) -> ExactNorm | None:
        """``sup |Q (1 - P_wy L)|`` over all frequencies, or None without :attr:`pwy_ss`.

        Parameters
        ----------
        coefficients : array_like
            The taps ``l_1 .. l_s``.

        Returns
        -------
        ExactNorm or None
            See :func:`workbench.design.hinfnorm.hinf_exact`; None also for an
            unstable or nearly defective P_wy.
        """
        if self.pwy_ss is None:
            return None
        from .hinfnorm import hinf_exact

        try:
            return hinf_exact(self.pwy_ss, self.qfilter, LearningFilter(coefficients).coefficients)
        except np.linalg.LinAlgError:  # an unstable or defective P_wy: no finite or modal norm
            return None

    def dual_bound(
        self,
        z: np.ndarray,
        w: np.ndarray | None = None,
        z_r: np.ndarray | None = None,
        g: float | None = None,
        omega_r: float | None = None,
    ) -> float:
        """A lower bound on the optimum of (38) from approximate multipliers.

        The Lagrangian of the problem in ``y`` with multipliers ``z_i`` of the
        residuals ``b_i - A_i y``, ``w_i`` of ``F_i y`` and ``z_r`` of the
        convergence residual gives, by weak duality, the bound::

            sum_i z_i^T b_i + z_r^T b_r - g sum_i |w_i| - kappa gamma_max,
            kappa = max(0, sum_i |z_i| - 1),

        for every ``z, w, z_r`` with ``|z_r| <= 1`` and
        ``sum_i A_i^T z_i + A_r^T z_r = sum_i F_i^T w_i``. The multipliers a
        solver returns satisfy the last condition only to its tolerance; it is
        restored exactly by the least-norm correction of ``z`` (the columns of
        ``A`` are well conditioned in ``y``), so the bound is rigorous up to
        rounding.

        Parameters
        ----------
        z : numpy.ndarray
            ``(2, K)`` multipliers of the H-infinity constraints.
        w : numpy.ndarray, optional
            ``(2, K)`` multipliers of ``|L| <= g`` (bounded methods).
        z_r : numpy.ndarray, optional
            ``(2,)`` multiplier of the convergence term (``proposed``).
        g, omega_r : float, optional
            The values the problem was solved for (default: the settings').

        Returns
        -------
        float
            The lower bound.
        """
        d = self.data
        g, omega_r = self.values(g, omega_r)
        z = np.array(z, dtype=float).reshape(2, -1)
        bounded = self.settings.bounded and w is not None
        w = np.asarray(w, dtype=float).reshape(2, -1) if bounded else np.zeros_like(z)
        bound = 0.0
        rho = -np.einsum("ck,cks->s", z, d.A) + np.einsum("ck,cks->s", w, d.F)
        if self.settings.convergence_term and z_r is not None:
            b_r, a_r = self.convergence_data(omega_r)
            z_r = np.asarray(z_r, dtype=float).reshape(2)
            norm = float(np.linalg.norm(z_r))
            if norm > 1.0:
                z_r = z_r / norm
            rho -= a_r.T @ z_r
            bound += float(z_r @ b_r)
        # least-norm correction of (z, w) with sum_i A_i^T dz_i - F_i^T dw_i = rho; the stack
        # [A; F] is well conditioned in y (A alone is not when |L| <= g is a constraint)
        blocks = [d.A.reshape(-1, d.n)] + ([-d.F.reshape(-1, d.n)] if bounded else [])
        m = np.vstack(blocks)
        delta = m @ np.linalg.lstsq(m.T @ m, rho, rcond=None)[0]
        z = z + delta[: z.size].reshape(2, -1)
        if bounded:
            w = w + delta[z.size :].reshape(2, -1)
            bound -= g * float(np.linalg.norm(w, axis=0).sum())
        kappa = max(0.0, float(np.linalg.norm(z, axis=0).sum()) - 1.0)
        bound += float(np.sum(z * d.b)) - kappa * self.settings.gamma_max
        return bound
