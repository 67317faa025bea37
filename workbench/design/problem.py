"""The frequency-domain ILC design problem (38) on a grid, apart from any solver, for m channels.

L is an m x m matrix of non-causal FIR filters ``L(q) = sum_k L_k q^k`` over
the powers ``k = 1 - lag_taps, ..., taps`` (``taps`` forward shifts as in (27),
optionally ``lag_taps`` of ``q^0, q^-1, ...``); for one channel and no lag taps
this is the paper's ``L(e^{jw}) = phi(w)^T l``, ``phi(w) = (e^{jw}, ..., e^{jsw})``.
Q is the zero-phase Butterworth filter (26) on every channel. On the grid
``0 = w_1 < ... < w_K = pi`` (rad/sample) the problem is::

    minimize    gamma + c sigma_max(Q(w_r) (I - P(w_r) L(w_r)))
    subject to  sigma_max(Q(w_i) (I - P(w_i) L(w_i))) <= gamma <= gamma_max,
                sigma_max(L(w_i)) <= g                     (bounded methods),

for the three designs of the paper: ``hinf`` (i: c = 0, no bound on L),
``hinf-bounded`` (ii, (39): c = 0) and ``proposed`` (iii, (38): c = 1). For one
channel the largest singular value is the modulus. The strict ``gamma < 1`` of
(38) is posed as ``gamma <= gamma_max`` with ``gamma_max = 1`` by default;
lower it to ask for a margin (and to see an infeasible problem: with
``gamma_max = 1`` the problem is always feasible, since ``L = 0`` gives
``gamma = max Q = 1``).

Two forms of the same problem, chosen by shape (:attr:`DesignProblem.scalar`):

* **one channel, the paper's powers** (the fast path): every |.| is the
  Euclidean norm of a (real, imaginary) pair, a second-order cone program in
  the taps (:class:`GridData`);
* **m channels** (or lag taps): every ``sigma_max(.) <= t`` is a linear matrix
  inequality on the real embedding of the complex matrix, a semidefinite
  program (:class:`MatrixGridData`).

Well conditioned neither is in the taps: for design (i) the optimal taps are of
order 1e7, because Q is below 1e-70 near ``w = pi`` and only a huge L can
matter there. The problem is therefore posed in coordinates ``y`` with
``l = T y``, ``T = V S^{-1}`` from the SVD ``U S V^T`` of the stacked real grid
map of the constraints, ``[Q P phi]`` for (i) and ``[Q P phi; phi / g]`` for (ii)
and (iii) (for m channels one SVD per column of L, so that each entry of
``Q (I - P L)`` depends on the coordinates of one column only). In ``y`` the
constraint map has orthonormal columns, and every backend reaches the same
optimum. :meth:`DesignProblem.dual_bound` turns approximate multipliers from
any backend into a rigorous lower bound on the optimum (:mod:`.dual`), the
certificate of a result.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from functools import cached_property
from typing import TYPE_CHECKING, Any

import numpy as np

from ..control.learning import LearningFilter
from ..control.qfilter import QFilter
from ..core import defaults
from ..core.errors import OptionError, check_int, check_positive, check_range
from .dual import embed, sdp_bound, socp_bound
from .grid import GridData, MatrixGridData, matrix_data, matrix_maps, scalar_data, sigma_max

if TYPE_CHECKING:
    from .hinfnorm import ExactNorm

__all__ = [
    "METHODS",
    "MAX_LAG_TAPS",
    "DesignSettings",
    "DesignProblem",
    "GridData",
    "MatrixGridData",
    "Evaluation",
    "embed",
    "sigma_max",
]

#: The three designs of the paper, Section V: (i), (ii) and (iii).
METHODS = ("hinf", "hinf-bounded", "proposed")
#: Most lag taps (powers q^0, q^-1, ...) of each entry of L.
MAX_LAG_TAPS = 100


@dataclass(frozen=True)
class DesignSettings:
    """Options of the design problem (38), validated when built.

    Parameters
    ----------
    method : str
        One of :data:`METHODS`.
    g : float
        Bound on ``sigma_max(L(e^{j w}))`` (``|L|`` for one channel;
        dimensionless, > 0); unused by ``hinf``. The paper's 20 by default; the
        4x4 designs use :data:`workbench.core.defaults.MIMO_DESIGN_G` (see there).
    omega_r : float
        Frequency of the convergence term of ``proposed``, in rad/sample, in
        ``[0, pi]``.
    taps : int
        Number s of forward taps ``q^1 .. q^s`` of (each entry of) L (27), >= 1.
    grid : int
        Number K of grid frequencies, equally spaced in ``[0, pi]``, >= 2.
    q_order : int
        Order n of the one-way Butterworth Q-filter (26).
    cutoff_hz : float
        Cutoff of the Q-filter, in Hz, below the Nyquist frequency.
    gamma_max : float
        Upper bound on gamma standing for ``gamma < 1`` of (38), in (0, 1].
    lag_taps : int
        Number of taps ``q^0, q^-1, ..., q^(1 - lag_taps)`` of each entry of L
        (0 to :data:`MAX_LAG_TAPS`; 0, the default, is the paper's (27)).
    weight : float
        Weight c of the convergence term of ``proposed`` in the cost
        ``gamma + c sigma_max(Q (I - P L))(omega_r)`` (dimensionless, in
        ``[0, 1000]``; the paper's 1 by default): the trade-off between the
        rate at ``omega_r`` and the H-infinity margin.
    """

    method: str = "proposed"
    g: float = defaults.DESIGN_G
    omega_r: float = defaults.DESIGN_OMEGA_R
    taps: int = defaults.LEARNING_TAPS
    grid: int = defaults.DESIGN_GRID
    q_order: int = defaults.QFILTER_ORDER
    cutoff_hz: float = defaults.QFILTER_CUTOFF_HZ
    gamma_max: float = defaults.DESIGN_GAMMA_MAX
    lag_taps: int = 0
    weight: float = defaults.DESIGN_WEIGHT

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
        set_(self, "lag_taps", check_int("lag_taps", self.lag_taps, 0, MAX_LAG_TAPS))
        set_(self, "weight", check_range("weight", self.weight, 0.0, defaults.DESIGN_WEIGHT_MAX))

    @property
    def bounded(self) -> bool:
        """Whether ``sigma_max(L) <= g`` is a constraint (designs (ii) and (iii))."""
        return self.method != "hinf"

    @property
    def convergence_term(self) -> bool:
        """Whether the cost has the convergence term at ``omega_r`` (design (iii))."""
        return self.method == "proposed"

    @property
    def convergence_weight(self) -> float:
        """The weight of the convergence term in the cost (0 without it)."""
        return float(self.weight) if self.convergence_term else 0.0

    @property
    def powers(self) -> np.ndarray:
        """The powers k of ``q^k`` in L, ascending."""
        return np.arange(1 - self.lag_taps, self.taps + 1)


@dataclass(frozen=True)
class Evaluation:
    """A learning filter measured on the grid of a problem.

    Parameters
    ----------
    hinf : float
        ``max_i sigma_max(Q (I - P L))`` over the grid.
    max_abs_L : float
        ``max_i sigma_max(L)`` over the grid.
    convergence_at_omega_r : float
        ``sigma_max(Q (I - P L))`` at ``omega_r``.
    violation : float
        Largest violation of a constraint of (38) on the grid by the taps with
        ``gamma`` set to the value given (0 if none).
    spectral_radius : float
        Largest spectral radius of ``Q (I - P L)`` over the grid (``hinf`` for one channel).
    """

    hinf: float
    max_abs_L: float
    convergence_at_omega_r: float
    violation: float
    spectral_radius: float


class DesignProblem:
    """The design problem (38) of the learning filter L on a frequency grid.

    Parameters
    ----------
    pwy : callable
        ``pwy(omega) -> complex array``: the frequency response of the inner
        loop P_wy (30) at normalised frequencies ``omega`` in rad/sample, shape
        ``(K,)`` for one channel or ``(K, m, m)``.
    settings : DesignSettings, optional
        The options; the defaults are the paper's design (iii).
    sample_time : float
        Sampling period T_s, in s (sets the Q-filter's Nyquist frequency).
    pwy_ss : tuple of numpy.ndarray, optional
        ``(A, B, C)`` of a discrete state-space realisation
        ``P_wy(z) = C (zI - A)^{-1} B`` of the same P_wy; with it, results carry
        the H-infinity norm over all frequencies (:mod:`workbench.design.hinfnorm`).
    omega, P : numpy.ndarray, optional
        The grid (default: ``settings.grid`` points in ``[0, pi]``) and P_wy on it.
    scalar : bool, optional
        Pose a one-channel problem without lag taps as the SOCP (default) or,
        with ``False``, in the m-channel form (an SDP with m = 1: the same problem).
    bound_rows : numpy.ndarray, optional
        Which grid rows carry ``sigma_max(L) <= g`` (booleans, default all): a
        problem whose rows stack one frequency for several plants (the robust
        design, :mod:`workbench.design.robust`) poses the bound once per frequency.
    """

    #: ``(A, B, C)`` of P_wy, or None (then no all-frequency norm).
    pwy_ss: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None

    def __init__(
        self,
        pwy: Callable[[np.ndarray], np.ndarray],
        settings: DesignSettings | None = None,
        sample_time: float = defaults.SAMPLE_TIME,
        pwy_ss: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
        *,
        omega: np.ndarray | None = None,
        P: np.ndarray | None = None,
        scalar: bool | None = None,
        bound_rows: np.ndarray | None = None,
    ) -> None:
        settings = settings if settings is not None else DesignSettings()
        self._scalar = scalar
        self.bound_rows = None if bound_rows is None else np.asarray(bound_rows, bool)
        self._setup(pwy, settings, check_positive("sample_time", sample_time, "s"), omega, P)
        if pwy_ss is not None:
            a, b, c = (np.atleast_2d(np.asarray(m, float)) for m in pwy_ss)
            n = a.shape[0]
            if b.shape[0] != n and b.size == n:  # a SISO b or c given as a vector
                b = b.reshape(n, 1)
            if c.shape[-1] != n and c.size == n:
                c = c.reshape(1, n)
            if a.shape != (n, n) or b.shape[0] != n or c.shape[1] != n:
                raise OptionError("pwy_ss", "(A, B, C) of one system, A square", a.shape)
            self.pwy_ss = (a, b, c)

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
            self.__dict__["Pm"] = self._shaped(P, self.omega.size)

    def _copy(self, settings: DesignSettings, omega=None, P=None, rows=None) -> DesignProblem:  # noqa: ANN001
        new = object.__new__(DesignProblem)
        new.pwy_ss, new._scalar, new.bound_rows = self.pwy_ss, self._scalar, rows
        new._setup(self.pwy, settings, self.sample_time, omega, P)
        return new

    @staticmethod
    def _shaped(P: np.ndarray, K: int) -> np.ndarray:
        """P_wy values as ``(K, p, m)``: a one-channel ``(K,)`` becomes ``(K, 1, 1)``."""
        P = np.asarray(P, complex)
        if P.ndim == 1 or (P.ndim == 3 and P.shape[1:] == (1, 1)):
            P = P.reshape(-1, 1, 1)
        if P.ndim != 3 or P.shape[0] != K or P.shape[1] != P.shape[2]:
            raise OptionError("pwy", f"a response of shape ({K},) or ({K}, m, m)", P.shape)
        return P

    @cached_property
    def Pm(self) -> np.ndarray:
        """P_wy (30) on the grid (complex), ``(K, m, m)``, evaluated when first needed."""
        return self._shaped(self.pwy(self.omega), self.omega.size)

    @property
    def P(self) -> np.ndarray:
        """P_wy (30) on the grid: ``(K,)`` for one channel (as :meth:`InnerLoop.Pwy
        <workbench.control.innerloop.InnerLoop.Pwy>` squeezes it), else ``(K, m, m)``."""
        return self.Pm[:, 0, 0] if self.Pm.shape[1:] == (1, 1) else self.Pm

    @cached_property
    def Q(self) -> np.ndarray:
        """The zero-phase Q-filter's (real) response on the grid."""
        return self.qfilter.response(self.omega)

    @classmethod
    def from_loop(
        cls, loop: Any, settings: DesignSettings | None = None, scalar: bool | None = None
    ) -> DesignProblem:
        """The problem for an inner loop with ``Pwy(omega_rad_per_s)`` and ``model.sample_time``.

        A loop with ``A, B, C, Ks, N`` (:class:`~workbench.control.innerloop.InnerLoop`)
        also gives the realisation ``P_wy = C (zI - A + B Ks)^{-1} B N`` (the
        plant modes of the closed loop, by the separation principle). ``scalar``:
        as for the constructor.
        """
        ts = float(loop.model.sample_time)

        def pwy(omega: np.ndarray) -> np.ndarray:
            return loop.Pwy(np.asarray(omega) / ts)  # type: ignore[no-any-return]

        ss = None
        if all(hasattr(loop, k) for k in ("A", "B", "C", "Ks", "N")):
            N = np.asarray(loop.N)
            b = loop.B * N[0, 0] if N.size == 1 else loop.B @ N
            ss = (loop.A - loop.B @ loop.Ks, b, loop.C)
        return cls(pwy, settings, sample_time=ts, pwy_ss=ss, scalar=scalar)

    @classmethod
    def paper(cls, settings: DesignSettings | None = None) -> DesignProblem:
        """The problem for the paper's inner loop (:meth:`InnerLoop.paper`)."""
        from ..control.innerloop import InnerLoop

        return cls.from_loop(InnerLoop.paper(), settings)

    def with_settings(self, **changes: object) -> DesignProblem:
        """A copy with other settings; the plant's response is re-used when the grid is kept."""
        settings = replace(self.settings, **changes)  # type: ignore[arg-type]
        if settings.grid == self.settings.grid:
            return self._copy(settings, self.omega, self.__dict__.get("Pm"), self.bound_rows)
        return self._copy(settings)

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
        settings = replace(self.settings)  # the bound on grid is for a user's grid, not this
        object.__setattr__(settings, "grid", w.size)
        return self._copy(settings, w, P)

    def on_rows(self, keep: np.ndarray) -> DesignProblem:
        """The same problem on some of its rows (the support of a solve's multipliers).

        Unlike :meth:`on_frequencies` the rows may share a frequency (a scenario
        problem's rows are (plant, frequency) pairs, :mod:`workbench.design.robust`); their
        P_wy and which of them carry ``sigma_max(L) <= g`` are kept.

        Parameters
        ----------
        keep : numpy.ndarray
            One boolean per row of the grid, at least one true.

        Returns
        -------
        DesignProblem
        """
        keep = np.asarray(keep, bool).reshape(-1)
        if keep.size != self.omega.size or not keep.any():
            raise OptionError("rows", f"{self.omega.size} booleans, one true at least", keep.size)
        settings = replace(self.settings)
        object.__setattr__(settings, "grid", int(keep.sum()))
        rows = None if self.bound_rows is None else self.bound_rows[keep]
        return self._copy(settings, self.omega[keep], self.Pm[keep], rows)

    # -- channels and the form -----------------------------------------------------------

    @property
    def m(self) -> int:
        """Number of channels."""
        if self.pwy_ss is not None and "Pm" not in self.__dict__:
            return int(self.pwy_ss[1].shape[1])
        return int(self.Pm.shape[2])

    @property
    def siso(self) -> bool:
        """Whether the problem has one channel."""
        return self.m == 1

    @property
    def scalar(self) -> bool:
        """Whether the problem is posed as the SOCP (one channel, no lag taps; the fast path)."""
        one = self.siso and self.settings.lag_taps == 0
        return one if self._scalar is None else bool(self._scalar and one)

    @property
    def taps(self) -> int:
        """Number s of forward taps (of each entry) of L."""
        return self.settings.taps

    @property
    def powers(self) -> np.ndarray:
        """Powers k of ``q^k`` in L."""
        return self.settings.powers

    def basis(self, omega: np.ndarray) -> np.ndarray:
        """``e^{j k w}`` for every power k: shape (K, len(powers)), w in rad/sample."""
        w = np.atleast_1d(np.asarray(omega, float))
        if self.scalar:
            # powers by repeated products: far cheaper than s complex exponentials on a dense grid
            z = np.exp(1j * w)
            return np.cumprod(np.repeat(z[:, None], self.taps, axis=1), axis=1)
        return np.exp(1j * np.multiply.outer(w, self.powers))

    @cached_property
    def _phi(self) -> np.ndarray:
        return self.basis(self.omega)

    def pwy_at(self, omega: float) -> complex:
        """P_wy of a one-channel problem at one frequency in rad/sample (remembered)."""
        cache = self.__dict__.setdefault("_pwy_cache", {})
        key = float(omega)
        if key not in cache:
            cache[key] = complex(np.asarray(self.pwy(np.array([key])), complex).reshape(-1)[0])
        return cache[key]  # type: ignore[no-any-return]

    def q_at(self, omega: float) -> float:
        """The Q-filter's gain at one frequency in rad/sample (remembered, like :meth:`pwy_at`)."""
        cache = self.__dict__.setdefault("_q_cache", {})
        key = float(omega)
        if key not in cache:
            cache[key] = float(self.qfilter.response(key))
        return cache[key]  # type: ignore[no-any-return]

    # -- the grid matrices ---------------------------------------------------------------

    @cached_property
    def data(self) -> GridData | MatrixGridData:
        """The grid matrices in the coordinates ``y``: :class:`GridData` (SOCP) or
        :class:`MatrixGridData` (see the module notes)."""
        return self._scalar_data() if self.scalar else self._matrix_data()

    @property
    def scalar_data(self) -> GridData:
        """:attr:`data` of a problem in the SOCP form (ValueError otherwise)."""
        d = self.data
        if not isinstance(d, GridData):
            raise ValueError("the SOCP's grid matrices of a problem in the m-channel form")
        return d

    @property
    def matrix_data(self) -> MatrixGridData:
        """:attr:`data` of a problem in the m-channel form (ValueError otherwise)."""
        d = self.data
        if not isinstance(d, MatrixGridData):
            raise ValueError("the SDP's grid matrices of a problem in the SOCP form")
        return d

    @property
    def bound_index(self) -> np.ndarray:
        """The grid rows on which the backends pose ``sigma_max(L) <= g`` (indices).

        No row for a method without the bound, else those of :attr:`bound_rows` (or
        every row). ``F`` is zero on the others (:func:`~workbench.design.grid.matrix_data`):
        the bound there is ``g I >= 0``, a cone that constrains nothing (a scenario
        problem's rows of the further plants, half its cones for four channels).
        """
        if not self.settings.bounded:
            return np.zeros(0, int)
        if self.bound_rows is None:
            return np.arange(self.omega.size)
        return np.flatnonzero(self.bound_rows)

    def bound_multipliers(self, w: np.ndarray, axis: int = 0) -> np.ndarray:
        """Multipliers of the bound given on the rows of :attr:`bound_index` (along ``axis``)
        as the array over every row that :meth:`dual_bound` takes, zero on the others.

        Their ``F`` is zero, so the multiplier zero is optimal there: the bound of
        :mod:`~workbench.design.dual` stays exactly that of the problem.
        """
        w = np.asarray(w)
        if self.bound_index.size == self.omega.size:
            return w  # every row carries it: the multipliers as the backend gave them
        out = np.zeros((*w.shape[:axis], self.omega.size, *w.shape[axis + 1 :]), w.dtype)
        np.moveaxis(out, axis, 0)[self.bound_index] = np.moveaxis(w, axis, 0)
        return out

    def _scalar_data(self) -> GridData:
        return scalar_data(self._phi, self.Q, self.Pm[:, 0, 0], self.settings, self.bound_rows)

    def _maps(
        self, omega: np.ndarray, P: np.ndarray, Q: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        return matrix_maps(self.basis(omega), P, Q)

    def _matrix_data(self) -> MatrixGridData:
        maps = self._maps(self.omega, self.Pm, self.Q)
        return matrix_data(*maps, self.settings, self.bound_rows)

    def convergence_data(self, omega_r: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        """``(b_r, A_r)`` of the convergence term at ``omega_r`` in the coordinates ``y``.

        Parameters
        ----------
        omega_r : float, optional
            Frequency in rad/sample (default: the settings' ``omega_r``).

        Returns
        -------
        tuple of numpy.ndarray
            SOCP: ``b_r`` of shape ``(2,)`` and ``A_r`` of shape ``(2, r)``, the
            residual ``Q (1 - P L)`` at ``omega_r`` being ``b_r - A_r y``; m channels:
            ``B_r`` (m, m) and ``A_r`` (m, m, r), ``Q (I - P L) = B_r - A_r y``.
            Both scaled by the settings' ``weight`` (the term's weight in the cost).
        """
        _, w = self.values(None, omega_r)
        c = float(self.settings.weight)
        if self.scalar:
            q = self.q_at(w)
            a = q * self.pwy_at(w) * self.basis(np.array([w]))[0]
            return c * np.array([q, 0.0]), c * (np.vstack([a.real, a.imag]) @ self.data.T)
        wr = np.array([w])
        P = np.asarray(self.pwy(wr), complex).reshape(1, self.m, self.m)
        qr = self.qfilter.response(wr)
        a, _ = self._maps(wr, P, qr)
        return c * qr[0] * np.eye(self.m, dtype=complex), c * (a[0] @ self.data.T)

    # -- measuring a result --------------------------------------------------------------

    def values(self, g: float | None = None, omega_r: float | None = None) -> tuple[float, float]:
        """``g`` and ``omega_r`` validated, the settings' values where not given."""
        st = self.settings
        g = st.g if g is None else check_positive("g", g)
        w = st.omega_r if omega_r is None else check_range("omega_r", omega_r, 0.0, np.pi)
        return g, w

    def taps_array(self, x: np.ndarray) -> np.ndarray:
        """The taps as ``(s,)`` (SOCP) or ``(len(powers), m, m)``, checked."""
        if self.scalar:
            return LearningFilter(x).coefficients
        x = np.asarray(x, float)
        shape = (self.powers.size, self.m, self.m)
        if x.size != int(np.prod(shape)) or not np.all(np.isfinite(x)):
            raise OptionError("taps", f"{int(np.prod(shape))} finite numbers", x.shape)
        return x.reshape(shape)

    def learning_filter(self, taps: np.ndarray) -> LearningFilter:
        """The taps as a :class:`~workbench.control.learning.LearningFilter`."""
        taps = self.taps_array(taps)
        return LearningFilter(taps) if self.scalar else LearningFilter(taps, tuple(self.powers))

    def response(self, taps: np.ndarray, omega: np.ndarray) -> np.ndarray:
        """``L(e^{jw})`` of the taps at ``omega`` (rad/sample): (K, m, m) complex."""
        t = self.taps_array(taps).reshape(self.powers.size, self.m, self.m)
        return np.einsum("ik,kab->iab", self.basis(omega), t)

    def error_map(
        self, taps: np.ndarray, omega: np.ndarray, P: np.ndarray | None = None
    ) -> np.ndarray:
        """``Q (I - P L)`` at ``omega`` (rad/sample): (K, m, m) complex."""
        w = np.atleast_1d(np.asarray(omega, float))
        P = self._shaped(self.pwy(w), w.size) if P is None else self._shaped(P, w.size)
        L = self.response(taps, w)
        Q = self.qfilter.response(w)
        return Q[:, None, None] * (np.eye(self.m) - P @ L)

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
            The taps (see :meth:`taps_array`).
        gamma : float, optional
            The solver's gamma, against which the violation is measured
            (default: the measured H-infinity norm, so only ``sigma_max(L) <= g``
            and ``gamma <= gamma_max`` count).
        g : float, optional
            The bound on L (default: the settings' ``g``).
        omega_r : float, optional
            Frequency of the convergence term, in rad/sample (default: the
            settings' ``omega_r``).

        Returns
        -------
        Evaluation
        """
        taps = self.taps_array(coefficients)
        g, w = self.values(g, omega_r)
        if self.scalar:
            L = self._phi @ taps
            resid = np.abs(self.Q * (1.0 - self.Pm[:, 0, 0] * L))
            r_w = complex(LearningFilter(taps).response(w))
            conv = abs(self.q_at(w) * (1.0 - self.pwy_at(w) * r_w))
            abs_l = np.abs(L)
            hinf, rho = float(resid.max()), float(resid.max())
        else:
            Lm = np.einsum("ik,kab->iab", self._phi, taps)
            E = self.Q[:, None, None] * (np.eye(self.m) - self.Pm @ Lm)
            hinf = float(np.linalg.svd(E, compute_uv=False)[:, 0].max())
            abs_l = np.linalg.svd(Lm, compute_uv=False)[:, 0]
            rho = float(np.abs(np.linalg.eigvals(E)).max(axis=1).max())
            conv = float(np.linalg.svd(self.error_map(taps, np.array([w])), compute_uv=False)[0, 0])
        gam = hinf if gamma is None else float(gamma)
        viol = [hinf - gam, gam - self.settings.gamma_max]
        if self.settings.bounded:
            viol.append(float(abs_l.max()) - g)
        return Evaluation(
            hinf=hinf,
            max_abs_L=float(abs_l.max()),
            convergence_at_omega_r=conv,
            violation=max(0.0, *viol),
            spectral_radius=rho,
        )

    def hinf_exact(self, coefficients: np.ndarray) -> ExactNorm | None:
        """``sup sigma_max(Q (I - P_wy L))`` over all frequencies, or None without :attr:`pwy_ss`.

        Parameters
        ----------
        coefficients : array_like
            The taps.

        Returns
        -------
        ExactNorm or None
            See :func:`workbench.design.hinfnorm.hinf_exact`; None also for an
            unstable or nearly defective P_wy.
        """
        if self.pwy_ss is None:
            return None
        from .hinfnorm import hinf_exact

        taps = self.taps_array(coefficients)
        try:
            return hinf_exact(self.pwy_ss, self.qfilter, taps, None if self.scalar else self.powers)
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
        """A rigorous lower bound on the optimum of (38) from approximate multipliers.

        SOCP: ``z`` and ``w`` are ``(2, K)`` multipliers of the residuals and of
        ``|L| <= g``, ``z_r`` ``(2,)`` that of the convergence term
        (:func:`workbench.design.dual.socp_bound`). m channels: ``(K, 4m, 4m)``
        multipliers of the matrix inequalities and ``(4m, 4m)`` for the
        convergence term (:func:`workbench.design.dual.sdp_bound`).

        Returns
        -------
        float
            The lower bound.
        """
        bound = socp_bound if self.scalar else sdp_bound
        return bound(self, z, w, z_r, g, omega_r)
