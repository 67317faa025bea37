"""The truth plant of a study: exact sampled-data responses and the convergence margin.

A design is made on a model (MIDR(M) of the nominal rod, its minimal
realisation, the inner loop of :mod:`workbench.control.innerloop`); the question a
robustness study asks is whether the ILC law still converges monotonically
when the same controller runs on the *real* rod, whose parameters differ.
Condition (29) on the real rod is::

    margin = max_w |Q(e^{jw}) (1 - P_true(e^{jw}) L(e^{jw}))| < 1,

with ``P_true`` the closed-loop response from w to y of the inner loop
(K_s, K_L, N designed on the model) around the sampled truth plant.

The sampled truth plant is exact, not a finer approximation. The PDE's
transfer function from ``Qdot_i`` to the temperature at ``z`` is the cosine
modal series of :func:`workbench.model.exact.transfer_series`, a sum of first-order
modes ``r_n / (s - p_n)`` with real poles ``p_n = -(kappa2 + lambda k_n^2) / kappa1``.
A zero-order hold acts mode by mode, so the sampled plant is::

    G_d(q) = sum_n r_n (e^{p_n T} - 1) / p_n / (q - e^{p_n T}).

Every mode with ``e^{p_n T}`` below 1e-18 contributes ``r_n / (-p_n) q^-1``
to rounding; those infinitely many terms add up to ``q^-1`` times the static
gain of the PDE minus that of the modes kept, and the static gain is known in
closed form (:func:`workbench.model.exact.static_gain`). So a finite sum plus one
exactly known term gives the sampled PDE to rounding at every frequency. A
MIDR(M) truth plant is treated the same way through the eigenvalues of its
state matrix (all real and negative).

The controller of the inner loop is linear: ``u = C_w(q) w - C_y(q) y`` with::

    A_c = A_a - B_a K - K_L C_a,   K = [K_s, 1],
    C_w(q) = N (1 - K (qI - A_c)^-1 B_a),   C_y(q) = K (qI - A_c)^-1 K_L,

so ``P_true = G_d C_w / (1 + G_d C_y)`` (evaluated in a form without the
controller's pole at ``q = 1``, see :func:`loop_response`). With ``G_d`` the design model this is
the loop's own ``P_wy`` (tested), with the true plant it is the response the
ILC law sees on the rig.

A study asks the margin of one design on many truth plants (1000 rods, 1e5
frequencies each). :class:`MarginGrid` keeps what does not depend on the plant
(the loop's terms, ``Q`` and ``L`` on the grid) and finds the maximum in two
passes: a cheap evaluation of the plant (its fast modes summed as one short
polynomial in ``q^-1``, with a bound on the error) tells the few points where the
maximum can be, and only those are computed exactly, by the operations the
whole grid uses, so that the margin and its frequency are those of the whole
grid to the last bit (:func:`convergence_margin` computes every point).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..core import defaults
from ..core.errors import OptionError, RunFailure, check_int, check_positive
from . import exact
from .rod import Rod

__all__ = [
    "ModalPlant",
    "exact_plant",
    "midr_plant",
    "LoopGrid",
    "loop_response",
    "MarginGrid",
    "convergence_margin",
]

#: Modes whose discrete pole ``e^{p T}`` is below this are lumped into one delay term.
_NEGLIGIBLE = 1e-18
#: Most modes the exact series keeps (a tiny T_s needs many).
_MAX_MODES = 200_000
#: Every point of a grid.
_ALL = slice(None)
#: The cheap evaluation's series is cut where its rest is below this, relative to sum |g|/(1-|p|).
_SERIES_TOLERANCE = 1e-15
#: Cost of a mode summed as it is (subtract, divide, add) in terms of a Horner step (multiply, add).
_DIVIDE_COST = 3.5
#: Rounding allowed for in |Q (1 - P L)|, relative to max |Q (1 - P L)| + |Q| (1 + |P L|): far above
#: it (1e-13 at most, measured), far below the differences that tell grid points apart.
_SLACK = 1e-9
#: Largest share of the grid evaluated exactly by MarginGrid.margin (else: every point).
_MOST_EXACT = 0.05
#: Fewest points evaluated exactly together: numpy multiplies the complex numbers of an array
#: of one element by another loop than those of longer arrays, which rounds differently.
_FEWEST_EXACT = 8

#: Segments of a truth plant's channels: one (int) or several (a sequence).
Segments = int | Sequence[int]


@dataclass(frozen=True)
class ModalPlant:
    """A sampled plant as a sum of first-order modes plus a one-sample delay term.

    ``G_d(q) = sum_i gains_i / (q - poles_i) + delay_gain / q``: one channel
    (``gains`` of shape (n,), ``delay_gain`` a number) or p outputs and m inputs
    (``gains`` (n, p, m), ``delay_gain`` (p, m); all entries share the poles, as the
    entries of the PDE's transfer matrix do).

    Parameters
    ----------
    poles : numpy.ndarray
        Discrete poles ``e^{p_i T}`` (real, in (0, 1)).
    gains : numpy.ndarray
        Their residues ``r_i (e^{p_i T} - 1) / p_i``, K/W.
    delay_gain : float or numpy.ndarray
        Gain of the lumped fast modes, K/W (0 if none).
    sample_time : float
        T_s, s.
    name : str
        What it is, for reports.
    """

    poles: np.ndarray
    gains: np.ndarray
    delay_gain: Any
    sample_time: float
    name: str

    @property
    def siso(self) -> bool:
        """Whether the plant has one channel (``gains`` of shape (n,))."""
        return np.ndim(self.gains) == 1

    def response(self, omega: np.ndarray) -> np.ndarray:
        """``G_d(e^{j omega})`` at normalised frequencies ``omega`` (rad/sample), K/W."""
        return self.at(np.exp(1j * np.atleast_1d(np.asarray(omega, dtype=float))))

    def at(self, q: np.ndarray) -> np.ndarray:
        """``G_d(q)`` at points ``q`` of the complex plane, K/W: (len(q),) or (len(q), p, m).

        One channel: the modes are added one after the other, in place (no
        temporary per mode), each value by the same operations whatever the other
        points are: the value at a point does not depend on the array it is part of.
        """
        q = np.asarray(q, dtype=complex)
        if not self.siso:
            gains = np.asarray(self.gains, float)
            n, p, m = gains.shape
            modes = (1.0 / np.subtract.outer(q.reshape(-1), self.poles)) @ gains.reshape(n, p * m)
            out = modes.reshape(-1, p, m)
            out += np.multiply.outer(1.0 / q.reshape(-1), np.asarray(self.delay_gain, float))
            return out.reshape(q.shape + (p, m))
        out = self.delay_gain / q
        term = np.empty_like(out)
        for g, p in zip(self.gains, self.poles, strict=True):
            np.subtract(q, p, out=term)
            np.divide(g, term, out=term)
            np.add(out, term, out=out)
        return out

    @property
    def dc_gain(self) -> Any:
        """Static gain ``G_d(1)``, K/W (the continuous plant's, since a ZOH keeps it);
        a (p, m) matrix for several channels."""
        if not self.siso:
            scale = 1.0 / (1.0 - np.asarray(self.poles))
            return np.asarray(self.delay_gain) + np.einsum("n,npm->pm", scale, self.gains)
        return float(self.delay_gain + np.sum(self.gains / (1.0 - self.poles)))


def _lumped(r: np.ndarray, p: np.ndarray, static: float, ts: float, name: str) -> ModalPlant:
    """Discretise the modes ``r / (s - p)`` (p < 0) with a ZOH; ``static`` is the full DC gain."""
    mu = np.exp(p * ts)
    keep = mu >= _NEGLIGIBLE
    gains = r[keep] * np.expm1(p[keep] * ts) / p[keep]
    delay = static - float(np.sum(r[keep] / -p[keep]))
    return ModalPlant(mu[keep], gains, delay, ts, name)


def _channels(
    entry: Callable[[int, int], ModalPlant], inputs: Segments, outputs: Segments
) -> ModalPlant:
    """``entry(i, j)`` for one channel; for sequences of segments the (outputs, inputs)
    matrix of the entries (which share their poles)."""
    if np.ndim(inputs) == 0 and np.ndim(outputs) == 0:
        return entry(inputs, outputs)  # type: ignore[arg-type]
    ins = [int(i) for i in np.atleast_1d(inputs)]
    outs = [int(j) for j in np.atleast_1d(outputs)]
    rows = [[entry(i, j) for i in ins] for j in outs]
    first = rows[0][0]
    for e in (e for row in rows for e in row):
        if not np.array_equal(e.poles, first.poles):  # pragma: no cover - one rod, one spectrum
            raise RunFailure(f"{first.name}: the entries of the channel set differ in their poles")
    gains = np.stack([np.stack([e.gains for e in row], axis=-1) for row in rows], axis=-2)
    delay = np.array([[e.delay_gain for e in row] for row in rows], float)
    name = f"{first.name}, heaters {ins} to midpoints {outs}"
    return ModalPlant(first.poles, gains, delay, first.sample_time, name)


def exact_plant(
    rod: Rod,
    input_segment: Segments = defaults.INPUT_SEGMENT,
    output_segment: Segments = defaults.OUTPUT_SEGMENT,
    sample_time: float = defaults.SAMPLE_TIME,
) -> ModalPlant:
    """The exact sampled (ZOH) response of the PDE from ``Qdot_i`` to ``theta_mid_j``.

    Parameters
    ----------
    rod : Rod
        The rod (the truth, perturbed or not).
    input_segment, output_segment : int or sequence of int
        Heated segment and the segment whose midpoint is measured (from 1); sequences
        of segments (as many outputs as inputs, or any) give the transfer matrix from
        those heaters to those midpoints (``gains`` (n, outputs, inputs)).
    sample_time : float
        T_s, s.

    Returns
    -------
    ModalPlant
    """
    ts = check_positive("sample_time", sample_time, "s")
    return _channels(lambda i, j: _exact_entry(rod, i, j, ts), input_segment, output_segment)


def _exact_entry(rod: Rod, input_segment: int, output_segment: int, ts: float) -> ModalPlant:
    """:func:`exact_plant` of one channel."""
    i = rod.check_segment("input_segment", input_segment)
    j = rod.check_segment("output_segment", output_segment)
    length, k1 = rod.length, rod.kappa1
    a, b = rod.edges[i], rod.edges[i + 1]
    z = rod.midpoints[j]
    f0 = 1.0 / (rod.width * rod.height * rod.segment_length)
    # modes kept: e^{p_n T} >= 1e-18, p_n = -(kappa2 + lambda (n pi / l)^2) / kappa1
    rate = -np.log(_NEGLIGIBLE) / ts * k1  # kappa2 + lambda k_n^2 above this is negligible
    n_max = int(np.sqrt(max(rate - rod.kappa2, 0.0) / rod.conductivity) * length / np.pi) + 2
    if n_max > _MAX_MODES:
        raise RunFailure(
            f"exact PDE: {n_max} modes matter at T_s = {ts:g} s for this rod "
            f"(at most {_MAX_MODES}); lambda = {rod.conductivity:g} W/(m K)"
        )
    n = np.arange(1, n_max + 1)
    kn = n * np.pi / length
    proj = f0 * (np.sin(kn * b) - np.sin(kn * a)) / kn * (2.0 / length) * np.cos(kn * z)
    r = np.r_[f0 * (b - a) / length, proj] / k1
    p = -np.r_[rod.kappa2, rod.kappa2 + rod.conductivity * kn**2] / k1
    static = exact.static_gain(rod, input_segment, output_segment)
    return _lumped(r, p, static, ts, "exact PDE, ZOH mode by mode")


def midr_plant(
    rod: Rod,
    order: int,
    segments: int,
    input_segment: Segments = defaults.INPUT_SEGMENT,
    output_segment: Segments = defaults.OUTPUT_SEGMENT,
    sample_time: float = defaults.SAMPLE_TIME,
) -> ModalPlant:
    """The sampled response of MIDR(``order``) on ``segments`` equal segments of ``rod``.

    ``segments`` is an odd multiple k of ``rod.segments``: each Peltier element
    covers k MIDR segments (its heat flow split evenly) and the sensor sits at
    the midpoint of the middle one.

    Parameters
    ----------
    rod : Rod
        The rod; its ``segments`` are the Peltier elements.
    order : int
        Bernstein order M (>= 1).
    segments : int
        MIDR segments, an odd multiple of ``rod.segments``.
    input_segment, output_segment : int or sequence of int
        Peltier element of the input and segment of the sensor (from 1); sequences:
        the transfer matrix (as for :func:`exact_plant`).
    sample_time : float
        T_s, s.

    Returns
    -------
    ModalPlant
    """
    ts = check_positive("sample_time", sample_time, "s")
    segments = check_int("truth_segments", segments, 1, defaults.MAX_SEGMENTS)
    return _channels(
        lambda i, j: _midr_entry(rod, order, segments, i, j, ts), input_segment, output_segment
    )


def _midr_entry(
    rod: Rod, order: int, segments: int, input_segment: int, output_segment: int, ts: float
) -> ModalPlant:
    """:func:`midr_plant` of one channel."""
    from .midr import MIDR

    i = rod.check_segment("input_segment", input_segment)
    j = rod.check_segment("output_segment", output_segment)
    k, rem = divmod(segments, rod.segments)
    if rem or k % 2 == 0:
        raise OptionError(
            "truth_segments", f"an odd multiple of segments = {rod.segments}", segments
        )
    fine = rod.with_params(segments=segments)
    a, bq, c = MIDR(order).build(segments).matrices(fine)
    b = bq[:, i * k : (i + 1) * k].sum(axis=1) / k
    c = c[j * k + k // 2]
    lam, v = np.linalg.eig(a)
    if np.max(np.abs(lam.imag)) > 1e-9 * np.max(np.abs(lam)) or np.max(lam.real) >= 0:
        raise OptionError("truth_order", "an order whose MIDR modes are real and stable", order)
    lam = lam.real
    v = v.real
    r = (c @ v) * np.linalg.solve(v, b)
    static = float(c @ np.linalg.solve(-a, b))
    return _lumped(r, lam, static, ts, f"MIDR({order}) on {segments} segments, ZOH by mode")


def _bilinear(F: np.ndarray, rows: np.ndarray, cols: np.ndarray, q: np.ndarray) -> np.ndarray:
    """``x_a^T (qI - F)^-1 y_b`` for every row x_a, column y_b and q: shape (a, b, len(q))."""
    lam, V = np.linalg.eig(F)
    if np.linalg.cond(V) < 1e8:
        left, right = rows @ V, np.linalg.solve(V, cols)
        out = np.zeros((rows.shape[0], cols.shape[1], q.size), dtype=complex)
        for k, p in enumerate(lam):
            out += np.multiply.outer(np.outer(left[:, k], right[k]), 1.0 / (q - p))
        return out
    eye = np.eye(F.shape[0])
    return np.stack([rows @ np.linalg.solve(qq * eye - F, cols) for qq in q], axis=-1)


class LoopGrid:
    """The inner loop's part of ``P_true`` on a grid ``q = e^{j omega}``, plant apart.

    The observer's disturbance states integrate (their eigenvalues are exactly 1),
    so ``C_w`` and ``C_y`` have poles at ``q = 1``; with
    ``F = A - B K_s - K_L1 C`` and ``R = (qI - F)^-1`` the factor ``q - 1``
    cancels exactly. One channel::

        P = G N ((q - 1)(1 - K_s R B) + K_L2 C R B)
            / ((q - 1)(1 + G K_s R K_L1) + G K_L2 (1 - C R K_L1)),

    m channels (G and P m x m, the same terms as matrices)::

        P = G ((q - 1) I + D_y G)^-1 N_w N,
        N_w = (q - 1)(I - K_s R B) + K_L2 C R B,
        D_y = (q - 1) K_s R K_L1 + K_L2 (I - C R K_L1),

    finite at every frequency, and ``P(1)`` does not depend on the plant
    (integral action). The terms without ``G`` are computed once here, for any
    number of plants.

    Parameters
    ----------
    loop : InnerLoop
        The inner loop (gains designed on its model), of one or m channels.
    omega : numpy.ndarray
        Normalised frequencies, rad/sample.
    """

    #: N and K_L2: numbers for one channel, (m, m) matrices for m.
    N: Any
    KL2: Any

    def __init__(self, loop: object, omega: np.ndarray) -> None:
        A, B, C = loop.A, loop.B, loop.C  # type: ignore[attr-defined]
        Ks, KL = loop.Ks, loop.KL  # type: ignore[attr-defined]
        n = A.shape[0]
        KL1 = KL[:n]
        N = np.asarray(loop.N, dtype=np.float64)  # type: ignore[attr-defined]
        m = self.m = int(B.shape[1])
        if N.shape not in ((m, m), ()) or C.shape[0] != m:
            raise OptionError("loop", "a square loop (m heaters, m midpoints)", f"N {N.shape}")
        F = A - B @ Ks - KL1 @ C
        self.omega = np.atleast_1d(np.asarray(omega, dtype=float))
        self.q = np.exp(1j * self.omega)
        blocks = _bilinear(F, np.vstack([Ks, C]), np.hstack([B, KL1]), self.q)
        self.d = np.subtract(self.q, 1.0)
        if m > 1:
            self._matrix(blocks, KL[n:], N)
            return
        self.N = float(N.reshape(-1)[0])
        self.KL2 = float(KL[n, 0])
        ks_b, ks_kl, c_b, c_kl = blocks[0, 0], blocks[0, 1], blocks[1, 0], blocks[1, 1]
        # (q - 1)(1 - K_s R B) + K_L2 C R B, the numerator over G N; K_s R K_L1 and
        # 1 - C R K_L1 of the denominator. Every product of two complex numbers is
        # written with its operands in a fixed order (see the note in `response`).
        num = np.subtract(1.0, ks_b)
        np.multiply(num, self.d, out=num)
        np.add(num, np.multiply(self.KL2, c_b), out=num)
        self.num = num
        self.ks_kl = ks_kl
        self.one_c_kl = np.subtract(1.0, c_kl)

    def _matrix(self, blocks: np.ndarray, KL2: np.ndarray, N: np.ndarray) -> None:
        """The m-channel terms: ``N_w N`` (:attr:`num`) and ``D_y`` (:attr:`dy`), (K, m, m)."""
        m, eye = self.m, np.eye(self.m)
        part = np.moveaxis(blocks, -1, 0)  # (K, 2m, 2m)
        ks_b, ks_kl, c_b, c_kl = part[:, :m, :m], part[:, :m, m:], part[:, m:, :m], part[:, m:, m:]
        d = self.d[:, None, None]
        self.N, self.KL2 = N, KL2
        self.num = (d * (eye - ks_b) + KL2 @ c_b) @ N
        self.dy = d * ks_kl + KL2 @ (eye - c_kl)

    def response(self, plant: np.ndarray, at: np.ndarray | slice = _ALL) -> np.ndarray:
        """``P = G C_w / (1 + G C_y)`` from the plant's response ``G`` at the points ``at``.

        Parameters
        ----------
        plant : numpy.ndarray
            The plant's sampled response u -> y at ``omega[at]``, K/W: (K,) for one
            channel, (K, m, m) for m.
        at : numpy.ndarray of int or slice
            Which points of the grid (all by default).

        Returns
        -------
        numpy.ndarray
            ``P_true`` (dimensionless) at ``omega[at]``, of the shape of ``plant``; for
            one channel each value computed by the same operations whatever ``at`` is.
        """
        if self.m > 1:
            G = np.asarray(plant, dtype=complex)
            lhs = self.d[at][:, None, None] * np.eye(self.m) + self.dy[at] @ G
            return G @ np.linalg.solve(lhs, self.num[at])  # type: ignore[no-any-return]
        # A complex product rounds differently with its operands swapped (the
        # multiply uses fused multiply-adds), so each is written as one call in a
        # fixed order, never left to an expression: numpy evaluates ``a * (b + c)``
        # in place as ``(b + c) * a`` when the temporary is large (256 kB and more),
        # which made a value depend on the size of the array it was computed in.
        # The order here is the one the margin of a grid of 16384 points or more
        # had (the default 100,000 among them).
        g = np.asarray(plant, dtype=complex)
        num = np.multiply(g, self.N)
        np.multiply(num, self.num[at], out=num)
        den = np.multiply(g, self.ks_kl[at])
        np.add(den, 1.0, out=den)
        np.multiply(den, self.d[at], out=den)
        right = np.multiply(g, self.KL2)
        np.multiply(right, self.one_c_kl[at], out=right)
        np.add(den, right, out=den)
        return np.divide(num, den, out=num)


def loop_response(loop: object, plant: np.ndarray, omega: np.ndarray) -> np.ndarray:
    """Closed-loop response w -> y of an inner loop around another plant.

    Parameters
    ----------
    loop : InnerLoop
        The inner loop (gains designed on its model).
    plant : numpy.ndarray
        The plant's sampled response u -> y at ``omega``, K/W.
    omega : numpy.ndarray
        Normalised frequencies, rad/sample.

    Returns
    -------
    numpy.ndarray
        ``P = G C_w / (1 + G C_y)`` (dimensionless), see :class:`LoopGrid`.
    """
    return LoopGrid(loop, omega).response(plant)


def _series(plant: ModalPlant, z: np.ndarray) -> tuple[np.ndarray, float] | None:
    """``G_d`` at ``q = 1 / z`` (``|z| = 1``) to within a bound, cheaply; None if it cannot.

    The slow modes are summed as they are; each fast one (``|p| < t``) is the
    geometric series ``g / (q - p) = sum_k g p^k z^(k+1)``, so that all of them
    together are one polynomial in ``z`` of a few terms (Horner), with the rest
    of the series, ``sum |g| |p|^(m+1) / (1 - |p|)``, as the bound. ``t`` is chosen
    to cost the fewest passes over the grid. The bound holds for this sum; the
    rounding of it and of the exact sum is added as ``4 (modes + m + 2) eps S``,
    ``S = sum |g| / (1 - |p|) + |delay|``, a bound on every partial sum.
    """
    p, g = np.asarray(plant.poles), np.asarray(plant.gains)
    r = np.abs(p)
    if p.size == 0 or not np.all(np.isfinite(p)) or np.max(r) >= 1.0:
        return None
    weight = np.abs(g) / (1.0 - r)
    total = float(np.sum(weight) + abs(plant.delay_gain))
    if not np.isfinite(total) or total == 0.0:
        return None
    order = np.argsort(-r, kind="stable")
    floor = _SERIES_TOLERANCE * total
    rest = np.cumsum(weight[order][::-1])[::-1]  # sum of the weights from each rank on
    best = (_DIVIDE_COST * order.size, order.size, 0)  # every mode as it is
    for slow in range(order.size):  # the `slow` largest |p| as they are, the rest a series
        top = float(r[order[slow]])
        terms = 0
        if top > 0.0 and rest[slow] > floor:
            terms = int(np.ceil(np.log(floor / rest[slow]) / np.log(top)))
        cost = _DIVIDE_COST * slow + terms
        if cost < best[0]:
            best = (cost, slow, terms)
    _, slow, terms = best
    fast = order[slow:]
    coef = np.zeros(terms + 1, dtype=complex)  # sum_n g_n p_n^k, k = 0 .. terms
    power = g[fast].astype(complex)
    for k in range(terms + 1):
        coef[k] = np.sum(power)
        power = power * p[fast]
    coef[0] += plant.delay_gain
    out = np.full(z.shape, coef[terms])
    for c in coef[-2::-1]:
        np.multiply(out, z, out=out)
        out += c
    np.multiply(out, z, out=out)
    q = np.conj(z)
    term = np.empty_like(out)
    for n in order[:slow]:
        np.subtract(q, p[n], out=term)
        np.divide(g[n], term, out=term)
        out += term
    bound = float(np.sum(weight[fast] * r[fast] ** (terms + 1)))
    bound += 4.0 * (p.size + terms + 2) * np.finfo(float).eps * total
    return out, bound


class MarginGrid:
    """``|Q (1 - P_true L)|`` on a grid of ``[0, pi]`` for one design, any truth plant.

    What does not depend on the truth plant (the loop's terms, ``Q``, ``L`` on the
    grid) is computed once, so that the margin of many plants costs what their own
    responses cost. :meth:`margin` gives the bits the whole grid gives
    (:meth:`dense`), at a fraction of its cost: a cheap evaluation of the truth
    plant (:func:`_series`, with a bound on its error) finds the few points where
    the maximum can be, and only there is the margin computed exactly as on the
    whole grid (each value by the same operations whatever the other points are).
    A point is left out only when its value, by the bound, is below one the cheap
    evaluation proves is reached; so the maximum and the first point that
    reaches it are the whole grid's.

    Parameters
    ----------
    loop : InnerLoop or LoopGrid
        The inner loop designed on the model (or its terms on the grid, shared
        between designs of one loop).
    qfilter : QFilter
        The Q-filter of the design.
    coefficients : numpy.ndarray
        Taps ``l_1 .. l_s`` of L (27).
    frequencies : int
        Size of the equally spaced grid in ``[0, pi]`` (rad/sample); with a
        LoopGrid, its size.
    """

    def __init__(
        self,
        loop: object,
        qfilter: object,
        coefficients: np.ndarray,
        frequencies: int = defaults.CERTIFY_FREQUENCIES,
    ) -> None:
        if isinstance(loop, LoopGrid):
            self.loop = loop
        else:
            frequencies = check_int("frequencies", frequencies, 2)
            self.loop = LoopGrid(loop, np.linspace(0.0, np.pi, frequencies))
        if self.loop.m > 1:
            raise OptionError("loop", "a loop of one channel (the margin's bits grid)", self.loop.m)
        self.omega = self.loop.omega
        z = self.loop.q
        L = np.zeros_like(z)
        for lj in np.asarray(coefficients, dtype=float)[::-1]:  # Horner: z (l_1 + z (l_2 + ...))
            L = np.add(lj, L)
            np.multiply(L, z, out=L)  # in this order (see LoopGrid.response)
        self.L = L
        self.Q = np.asarray(qfilter.response(self.omega))  # type: ignore[attr-defined]
        self._QL = np.abs(self.Q) * np.abs(L)
        self._z = np.conj(z)
        self._alpha_d = np.abs(self.loop.N * self.loop.num * self.loop.d)
        self._beta = self.loop.d * self.loop.ks_kl + self.loop.KL2 * self.loop.one_c_kl

    def values(self, plant: np.ndarray, at: np.ndarray | slice = _ALL) -> np.ndarray:
        """``|Q (1 - P_true L)|`` at ``omega[at]`` from the plant's response there."""
        out = np.multiply(self.loop.response(plant, at), self.L[at])
        np.subtract(1.0, out, out=out)
        np.multiply(out, self.Q[at], out=out)
        return np.abs(out)

    def dense(self, plant: ModalPlant) -> tuple[float, float]:
        """The margin and its frequency, every point of the grid computed exactly."""
        value = self.values(plant.at(self.loop.q))
        k = int(np.argmax(value))
        return float(value[k]), float(self.omega[k])

    def points(self, plant: ModalPlant) -> np.ndarray | None:
        """The points of the grid where the maximum for ``plant`` can be (None: any).

        A point is left out only when its value, by the bound of the cheap
        evaluation (:func:`_series`), is below one that evaluation proves is reached
        somewhere. Always at least :data:`_FEWEST_EXACT` points; None when the cheap
        evaluation cannot bound its error or leaves more than :data:`_MOST_EXACT`
        of the grid.
        """
        cheap = _series(plant, self._z)
        if cheap is None:
            return None
        g, dg = cheap
        PL = self.loop.response(g) * self.L
        value = np.abs(self.Q * (1.0 - PL))
        if not np.all(np.isfinite(value)):
            return None
        # |P(G) - P(G')| = |N num d| |G - G'| / (|den(G)| |den(G')|), den(G) = d + G beta
        den = np.abs(self.loop.d + g * self._beta)
        room = den - np.abs(self._beta) * dg
        if not np.all(room > 0.0):
            return None
        err = self._QL * (self._alpha_d * dg / (den * room))
        err += _SLACK * (float(value.max()) + np.abs(self.Q) * (1.0 + np.abs(PL)))
        reached = float(np.max(value - err))
        at = np.flatnonzero(value + err >= reached)
        n = self.omega.size
        if at.size > _MOST_EXACT * n:
            return None
        if at.size < _FEWEST_EXACT:  # never one point alone (see _FEWEST_EXACT)
            lo = min(max(int(at[0]) - _FEWEST_EXACT // 2, 0), max(n - _FEWEST_EXACT, 0))
            at = np.union1d(at, np.arange(lo, min(lo + _FEWEST_EXACT, n)))
        return at

    def margin(self, plant: ModalPlant) -> tuple[float, float]:
        """``max |Q (1 - P_true L)|`` on the grid and where it is (the bits of :meth:`dense`).

        Computed exactly at :meth:`points` only (every value by the operations the
        whole grid uses, whatever the other points are): the maximum and the first
        point that reaches it are those of the whole grid.

        Parameters
        ----------
        plant : ModalPlant
            The sampled truth plant.

        Returns
        -------
        margin : float
            The maximum.
        omega : float
            The first frequency of the grid where it is reached, rad/sample.
        """
        at = self.points(plant)
        if at is None:
            return self.dense(plant)
        exact = self.values(plant.at(self.loop.q[at]), at)
        k = int(np.argmax(exact))
        return float(exact[k]), float(self.omega[at[k]])


def convergence_margin(
    loop: object,
    qfilter: object,
    coefficients: np.ndarray,
    plant: ModalPlant,
    frequencies: int = defaults.CERTIFY_FREQUENCIES,
) -> tuple[float, float]:
    """``max_w |Q (1 - P_true L)|`` on a dense grid of ``[0, pi]``, and where it is.

    Every point of the grid computed exactly (:meth:`MarginGrid.dense`); a study
    that asks it of many plants keeps one :class:`MarginGrid` per design and asks
    :meth:`MarginGrid.margin`, which gives the same bits.

    Parameters
    ----------
    loop : InnerLoop
        The inner loop designed on the model.
    qfilter : QFilter
        The Q-filter of the design.
    coefficients : numpy.ndarray
        Taps ``l_1 .. l_s`` of L (27).
    plant : ModalPlant
        The sampled truth plant.
    frequencies : int
        Size of the equally spaced grid in ``[0, pi]`` (rad/sample).

    Returns
    -------
    margin : float
        The maximum (below 1: monotonic convergence on the truth plant, (29)).
    omega : float
        Frequency of the maximum, rad/sample.
    """
    return MarginGrid(loop, qfilter, coefficients, frequencies).dense(plant)
