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
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core import defaults
from ..core.errors import OptionError, RunFailure, check_int, check_positive
from . import exact
from .rod import Rod

__all__ = ["ModalPlant", "exact_plant", "midr_plant", "loop_response", "convergence_margin"]

#: Modes whose discrete pole ``e^{p T}`` is below this are lumped into one delay term.
_NEGLIGIBLE = 1e-18
#: Most modes the exact series keeps (a tiny T_s needs many).
_MAX_MODES = 200_000


@dataclass(frozen=True)
class ModalPlant:
    """A sampled SISO plant as a sum of first-order modes plus a one-sample delay term.

    ``G_d(q) = sum_i gains_i / (q - poles_i) + delay_gain / q``.

    Parameters
    ----------
    poles : numpy.ndarray
        Discrete poles ``e^{p_i T}`` (real, in (0, 1)).
    gains : numpy.ndarray
        Their residues ``r_i (e^{p_i T} - 1) / p_i``, K/W.
    delay_gain : float
        Gain of the lumped fast modes, K/W (0 if none).
    sample_time : float
        T_s, s.
    name : str
        What it is, for reports.
    """

    poles: np.ndarray
    gains: np.ndarray
    delay_gain: float
    sample_time: float
    name: str

    def response(self, omega: np.ndarray) -> np.ndarray:
        """``G_d(e^{j omega})`` at normalised frequencies ``omega`` (rad/sample), K/W."""
        q = np.exp(1j * np.atleast_1d(np.asarray(omega, dtype=float)))
        out = self.delay_gain / q
        for g, p in zip(self.gains, self.poles, strict=True):
            out = out + g / (q - p)
        return out

    @property
    def dc_gain(self) -> float:
        """Static gain ``G_d(1)``, K/W (the continuous plant's, since a ZOH keeps it)."""
        return float(self.delay_gain + np.sum(self.gains / (1.0 - self.poles)))


def _lumped(r: np.ndarray, p: np.ndarray, static: float, ts: float, name: str) -> ModalPlant:
    """Discretise the modes ``r / (s - p)`` (p < 0) with a ZOH; ``static`` is the full DC gain."""
    mu = np.exp(p * ts)
    keep = mu >= _NEGLIGIBLE
    gains = r[keep] * np.expm1(p[keep] * ts) / p[keep]
    delay = static - float(np.sum(r[keep] / -p[keep]))
    return ModalPlant(mu[keep], gains, delay, ts, name)


def exact_plant(
    rod: Rod,
    input_segment: int = defaults.INPUT_SEGMENT,
    output_segment: int = defaults.OUTPUT_SEGMENT,
    sample_time: float = defaults.SAMPLE_TIME,
) -> ModalPlant:
    """The exact sampled (ZOH) response of the PDE from ``Qdot_i`` to ``theta_mid_j``.

    Parameters
    ----------
    rod : Rod
        The rod (the truth, perturbed or not).
    input_segment, output_segment : int
        Heated segment and the segment whose midpoint is measured (from 1).
    sample_time : float
        T_s, s.

    Returns
    -------
    ModalPlant
    """
    ts = check_positive("sample_time", sample_time, "s")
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
    input_segment: int = defaults.INPUT_SEGMENT,
    output_segment: int = defaults.OUTPUT_SEGMENT,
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
    input_segment, output_segment : int
        Peltier element of the input and segment of the sensor (from 1).
    sample_time : float
        T_s, s.

    Returns
    -------
    ModalPlant
    """
    from .midr import MIDR

    ts = check_positive("sample_time", sample_time, "s")
    i = rod.check_segment("input_segment", input_segment)
    j = rod.check_segment("output_segment", output_segment)
    segments = check_int("truth_segments", segments, 1, defaults.MAX_SEGMENTS)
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


def loop_response(loop: object, plant: np.ndarray, omega: np.ndarray) -> np.ndarray:
    """Closed-loop response w -> y of an inner loop around another plant.

    The observer's disturbance state integrates (its eigenvalue is exactly 1),
    so ``C_w`` and ``C_y`` have a pole at ``q = 1``; with
    ``F = A - B K_s - K_L1 C`` and ``R = (qI - F)^-1`` the factor ``q - 1``
    cancels exactly::

        P = G N ((q - 1)(1 - K_s R B) + K_L2 C R B)
            / ((q - 1)(1 + G K_s R K_L1) + G K_L2 (1 - C R K_L1)),

    finite at every frequency, and ``P(1) = N C R B / (1 - C R K_L1)`` does not
    depend on the plant (integral action).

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
        ``P = G C_w / (1 + G C_y)`` (dimensionless), see the module notes.
    """
    A, B, C = loop.A, loop.B, loop.C  # type: ignore[attr-defined]
    Ks, KL, N = loop.Ks, loop.KL, float(loop.N[0, 0])  # type: ignore[attr-defined]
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


def convergence_margin(
    loop: object,
    qfilter: object,
    coefficients: np.ndarray,
    plant: ModalPlant,
    frequencies: int = defaults.CERTIFY_FREQUENCIES,
) -> tuple[float, float]:
    """``max_w |Q (1 - P_true L)|`` on a dense grid of ``[0, pi]``, and where it is.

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
    frequencies = check_int("frequencies", frequencies, 2)
    omega = np.linspace(0.0, np.pi, frequencies)
    P = loop_response(loop, plant.response(omega), omega)
    taps = np.asarray(coefficients, dtype=float)
    z = np.exp(1j * omega)
    L = np.zeros_like(z)
    for lj in taps[::-1]:  # Horner: sum_j l_j z^j = z (l_1 + z (l_2 + ...))
        L = z * (lj + L)
    value = np.abs(qfilter.response(omega) * (1.0 - P * L))  # type: ignore[attr-defined]
    k = int(np.argmax(value))
    return float(value[k]), float(omega[k])
