"""The MIMO ILC design problem: (38) with the largest singular value, apart from any solver.

L is an m x m matrix of non-causal FIR filters,
``L(q) = sum_k L_k q^k`` over the powers ``k = 1 - lag_taps, ..., taps``
(``taps`` forward shifts as in (27), and optionally ``lag_taps`` of
``q^0, q^-1, ...``), ``L_k`` real m x m. Q is the same zero-phase Butterworth
filter (26) on every channel. On the grid ``0 = w_1 < ... < w_K = pi``
(rad/sample) the problem is::

    minimize    gamma + c sigma_max(Q(w_r) (I - P(w_r) L(w_r)))
    subject to  sigma_max(Q(w_i) (I - P(w_i) L(w_i))) <= gamma <= gamma_max,
                sigma_max(L(w_i)) <= g                             (bounded methods),

with the three methods of :data:`workbench.design.METHODS` (c = 1 for
``proposed``). For m = 1 the largest singular value is the modulus and this
is problem (38) of :mod:`workbench.design.problem` exactly (tested: the
paper's designs (ii) and (iii)).

As in the SISO problem the taps are not the variables: ``vec(L_k) = T y``
with ``T`` from the SVD of the stacked real grid map ``x -> [Q P L; L / g]``,
in which the constraint map has orthonormal columns, so every backend meets the
same well-conditioned problem. :meth:`MimoDesignProblem.dual_bound` turns
approximate multipliers of the semidefinite form into a rigorous lower bound.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from ..control.qfilter import QFilter
from ..core import defaults
from ..core.errors import OptionError, check_int, check_positive, check_range
from ..design.problem import DesignSettings

__all__ = [
    "MimoDesignSettings",
    "MimoDesignProblem",
    "MimoGridData",
    "MimoEvaluation",
    "embed",
    "MAX_LAG_TAPS",
]

#: Most lag taps (powers q^0, q^-1, ...) of each entry of L.
MAX_LAG_TAPS = 100


@dataclass(frozen=True)
class MimoDesignSettings(DesignSettings):
    """Options of the MIMO design problem: those of (38) and the lag taps.

    Parameters
    ----------
    method, g, omega_r, taps, grid, q_order, cutoff_hz, gamma_max
        As in :class:`workbench.design.DesignSettings`; ``g`` bounds the
        largest singular value of L; ``taps`` is the number of forward shifts.
    lag_taps : int
        Number of taps ``q^0, q^-1, ..., q^(1 - lag_taps)`` of each entry of L
        (0 to :data:`MAX_LAG_TAPS`; 0, the default, is the paper's (27)).

    Notes
    -----
    The default ``g`` is :data:`workbench.core.defaults.MIMO_DESIGN_G` (5), not the
    SISO 20: see there. Pass ``g=20`` for the paper's SISO designs.
    """

    g: float = defaults.MIMO_DESIGN_G
    lag_taps: int = 0

    def __post_init__(self) -> None:
        super().__post_init__()
        object.__setattr__(self, "lag_taps", check_int("lag_taps", self.lag_taps, 0, MAX_LAG_TAPS))

    @property
    def powers(self) -> np.ndarray:
        """The powers k of ``q^k`` in L, ascending."""
        return np.arange(1 - self.lag_taps, self.taps + 1)

    def siso(self) -> DesignSettings:
        """The settings of one SISO problem (38) (the decentralised design; no lag taps)."""
        fields = {k: getattr(self, k) for k in DesignSettings.__dataclass_fields__}
        return DesignSettings(**fields)


def embed(M: np.ndarray) -> np.ndarray:
    """Real embedding ``[[X, -Y], [Y, X]]`` of complex ``M = X + jY`` along the last two axes.

    A Hermitian matrix is positive semidefinite if and only if its embedding is,
    and the embedding of a product is the product of the embeddings.
    """
    X, Y = M.real, M.imag
    top = np.concatenate([X, -Y], axis=-1)
    bottom = np.concatenate([Y, X], axis=-1)
    return np.concatenate([top, bottom], axis=-2)


@dataclass(frozen=True)
class MimoGridData:
    """The problem in the coordinates ``y`` (``x = T y``, x the taps as a vector).

    Parameters
    ----------
    T : numpy.ndarray
        ``(n_x, r)``, ``n_x = len(powers) m^2``; ``x.reshape(len(powers), m, m)`` are the L_k.
    A : numpy.ndarray
        ``(K, m, m, r)`` complex: ``Q (I - P L) = Q I - A y`` at each grid frequency.
    F : numpy.ndarray
        ``(K, m, m, r)`` complex: ``L = F y``.
    """

    T: np.ndarray
    A: np.ndarray
    F: np.ndarray

    @property
    def n(self) -> int:
        """Number r of free coordinates."""
        return int(self.T.shape[1])


@dataclass(frozen=True)
class MimoEvaluation:
    """A MIMO learning filter measured on the grid of a problem.

    Parameters
    ----------
    hinf : float
        Largest singular value of ``Q (I - P L)`` over the grid.
    max_abs_L : float
        Largest singular value of L over the grid.
    convergence_at_omega_r : float
        Largest singular value of ``Q (I - P L)`` at omega_r.
    violation : float
        Largest violation of a constraint on the grid with the given gamma.
    spectral_radius : float
        Largest spectral radius of ``Q (I - P L)`` over the grid.
    """

    hinf: float
    max_abs_L: float
    convergence_at_omega_r: float
    violation: float
    spectral_radius: float


class MimoDesignProblem:
    """The MIMO design problem on a frequency grid.

    Parameters
    ----------
    pwy : callable
        ``pwy(omega) -> (K, m, m) complex``: P_wy at normalised frequencies in rad/sample.
    settings : MimoDesignSettings, optional
        The options (the paper's design (iii) by default).
    sample_time : float
        T_s, s.
    omega, P : numpy.ndarray, optional
        The grid (default: ``settings.grid`` points in ``[0, pi]``) and P_wy on it.
    pwy_ss : tuple of numpy.ndarray, optional
        ``(A, B, C)`` of ``P_wy(z) = C (zI - A)^{-1} B`` (in ``z = e^{jw}``): the
        realisation :meth:`hinf_exact` needs.
    """

    def __init__(
        self,
        pwy: Callable[[np.ndarray], np.ndarray],
        settings: MimoDesignSettings | None = None,
        sample_time: float = defaults.SAMPLE_TIME,
        omega: np.ndarray | None = None,
        P: np.ndarray | None = None,
        pwy_ss: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
    ) -> None:
        self.pwy_ss = pwy_ss
        self.settings = settings if settings is not None else MimoDesignSettings()
        self.sample_time = check_positive("sample_time", sample_time, "s")
        self.pwy = pwy
        st = self.settings
        self.qfilter = QFilter(st.q_order, st.cutoff_hz, self.sample_time)
        self.omega = np.linspace(0.0, np.pi, st.grid) if omega is None else omega
        if P is not None:
            self.__dict__["P"] = np.asarray(P, complex)

    @classmethod
    def from_loop(
        cls, loop: object, settings: MimoDesignSettings | None = None
    ) -> MimoDesignProblem:
        """The problem for an inner loop with ``Pwy_normalised(omega)`` and ``sample_time``.

        A loop with ``A, B, C, Ks, N`` (:class:`~workbench.mimo.MimoInnerLoop`) also
        gives the realisation ``P_wy = C (zI - A + B Ks)^{-1} B N`` (separation principle).
        """
        ss = None
        if all(hasattr(loop, k) for k in ("A", "B", "C", "Ks", "N")):
            A, B, C, Ks, N = (
                np.asarray(getattr(loop, k), float) for k in ("A", "B", "C", "Ks", "N")
            )
            ss = (A - B @ Ks, B @ N, C)
        ts = float(loop.sample_time)  # type: ignore[attr-defined]

        def pwy(omega: np.ndarray) -> np.ndarray:
            return loop.Pwy(np.asarray(omega, float) / ts, squeeze=False)  # type: ignore[attr-defined]

        return cls(pwy, settings, ts, pwy_ss=ss)

    def on_frequencies(self, omega: np.ndarray, P: np.ndarray | None = None) -> MimoDesignProblem:
        """The same problem on other frequencies (a working set); ``settings.grid`` follows."""
        from dataclasses import replace

        w = np.asarray(omega, float).reshape(-1)
        if w.size < 2 or np.unique(w).size != w.size or w.min() < 0 or w.max() > np.pi:
            raise OptionError("omega", "at least 2 distinct frequencies in [0, pi]", w.size)
        return MimoDesignProblem(
            self.pwy, replace(self.settings, grid=w.size), self.sample_time, w, P, self.pwy_ss
        )

    def hinf_exact(self, taps: np.ndarray):  # noqa: ANN201 - ExactNorm or None
        """``sup sigma_max(Q (I - P L))`` over all frequencies (:mod:`workbench.mimo.hinfnorm`).

        None without :attr:`pwy_ss`.
        """
        from .hinfnorm import hinf_exact

        return hinf_exact(self, taps)

    # -- the grid -------------------------------------------------------------------------
    @cached_property
    def P(self) -> np.ndarray:
        """P_wy on the grid, (K, m, m) complex."""
        P = np.asarray(self.pwy(self.omega), complex)
        if P.ndim == 1:
            P = P[:, None, None]
        if P.ndim != 3 or P.shape[0] != self.omega.size or P.shape[1] != P.shape[2]:
            raise OptionError("pwy", "a response of shape (K, m, m)", P.shape)
        return P

    @property
    def m(self) -> int:
        """Number of channels."""
        return int(self.P.shape[1])

    @cached_property
    def Q(self) -> np.ndarray:
        """The Q-filter's (real) response on the grid, (K,)."""
        return self.qfilter.response(self.omega)

    @property
    def powers(self) -> np.ndarray:
        """Powers k of ``q^k`` in L."""
        return self.settings.powers

    def basis(self, omega: np.ndarray) -> np.ndarray:
        """``e^{j k w}`` for every power k: shape (K, len(powers))."""
        w = np.atleast_1d(np.asarray(omega, float))
        return np.exp(1j * np.multiply.outer(w, self.powers))

    @cached_property
    def _phi(self) -> np.ndarray:
        return self.basis(self.omega)

    def _maps(self, omega: np.ndarray, P: np.ndarray, Q: np.ndarray):
        """The complex maps from the taps x to ``Q P L`` and ``L``: (K, m, m, n_x) each."""
        m, phi = P.shape[1], self.basis(omega)
        eye = np.eye(m)
        # x index (k, a, b) is L_k[a, b]; (P L)[r, c] = sum_a P[r, a] L[a, c]
        a = np.einsum("i,ik,ira,cb->irckab", Q, phi, P, eye).reshape(omega.size, m, m, -1)
        f = np.einsum("ik,ra,cb->irckab", phi, eye, eye).reshape(omega.size, m, m, -1)
        return a, f

    @cached_property
    def data(self) -> MimoGridData:
        """The grid maps in the coordinates y (see the module notes)."""
        st, m = self.settings, self.m
        a, f = self._maps(self.omega, self.P, self.Q)
        K, nx = self.omega.size, a.shape[-1]
        # Column c of Q P L and of L depends only on the taps of column c of L: the stacked map
        # is block diagonal, and so is an SVD of it (one per column), which keeps each entry
        # of Q (I - P L) a function of m * len(powers) coordinates, not all (sparse cone programs)
        column = np.arange(nx) % m  # x index (k, a, b) is L_k[a, b]
        parts = []
        for c in range(m):
            cols = column == c
            rows = [a.real[:, :, c][..., cols], a.imag[:, :, c][..., cols]]
            if st.bounded:
                rows += [f.real[:, :, c][..., cols] / st.g, f.imag[:, :, c][..., cols] / st.g]
            u, sv, vt = np.linalg.svd(np.vstack([x.reshape(-1, cols.sum()) for x in rows]), False)
            parts.append((cols, u, sv, vt))
        top = max(float(sv[0]) for _, _, sv, _ in parts)
        T_cols, A_cols, F_cols = [], [], []
        for c, (cols, u, sv, vt) in enumerate(parts):
            keep = sv > top * 1e-13
            Tc = np.zeros((nx, int(keep.sum())))
            Tc[cols] = vt[keep].T / sv[keep]
            uc = u[:, keep].reshape(-1 if not st.bounded else 4, K, m, int(keep.sum()))
            Ac = np.zeros((K, m, m, Tc.shape[1]), complex)
            Ac[:, :, c] = uc[0] + 1j * uc[1]
            if st.bounded:
                Fc = np.zeros_like(Ac)
                Fc[:, :, c] = (uc[2] + 1j * uc[3]) * st.g
            else:
                Fc = (f.reshape(-1, nx) @ Tc).reshape(K, m, m, Tc.shape[1])
            T_cols.append(Tc)
            A_cols.append(Ac)
            F_cols.append(Fc)
        return MimoGridData(
            T=np.hstack(T_cols), A=np.concatenate(A_cols, -1), F=np.concatenate(F_cols, -1)
        )

    def convergence_map(self, omega_r: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        """``(B_r, A_r)``: ``Q (I - P L)`` at omega_r is ``B_r - A_r y``; (m, m) and (m, m, r)."""
        _, w = self.values(None, omega_r)
        wr = np.array([w])
        P = np.asarray(self.pwy(wr), complex).reshape(1, self.m, self.m)
        q = self.qfilter.response(wr)
        a, _ = self._maps(wr, P, q)
        return q[0] * np.eye(self.m, dtype=complex), (a[0] @ self.data.T)

    # -- measuring ------------------------------------------------------------------------
    def values(self, g: float | None = None, omega_r: float | None = None) -> tuple[float, float]:
        """``g`` and ``omega_r`` validated, the settings' values where not given."""
        st = self.settings
        g = st.g if g is None else check_positive("g", g)
        w = st.omega_r if omega_r is None else check_range("omega_r", omega_r, 0.0, np.pi)
        return g, w

    def taps_array(self, x: np.ndarray) -> np.ndarray:
        """The taps vector (or array) as ``(len(powers), m, m)``."""
        x = np.asarray(x, float)
        shape = (self.powers.size, self.m, self.m)
        if x.size != int(np.prod(shape)) or not np.all(np.isfinite(x)):
            raise OptionError("taps", f"{int(np.prod(shape))} finite numbers", x.shape)
        return x.reshape(shape)

    def response(self, taps: np.ndarray, omega: np.ndarray) -> np.ndarray:
        """``L(e^{jw})`` of the taps at ``omega`` (rad/sample): (K, m, m) complex."""
        return np.einsum("ik,kab->iab", self.basis(omega), self.taps_array(taps))

    def error_map(
        self, taps: np.ndarray, omega: np.ndarray, P: np.ndarray | None = None
    ) -> np.ndarray:
        """``Q (I - P L)`` at ``omega`` (rad/sample): (K, m, m) complex."""
        w = np.atleast_1d(np.asarray(omega, float))
        P = np.asarray(self.pwy(w), complex).reshape(w.size, self.m, self.m) if P is None else P
        L = self.response(taps, w)
        Q = self.qfilter.response(w)
        return Q[:, None, None] * (np.eye(self.m) - P @ L)

    def evaluate(
        self,
        taps: np.ndarray,
        gamma: float | None = None,
        g: float | None = None,
        omega_r: float | None = None,
    ) -> MimoEvaluation:
        """Measure the taps on the grid (largest singular values and spectral radius)."""
        taps = self.taps_array(taps)
        g, w = self.values(g, omega_r)
        L = np.einsum("ik,kab->iab", self._phi, taps)
        E = self.Q[:, None, None] * (np.eye(self.m) - self.P @ L)
        sv_e = np.linalg.svd(E, compute_uv=False)[:, 0]
        sv_l = np.linalg.svd(L, compute_uv=False)[:, 0]
        rho = np.abs(np.linalg.eigvals(E)).max(axis=1)
        conv = float(np.linalg.svd(self.error_map(taps, np.array([w])), compute_uv=False)[0, 0])
        hinf = float(sv_e.max())
        gam = hinf if gamma is None else float(gamma)
        viol = [hinf - gam, gam - self.settings.gamma_max]
        if self.settings.bounded:
            viol.append(float(sv_l.max()) - g)
        return MimoEvaluation(
            hinf=hinf,
            max_abs_L=float(sv_l.max()),
            convergence_at_omega_r=conv,
            violation=max(0.0, *viol),
            spectral_radius=float(rho.max()),
        )

    # -- the certificate -------------------------------------------------------------------
    def dual_bound(
        self,
        Z: np.ndarray,
        W: np.ndarray | None = None,
        Z_r: np.ndarray | None = None,
        g: float | None = None,
        omega_r: float | None = None,
    ) -> float:
        """A rigorous lower bound on the optimum from approximate LMI multipliers.

        The semidefinite form poses, at every grid frequency, ``M_i = [[gamma I,
        E_i], [E_i^T, gamma I]] >= 0`` with ``E_i`` the real embedding of
        ``Q (I - P L)`` (``2m x 2m``), ``[[g I, L_i], [L_i^T, g I]] >= 0`` and
        ``[[t I, E_r], [E_r^T, t I]] >= 0``. For multipliers ``Z_i, W_i, Z_r >= 0``
        whose off-diagonal blocks ``Z_i12`` make the Lagrangian independent of
        y, weak duality gives::

            -2 sum_i <Z_i12, B_i> - 2 <Z_r12, B_r> - g sum_i tr W_i
            - gamma_max max(0, sum_i tr Z_i - 1),

        with ``tr Z_r <= 1`` and ``B_i`` the embedding of ``Q_i I``. A solver's
        multipliers satisfy the y-condition only to its tolerance: it is
        restored exactly by a least-norm correction of the off-diagonal blocks
        (well conditioned in y), and positive semidefiniteness by adding
        ``mu_i I`` (the off-diagonal maps have no trace, so the correction
        stays exact), whose cost the bound pays.

        Parameters
        ----------
        Z : numpy.ndarray
            ``(K, 4m, 4m)`` multipliers of the error LMIs.
        W : numpy.ndarray, optional
            ``(K, 4m, 4m)`` multipliers of the bound on L (bounded methods).
        Z_r : numpy.ndarray, optional
            ``(4m, 4m)`` multiplier of the convergence term (``proposed``).
        g, omega_r : float, optional
            The values solved for.

        Returns
        -------
        float
        """
        st, d, m = self.settings, self.data, self.m
        g, omega_r = self.values(g, omega_r)
        h = 2 * m
        Ae = embed(np.moveaxis(d.A, -1, 1))  # (K, r, 2m, 2m)
        Fe = embed(np.moveaxis(d.F, -1, 1))
        Z = 0.5 * (Z + np.swapaxes(Z, -1, -2))
        z12 = Z[:, :h, h:]
        Wb = W if st.bounded and W is not None else None
        w12 = (0.5 * (Wb + np.swapaxes(Wb, -1, -2)))[:, :h, h:] if Wb is not None else None
        bound = 0.0
        # y-condition: 2 sum <Z12, Ae_r> + 2 <Zr12, Ar_r> - 2 sum <W12, Fe_r> = 0
        rho = -2 * np.einsum("kab,krab->r", z12, Ae)
        if st.convergence_term and Z_r is not None:
            B_r, A_r = self.convergence_map(omega_r)
            Zr = 0.5 * (Z_r + Z_r.T)
            lo = np.linalg.eigvalsh(Zr)[0]
            if lo < 0:
                Zr = Zr - lo * np.eye(Zr.shape[0])
            tr = float(np.trace(Zr))
            if tr > 1.0:
                Zr = Zr / tr
            zr12 = Zr[:h, h:]
            Are = embed(np.moveaxis(A_r, -1, 0))
            rho -= 2 * np.einsum("ab,rab->r", zr12, Are)
            bound -= 2 * float(np.sum(zr12 * embed(B_r)))
        if w12 is not None:
            rho += 2 * np.einsum("kab,krab->r", w12, Fe)
        # least-norm correction of the off-diagonal blocks (their entries as one vector)
        r = d.n
        cols = [2 * Ae.transpose(1, 0, 2, 3).reshape(r, -1)]
        if Wb is not None:
            cols.append(-2 * Fe.transpose(1, 0, 2, 3).reshape(r, -1))
        mat = np.hstack(cols)  # (r, entries): rho = mat @ delta
        delta = mat.T @ np.linalg.lstsq(mat @ mat.T, rho, rcond=None)[0]
        K = Z.shape[0]
        dz = delta[: K * h * h].reshape(K, h, h)
        Z = Z.copy()
        Z[:, :h, h:] += dz
        Z[:, h:, :h] += np.swapaxes(dz, -1, -2)
        lo = np.minimum(np.linalg.eigvalsh(Z)[:, 0], 0.0)
        trace_z = float(np.trace(Z, axis1=1, axis2=2).sum() - 2 * h * lo.sum())
        B = embed(self.Q[:, None, None] * np.eye(m))
        bound -= 2 * float(np.sum(Z[:, :h, h:] * B))
        if Wb is not None:
            W = 0.5 * (Wb + np.swapaxes(Wb, -1, -2))
            dw = delta[K * h * h :].reshape(K, h, h)
            W[:, :h, h:] += dw
            W[:, h:, :h] += np.swapaxes(dw, -1, -2)
            low = np.minimum(np.linalg.eigvalsh(W)[:, 0], 0.0)
            trace_w = float(np.trace(W, axis1=1, axis2=2).sum() - 2 * h * low.sum())
            bound -= g * trace_w
        bound -= st.gamma_max * max(0.0, trace_z - 1.0)
        return bound
