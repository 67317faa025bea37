"""MIDR(M): the method of integro-differential relations with Bernstein polynomials.

One way to turn the rod's PDE into ODEs (Section II of the paper). On each of
the S segments the temperature is a Bernstein polynomial of degree M (6)-(7) in
the local coordinate of the segment; neighbouring segments share their end
coefficient (8). The ODEs come from the projections (9) of the residual (11)
of Fourier's law onto the Bernstein polynomials of degree M - 1 on every
segment, and from the global energy balance (10): ``S M + 1`` equations for
``S M + 1`` coefficients. For M = 3 and four segments that is the 13-state
model (13).

The equations are linear and have the form::

    kappa1 G dtheta/dt = -kappa2 G theta + lambda D theta + F Qdot + kappa2 G 1 theta_a,

where G, D, F are exact rational matrices of the local coordinates scaled by
the segment length. Solving for dtheta/dt once, in floating point, gives::

    dtheta/dt = -(kappa2/kappa1) theta + lambda/(kappa1 dz^2) K0 theta
                + 1/(kappa1 b h dz) F0 Qdot + (kappa2/kappa1) theta_a,

with K0 = G0^-1 D0 and F0 = G0^-1 F0' depending on M and S only. The
physical parameters stay CasADi symbols, so the same model serves any rod and
an FMU keeps them as parameters.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from fractions import Fraction
from functools import cache, cached_property
from math import lcm
from typing import TYPE_CHECKING, Any

import numpy as np
import scipy.linalg

from ..core import defaults
from ..core.errors import check_int
from ..systems.lti import Realization
from . import bernstein
from .rod import PARAMETERS, Rod

if TYPE_CHECKING:  # pragma: no cover
    import casadi as ca
    import control as ct

__all__ = ["MIDR", "MidrModel"]


@dataclass(frozen=True)
class MIDR:
    """The MIDR discretization of order M (the method; the rod is the problem).

    Parameters
    ----------
    order : int
        Bernstein polynomial degree M on each segment (1 to
        :data:`workbench.core.defaults.MAX_ORDER`).

    Examples
    --------
    >>> from workbench import MIDR, Rod
    >>> model = MIDR(order=3).build(Rod.paper().segments)
    >>> model.n_states
    13
    """

    order: int = defaults.ORDER

    def __post_init__(self) -> None:
        order = check_int("order", self.order, 1, defaults.MAX_ORDER)
        object.__setattr__(self, "order", order)

    def build(self, segments: int) -> MidrModel:
        """Build the symbolic model for a rod of ``segments`` segments (1 to MAX_SEGMENTS)."""
        return MidrModel(self.order, check_int("segments", segments, 1, defaults.MAX_SEGMENTS))


def _structural_matrices(M: int, S: int) -> tuple[list, list, list]:
    """Exact G0, D0, F0 of MIDR(M) on S unit segments, as lists of Fraction rows.

    Rows: for every segment i the M projections (9) (m = 0..M-1), then the
    balance (10). Columns of G0, D0: the global coefficients (8). Columns of
    F0: the segment heat flows. G0 multiplies ``kappa1 dtheta/dt + kappa2
    theta`` and is scaled by dz^2 (projection rows) and dz (balance row); D0
    multiplies ``lambda theta``; F0 multiplies ``Qdot / (b h)`` with scale dz
    (projection rows) and 1 (balance row).
    """
    n = S * M + 1
    G = [[Fraction(0)] * n for _ in range(n)]
    D = [[Fraction(0)] * n for _ in range(n)]
    F = [[Fraction(0)] * S for _ in range(n)]
    full = Fraction(1, M * (M + 1))  # int_0^1 B^(M-1)_m * (int over a whole segment of B^M_k)
    row = 0
    for i in range(S):
        for m in range(M):
            for j in range(i):  # segments left of i: their whole integral, constant in z
                for k in range(M + 1):
                    G[row][j * M + k] += full
                F[row][j] += Fraction(1, M)
            for k in range(M + 1):  # segment i: from its left edge up to z
                G[row][i * M + k] += bernstein.antiderivative_projection(M, k, m)
                D[row][i * M + k] += bernstein.derivative_weights(M, k, m)
            F[row][i] += Fraction(m + 1, M * (M + 1))  # int_0^1 zeta B^(M-1)_m
            row += 1
    for j in range(S):
        for k in range(M + 1):
            G[row][j * M + k] += bernstein.integral(M, k)
        F[row][j] += 1
    return G, D, F


def _to_longdouble(rows: list) -> np.ndarray:
    return np.array(
        [[np.longdouble(v.numerator) / np.longdouble(v.denominator) for v in r] for r in rows],
        dtype=np.longdouble,
    )


def _refined_solve_longdouble(G: list, R: list, steps: int = 2) -> np.ndarray:
    """``G^-1 R`` with residuals in long double: the earlier way, kept as a reference.

    The residual products ``G @ X`` in long double do not use BLAS, so their
    cost grows with the cube of the state count (and the Fraction entries are
    converted one by one); :func:`_refined_solve` replaces it.
    """
    Gl, Rl = _to_longdouble(G), _to_longdouble(R)
    G64 = Gl.astype(float)
    X = np.linalg.solve(G64, Rl.astype(float))
    for _ in range(steps):
        resid = Rl - Gl @ X.astype(np.longdouble)
        X = X + np.linalg.solve(G64, resid.astype(float))
    return X


@cache
def _local_constants(M: int) -> tuple[int, dict[str, np.ndarray]]:
    """The rationals of one segment's rows, times their common denominator L.

    Every entry of G0, D0 and F0 is a sum of these, so ``L G0``, ``L D0`` and
    ``L F0`` are integer matrices (at M = 12: L = 811246800, entries below
    2^34 on 16 segments), exact in float64.
    """
    antider = [
        [bernstein.antiderivative_projection(M, k, m) for k in range(M + 1)] for m in range(M)
    ]
    deriv = [[bernstein.derivative_weights(M, k, m) for k in range(M + 1)] for m in range(M)]
    full = Fraction(1, M * (M + 1))
    f_own = [Fraction(m + 1, M * (M + 1)) for m in range(M)]
    values = [full, Fraction(1, M), Fraction(1, M + 1), *f_own]
    values += [v for row in antider + deriv for v in row]
    L = 1
    for v in values:
        L = lcm(L, v.denominator)

    def scaled(rows: list) -> np.ndarray:  # exact below 2^53; only used then (see _fits)
        return np.array([[float(int(v * L)) for v in r] for r in rows])

    return L, {
        "antider": scaled(antider),  # (M, M + 1): G, own segment
        "deriv": scaled(deriv),  # (M, M + 1): D, own segment
        "full": scaled([[full]])[0, 0],  # G, segments to the left
        "f_left": scaled([[Fraction(1, M)]])[0, 0],  # F, segments to the left
        "f_own": scaled([f_own])[0],  # (M,): F, own segment
        "integral": scaled([[Fraction(1, M + 1)]])[0, 0],  # G, balance row
    }


def _structural_integers(M: int, S: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``L G0, L D0, L F0`` of :func:`_structural_matrices` as exact integers in float64."""
    L, c = _local_constants(M)
    n = S * M + 1
    G = np.zeros((n, n))
    D = np.zeros((n, n))
    F = np.zeros((n, S))
    for i in range(S):
        rows = slice(i * M, (i + 1) * M)
        for j in range(i):  # segments left of i: their whole integral, constant in z
            G[rows, j * M : j * M + M + 1] += c["full"]
            F[rows, j] += c["f_left"]
        G[rows, i * M : i * M + M + 1] += c["antider"]
        D[rows, i * M : i * M + M + 1] += c["deriv"]
        F[rows, i] += c["f_own"]
    for j in range(S):
        G[n - 1, j * M : j * M + M + 1] += c["integral"]
    F[n - 1, :] = L
    return G, D, F


def _split(X: np.ndarray, bits: int) -> tuple[np.ndarray, np.ndarray]:
    """``X = hi + lo`` column by column, ``hi`` on a grid of ``2^(e_j - bits)`` (exact)."""
    top = np.max(np.abs(X), axis=0)
    exp = np.frexp(np.where(top > 0, top, 1.0))[1]
    unit = np.ldexp(1.0, exp - bits)
    hi = np.round(X / unit) * unit
    return hi, X - hi


def _two_sum(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    s = a + b
    bb = s - a
    return s, (a - (s - bb)) + (b - bb)


def _residual(G: np.ndarray, R: np.ndarray, X: np.ndarray) -> np.ndarray:
    """``R - G X`` for integer ``G``, ``R`` (below 2^34), accurate to about 2^-100 ``|G||X|``.

    An error-free splitting (after Ozaki, Ogita, Oishi and Rump): G is cut into
    two 17-bit integer halves and X, column by column, into two slices of 28
    bits on a common grid and a rest, so that each product of a half and a
    slice is an exact float64 matrix product (below 2^53 on the grid, for up to
    2^8 states) and runs in BLAS; the exact products are summed with
    error-free transformations (TwoSum) and the sum is rounded once.
    """
    n = G.shape[1]
    if n > 256 or np.max(np.abs(G), initial=0.0) >= 2.0**34:  # pragma: no cover - see _fits
        raise ValueError("_residual: the exact splitting needs n <= 256 and |G| < 2^34")
    g_hi = np.floor(G / 2.0**17)
    g_lo = G - g_hi * 2.0**17
    g_hi *= 2.0**17
    x1, rest = _split(X, 27)
    x2, x3 = _split(rest, 27)
    terms = [R, -(g_hi @ x1), -(g_lo @ x1), -(g_hi @ x2), -(g_lo @ x2), -(G @ x3)]
    total = np.zeros_like(R)
    err = np.zeros_like(R)
    for t in terms:
        total, e = _two_sum(total, t)
        err += e
    return total + err


def _refined_solve(G: np.ndarray, R: np.ndarray, steps: int = 2) -> np.ndarray:
    """``G^-1 R`` in float64 for integer ``G``, ``R``, refined with exact residuals.

    G0 is ill conditioned for high M and many segments (about 2e9 at M = 12,
    S = 16), so a plain float64 solve loses digits; iterative refinement with
    residuals formed exactly (:func:`_residual`, float64 BLAS products) restores
    them. One LU factorisation serves the first solve and every refinement.
    """
    lu = scipy.linalg.lu_factor(G)
    X = scipy.linalg.lu_solve(lu, R)
    for _ in range(steps):
        dX = scipy.linalg.lu_solve(lu, _residual(G, R, X))
        X = X + dX
        if np.all(np.abs(dX) <= 2.0**-60 * np.abs(X)):  # nothing left to correct
            break
    return X


def _fits(G: np.ndarray, R: np.ndarray) -> bool:
    """Whether the float64 path is exact: the bounds of :func:`_residual` hold.

    It needs at most 256 states and integer entries below 2^34 (|R| below 2^53):
    beyond (about M >= 14 on 4 segments, or S M > 255) the model is solved in
    exact rational arithmetic by :func:`_exact_solve`.
    """
    return (
        G.shape[1] <= 256
        and float(np.max(np.abs(G))) < 2.0**34
        and (float(np.max(np.abs(R))) < 2.0**53)
    )


def _exact_solve(M: int, S: int) -> np.ndarray:
    """``G0^-1 [D0 F0]`` solved exactly over the rationals (FLINT), then rounded once.

    G0 grows ill conditioned with M (about 1e15 at M = 22, beyond 1e19 at M =
    30 on 4 segments), past what float64 refinement can correct, so the high
    orders are solved exactly: python-flint's ``fmpq_mat.solve`` (M = 30 on 32
    segments, 961 states: about 20 s), each entry then rounded to the nearest
    float64.
    """
    import flint  # the exact rationals of FLINT; only the high orders need it

    G, D, F = _structural_matrices(M, S)
    n = len(G)
    q = flint.fmpq
    Gq = flint.fmpq_mat(n, n, [q(v.numerator, v.denominator) for r in G for v in r])
    R = [dr + fr for dr, fr in zip(D, F, strict=True)]
    Rq = flint.fmpq_mat(n, len(R[0]), [q(v.numerator, v.denominator) for r in R for v in r])
    X = Gq.solve(Rq)
    exact = [float(Fraction(int(v.p), int(v.q))) for v in X.entries()]
    return np.array(exact).reshape(n, len(R[0]))


@dataclass(frozen=True)
class MidrModel:
    """The symbolic MIDR(M) model of a rod with S segments.

    Attributes
    ----------
    order, segments : int
        M and S.
    theta : casadi.SX
        Bernstein coefficients (the states), K, relative to the initial ambient
        temperature, ordered as in the paper: theta_{1,0}, ..., theta_{1,M},
        theta_{2,1}, ..., theta_{S,M}.
    qdot : casadi.SX
        Peltier heat flows Qdot_1 .. Qdot_S, W.
    theta_a : casadi.SX
        Ambient temperature, K.
    p : casadi.SX
        Physical parameters in the order of :data:`workbench.model.rod.PARAMETERS`, SI units.
    rhs : casadi.Function
        ``midr_rhs(theta, Qdot, theta_a, p) -> dtheta`` (K/s).
    output : casadi.Function
        ``midr_output(theta) -> theta_mid`` (K), the segment-midpoint temperatures.
    """

    order: int
    segments: int
    K0: np.ndarray = field(init=False, repr=False)
    B0: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        M, S = self.order, self.segments
        G0, D0, F0 = _structural_integers(M, S)  # times L, exact where _fits
        R0 = np.hstack([D0, F0])
        if _fits(G0, R0):
            X = _refined_solve(G0, R0)  # one factorisation for both
        else:
            X = _exact_solve(M, S)
        object.__setattr__(self, "K0", np.ascontiguousarray(X[:, : D0.shape[1]]))
        object.__setattr__(self, "B0", np.ascontiguousarray(X[:, D0.shape[1] :]))

    @cached_property
    def _symbolic(self) -> dict[str, Any]:
        """The CasADi symbols and functions, built on first use (CasADi imported then)."""
        import casadi as ca

        S = self.segments
        theta = ca.SX.sym("theta", self.n_states)
        qdot = ca.SX.sym("Qdot", S)
        theta_a = ca.SX.sym("theta_a")
        psyms = [ca.SX.sym(name) for name in PARAMETERS]
        length, width, height, density, c_p, alpha, lam = psyms
        p = ca.vertcat(*psyms)
        kappa1 = density * c_p
        kappa2 = alpha / height
        dz = length / S
        dtheta = (
            -(kappa2 / kappa1) * theta
            + lam / (kappa1 * dz**2) * ca.mtimes(ca.DM(self.K0), theta)
            + 1.0 / (kappa1 * width * height * dz) * ca.mtimes(ca.DM(self.B0), qdot)
            + (kappa2 / kappa1) * theta_a
        )
        y = ca.mtimes(ca.DM(self._output_matrix()), theta)
        rhs = ca.Function(
            "midr_rhs",
            [theta, qdot, theta_a, p],
            [dtheta],
            ["theta", "Qdot", "theta_a", "p"],
            ["dtheta"],
        )
        output = ca.Function("midr_output", [theta], [y], ["theta"], ["theta_mid"])
        return {
            "theta": theta,
            "qdot": qdot,
            "theta_a": theta_a,
            "p": p,
            "rhs": rhs,
            "output": output,
        }

    @property
    def theta(self) -> ca.SX:
        """The states (CasADi symbols)."""
        return self._symbolic["theta"]

    @property
    def qdot(self) -> ca.SX:
        """The heat flows Qdot_1 .. Qdot_S (CasADi symbols), W."""
        return self._symbolic["qdot"]

    @property
    def theta_a(self) -> ca.SX:
        """The ambient temperature (CasADi symbol), K."""
        return self._symbolic["theta_a"]

    @property
    def p(self) -> ca.SX:
        """The physical parameters (CasADi symbols), SI units."""
        return self._symbolic["p"]

    @property
    def rhs(self) -> ca.Function:
        """``midr_rhs(theta, Qdot, theta_a, p) -> dtheta`` (K/s)."""
        return self._symbolic["rhs"]

    @property
    def output(self) -> ca.Function:
        """``midr_output(theta) -> theta_mid`` (K)."""
        return self._symbolic["output"]

    @property
    def n_states(self) -> int:
        """Number of states, ``S M + 1``."""
        return self.segments * self.order + 1

    @cached_property
    def state_names(self) -> list[str]:
        """``theta_<segment>_<m>`` in state order (segments from 1, as in the paper)."""
        names = [f"theta_1_{k}" for k in range(self.order + 1)]
        for i in range(2, self.segments + 1):
            names += [f"theta_{i}_{k}" for k in range(1, self.order + 1)]
        return names

    @property
    def input_names(self) -> list[str]:
        """``Qdot_1 .. Qdot_S`` (W), then ``theta_a`` (K)."""
        return [f"Qdot_{i}" for i in range(1, self.segments + 1)] + ["theta_a"]

    @property
    def output_names(self) -> list[str]:
        """``theta_mid_1 .. theta_mid_S`` (K)."""
        return [f"theta_mid_{i}" for i in range(1, self.segments + 1)]

    def _output_matrix(self) -> np.ndarray:
        M, S = self.order, self.segments
        C = np.zeros((S, self.n_states))
        mid = bernstein.basis(M, 0.5)[0]
        for j in range(S):
            C[j, j * M : j * M + M + 1] = mid
        return C

    def coefficient_map(self) -> np.ndarray:
        """Index into ``theta`` of each local coefficient: shape (S, M + 1)."""
        M = self.order
        return np.array([[j * M + k for k in range(M + 1)] for j in range(self.segments)])

    def profile(self, theta: np.ndarray, rod: Rod, z: np.ndarray) -> np.ndarray:
        """Temperature theta~(z) (6) of the coefficients ``theta`` at positions ``z`` (m)."""
        theta = np.asarray(theta, dtype=float)
        z = np.asarray(z, dtype=float)
        seg = np.clip((z / rod.segment_length).astype(int), 0, self.segments - 1)
        zeta = z / rod.segment_length - seg
        basis = bernstein.basis(self.order, zeta)
        coeffs = theta[self.coefficient_map()[seg]]
        return np.sum(basis * coeffs, axis=1)

    def matrices(self, rod: Rod) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Numeric A (1/s), B = [B_Qdot (K/(W s)), E_theta_a (1/s)], C for ``rod``.

        The same expressions as :attr:`rhs` (the model is linear), evaluated in
        numpy: no CasADi graph is needed for numbers (tested against the
        Jacobian of :attr:`rhs`).
        """
        self._check_rod(rod)
        params = dict(zip(PARAMETERS, (float(v) for v in rod.parameter_vector()), strict=True))
        kappa1 = params["density"] * params["specific_heat"]
        kappa2 = params["convection"] / params["height"]
        dz = params["length"] / self.segments
        n = self.n_states
        A = -(kappa2 / kappa1) * np.eye(n) + params["conductivity"] / (kappa1 * dz**2) * self.K0
        b_q = 1.0 / (kappa1 * params["width"] * params["height"] * dz) * self.B0
        B = np.hstack([b_q, np.full((n, 1), kappa2 / kappa1)])
        return A, B, self._output_matrix()

    def realization(self, rod: Rod) -> Realization:
        """The continuous-time model (13) with all inputs and outputs, named, in numpy.

        Inputs ``Qdot_1 .. Qdot_S`` (W) and ``theta_a`` (K); outputs
        ``theta_mid_1 .. theta_mid_S`` (K); states as :attr:`state_names`.
        """
        A, B, C = self.matrices(rod)
        return Realization(
            A,
            B,
            C,
            np.zeros((C.shape[0], B.shape[1])),
            tuple(self.input_names),
            tuple(self.output_names),
            tuple(self.state_names),
            f"midr{self.order}x{self.segments}",
        )

    def state_space(self, rod: Rod) -> ct.StateSpace:
        """:meth:`realization` as a ``control.StateSpace`` (imports python-control)."""
        return self.realization(rod).to_control()

    def _check_rod(self, rod: Rod) -> None:
        if rod.segments != self.segments:
            raise ValueError(
                f"rod has {rod.segments} segments but the model was built for {self.segments}"
            )
