"""The fast MIDR build: exact integer matrices, exact residuals, no loss of accuracy.

The structural matrices are checked against the exact rationals of
:func:`workbench.model.midr._structural_matrices`; the refined solve against the
residual identity in exact rational arithmetic; the model's agreement with the
exact PDE (:mod:`workbench.model.exact`), order by order up to M = 12, against the
errors the earlier long-double build had (measured on the main branch before
the change, rounded up in the fourth digit).
"""

from fractions import Fraction

import numpy as np
import pytest

from workbench.model import exact
from workbench.model.midr import (
    MIDR,
    _local_constants,
    _refined_solve,
    _residual,
    _structural_integers,
    _structural_matrices,
)
from workbench.model.rod import Rod

#: omega (rad/s) of the study in studies/bernstein_order.py: DC, then up to Nyquist.
OMEGA = np.r_[0.0, np.logspace(-4, np.log10(np.pi), 120)]

#: Errors of the earlier build, Qdot_1 -> theta_mid_2: (max relative error for
#: omega <= 0.1 rad/s, max relative error up to Nyquist), by segments and order.
EARLIER = {
    4: {
        1: (3.649e0, 7.039e4),
        2: (6.543e-1, 2.951e4),
        3: (5.637e-1, 2.236e4),
        4: (5.147e-2, 1.400e4),
        5: (5.004e-2, 1.216e4),
        6: (2.065e-3, 7.849e3),
        7: (2.083e-3, 7.733e3),
        8: (5.318e-5, 4.246e3),
        9: (5.318e-5, 4.342e3),
        10: (9.236e-7, 1.892e3),
        11: (9.236e-7, 1.897e3),
        12: (1.165e-8, 6.548e2),
    },
    16: {
        1: (2.701e-1, 8.299e0),
        2: (2.002e-3, 2.583e0),
        3: (2.714e-3, 2.198e0),
        4: (1.250e-5, 3.795e-1),
        5: (1.267e-5, 3.943e-1),
        6: (3.196e-8, 3.414e-2),
        7: (3.195e-8, 3.427e-2),
        8: (5.059e-11, 1.805e-3),
        9: (5.061e-11, 1.803e-3),
        10: (1.392e-11, 6.389e-5),
        11: (4.147e-11, 6.389e-5),
        12: (5.287e-11, 1.638e-6),
    },
}

#: Below this relative error the frequency response's own evaluation (a solve with
#: (j omega I - A), condition up to 1e6 at M = 12 on 16 segments) is round-off:
#: differences there say nothing about the model.
EVALUATION_FLOOR = 1e-10


@pytest.mark.parametrize("M,S", [(1, 1), (3, 4), (5, 3), (12, 1), (7, 16), (12, 16)])
def test_integer_matrices_are_the_exact_rationals_times_L(M, S):
    L, _ = _local_constants(M)
    for exact_rows, ints in zip(
        _structural_matrices(M, S), _structural_integers(M, S), strict=True
    ):
        scaled = [[v * L for v in row] for row in exact_rows]
        assert all(v.denominator == 1 for row in scaled for v in row)
        assert np.array_equal(np.array(scaled, dtype=float), ints)
        assert np.abs(ints).max() < 2.0**34  # the bound the exact residual relies on


def test_residual_is_exact_where_a_float64_product_is_not():
    G, D, _ = _structural_integers(12, 4)
    X = np.linalg.solve(G, D)
    cols = [0, 7, 48]
    got = _residual(G, D, X)[:, cols]
    # the same residual in exact rational arithmetic
    Gf = [[Fraction(int(v)) for v in row] for row in G]
    Xf = [[Fraction(float(X[i, j])) for j in cols] for i in range(X.shape[0])]
    ref = np.array(
        [
            [
                float(
                    Fraction(int(D[i, cols[c]]))
                    - sum(g * x[c] for g, x in zip(Gf[i], Xf, strict=True))
                )
                for c in range(len(cols))
            ]
            for i in range(G.shape[0])
        ]
    )
    scale = np.abs(G) @ np.abs(X[:, cols])
    assert np.all(np.abs(got - ref) <= 1e-30 * scale + 1e-300)
    naive = D[:, cols] - G @ X[:, cols]
    assert np.max(np.abs(naive - ref) / scale) > 1e-20  # what plain float64 gets wrong


def test_refined_solve_satisfies_the_exact_equations_to_rounding():
    G, D, F = _structural_integers(12, 4)
    for R in (D, F):
        X = _refined_solve(G, R)
        # one more exact residual: what is left is the rounding of X to float64
        r = _residual(G, R, X)
        assert np.max(np.abs(r) / (np.abs(G) @ np.abs(X) + 1)) < 1e-15


def _errors(M: int, S: int) -> tuple[float, float]:
    rod = Rod.paper().with_params(segments=S)
    out = min(1, S - 1)
    A, B, C = MIDR(M).build(S).matrices(rod)
    n = A.shape[0]
    g = np.array([C[out] @ np.linalg.solve(1j * w * np.eye(n) - A, B[:, 0]) for w in OMEGA])
    ref = exact.transfer(rod, 1j * OMEGA, 1, rod.midpoints[out])
    rel = np.abs(g - ref) / np.abs(ref)
    return float(rel[OMEGA <= 0.1].max()), float(rel.max())


@pytest.mark.parametrize("S", sorted(EARLIER))
def test_agreement_with_the_exact_pde_is_no_worse_at_any_order(S):
    for M in range(1, 13):
        band, top = _errors(M, S)
        band0, top0 = EARLIER[S][M]
        assert band <= max(band0, EVALUATION_FLOOR), (M, S, band, band0)
        assert top <= max(top0, EVALUATION_FLOOR), (M, S, top, top0)
    # and the errors fall with M as MIDR should (the floor aside)
    assert _errors(12, S)[0] < 1e-4 * _errors(2, S)[0]


@pytest.mark.parametrize("M,S", [(1, 1), (3, 4), (7, 3), (12, 16)])
def test_numeric_matrices_are_the_jacobians_of_the_symbolic_model(M, S):
    rod = Rod.paper().with_params({"conductivity": 180.0}, segments=S)
    model = MIDR(M).build(S)
    A, B, C = model.matrices(rod)
    n, cols = model.n_states, model.n_states + S + 1
    eye = np.eye(cols)
    p = np.repeat(rod.parameter_vector()[:, None], cols, axis=1)
    AB = np.array(model.rhs.map(cols)(eye[:n], eye[n : n + S], eye[n + S :], p))
    assert A == pytest.approx(AB[:, :n], rel=1e-15, abs=1e-15 * np.abs(A).max())
    assert B == pytest.approx(AB[:, n:], rel=1e-15, abs=1e-15 * np.abs(B).max())
    theta = np.linspace(0.0, 1.0, n)
    assert C @ theta == pytest.approx(np.array(model.output(theta)).ravel(), rel=1e-15)


def _exact_residual(M: int, S: int, X: np.ndarray) -> float:
    """max |R - G X| / (|G| |X|) with G, R the exact rationals and X taken exactly."""
    G, D, F = _structural_matrices(M, S)
    R = [d + f for d, f in zip(D, F, strict=True)]
    n = len(G)
    cols = [0, n // 2, n - 1, n + S - 1]  # first, middle, last coefficient column; last heat flow
    Gf = [[float(v) for v in row] for row in G]
    worst = 0.0
    for c in cols:
        x = [Fraction(float(X[i, c])) for i in range(n)]
        for i in range(n):
            r = R[i][c] - sum((g * xi for g, xi in zip(G[i], x, strict=True)), Fraction(0))
            scale = sum(abs(g) * abs(float(xi)) for g, xi in zip(Gf[i], x, strict=True)) + 1e-300
            worst = max(worst, abs(float(r)) / scale)
    return worst


@pytest.mark.parametrize("M,S", [(14, 4), (22, 4), (30, 4), (8, 32)])
def test_orders_and_segments_beyond_the_float64_bounds_are_solved_exactly(M, S):
    """The float64 path needs <= 256 states and entries below 2^34; beyond, exact rationals.

    Every order up to MAX_ORDER and every segment count up to MAX_SEGMENTS builds (a
    fresh clone refused M >= 13 on 4 segments and any M >= 8 on 32 segments with a
    ValueError, and M >= 29 with an OverflowError); the solution satisfies the exact
    equations to the rounding of the result.
    """
    model = MIDR(M).build(S)
    X = np.hstack([model.K0, model.B0])
    assert np.all(np.isfinite(X))
    assert _exact_residual(M, S, X) < 1e-15


def test_the_exact_solve_is_the_float64_solve_where_both_apply():
    from workbench.model.midr import _exact_solve

    model = MIDR(12).build(4)
    fast = np.hstack([model.K0, model.B0])
    exact_ = _exact_solve(12, 4)
    scale = np.abs(exact_).max(axis=0)  # per column: exact zeros come out as 1e-31 in float64
    assert np.all(np.abs(exact_ - fast) <= 1e-14 * scale)


def test_the_highest_order_agrees_with_the_exact_pde_at_dc():
    """To the floor of the float64 evaluation: -C A^-1 B with cond(A) about 1e12 at M = 30."""
    rod = Rod.paper()
    A, B, C = MIDR(30).build(rod.segments).matrices(rod)
    g = float(-(C[1] @ np.linalg.solve(A, B[:, 0])))
    ref = exact.static_gain(rod, 1, 2)
    floor = 1e-15 * np.linalg.cond(A)
    assert abs(g - ref) / ref < max(10 * floor, 1e-10), (abs(g - ref) / ref, floor)
