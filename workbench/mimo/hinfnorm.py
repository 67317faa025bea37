"""The largest singular value of ``Q (I - P_wy L)`` over all frequencies, not a grid.

The MIMO counterpart of :mod:`workbench.design.hinfnorm`, by its first method.
Q is the same zero-phase Butterworth filter ``H(z) H(1/z)`` on every channel,
so on the unit circle ``Q = |H|^2`` is a scalar and, with ``s`` the largest
power of q in L,

.. math:: \\sigma_{max}(Q (I - P L)) = |H|^2 \\sigma_{max}(z^{-s} (I - P L))
          = \\sigma_{max}(H^2 (z^{-s} I - P L_c)),
          \\quad L_c(z) = z^{-s} L(z) = \\sum_k L_k z^{k - s},

and ``L_c`` is a causal FIR matrix. ``G = (H^2 I) (z^{-s} I - P L_c)`` is a
causal, stable m x m system (P strictly proper, H stable) whose H-infinity
norm is the supremum sought; SLICOT's ``AB13DD`` (the method of Bruinsma and
Steinbuch, through python-control and slycot) computes it. The peak it
reports is then refined by maximising ``sigma_max(Q (I - P L))``, evaluated
directly from the frequency response (the modal sum of P_wy), around
``AB13DD``'s frequency and around the peaks of a 4096-point grid: the value
reported is the larger of the two, and both are kept (:class:`ExactNorm`).

The realisation (the states of the delay line of the FIR ``L_c``, then those
of P, then two copies of H per channel) is
:func:`causal_realisation`; the SISO module's series connection and
second-order-section filter are reused.
"""

from __future__ import annotations

import numpy as np

from ..design.hinfnorm import ExactNorm, _series, _sos_system

__all__ = ["causal_realisation", "hinf_exact", "RTOL"]

#: Agreement (relative) of AB13DD's norm and the refined direct peak for ``converged``.
RTOL = 1e-8
#: Grid on which the direct refinement looks for peaks besides AB13DD's.
_SCAN = 4096


def causal_realisation(
    pwy_ss: tuple[np.ndarray, np.ndarray, np.ndarray],
    sos: np.ndarray,
    taps: np.ndarray,
    powers: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """A causal ``(A, B, C, D)`` with ``sigma_max G(e^{jw}) = sigma_max Q (I - P_wy L)(w)``.

    Parameters
    ----------
    pwy_ss : tuple of numpy.ndarray
        ``(A, B, C)`` of the strictly proper ``P_wy(z) = C (zI - A)^{-1} B`` (m x m).
    sos : numpy.ndarray
        Second-order sections of the one-way Butterworth filter H (Q = |H|^2).
    taps : numpy.ndarray
        ``(len(powers), m, m)``: ``taps[i]`` is the matrix of ``q^powers[i]``.
    powers : array_like of int
        Powers of q in L, ascending, consecutive.

    Returns
    -------
    tuple of numpy.ndarray
        ``G = (H^2 I) (z^{-s} I - P L_c)`` (module notes), discrete time.
    """
    a, b, c = (np.atleast_2d(np.asarray(x, float)) for x in pwy_ss)
    taps = np.asarray(taps, float)
    powers = np.asarray(powers, int)
    m = b.shape[1]
    if taps.shape != (powers.size, m, m) or a.shape[0] != a.shape[1]:
        raise ValueError(f"taps of shape {(powers.size, m, m)} and a square A expected")
    s = int(powers[-1])
    if s < 1:
        raise ValueError("L needs a positive power of q (taps >= 1)")
    delays = s - powers  # L_c = sum_i taps[i] z^-delays[i], delays descending to 0
    depth = int(max(s, delays.max()))  # the delay line holds u(t-1) .. u(t-depth)
    n = a.shape[0]
    shift = np.kron(np.eye(depth, k=-1), np.eye(m))
    b_line = np.zeros((m * depth, m))
    b_line[:m] = np.eye(m)
    c_l = np.zeros((m, m * depth))  # L_c's output from the delay line
    d_l = np.zeros((m, m))
    for tap, d in zip(taps, delays, strict=True):
        if d == 0:
            d_l = tap
        else:
            c_l[:, m * (d - 1) : m * d] = tap
    pick = np.zeros((m, m * depth))  # z^-s u
    pick[:, m * (s - 1) : m * s] = np.eye(m)
    big_a = np.block([[shift, np.zeros((m * depth, n))], [b @ c_l, a]])
    big_b = np.vstack([b_line, b @ d_l])
    big_c = np.hstack([pick, -c])
    e = (big_a, big_b, big_c, np.zeros((m, m)))
    ah, bh, ch, dh = _sos_system(np.asarray(sos, float))
    eye = np.eye(m)
    h = (np.kron(eye, ah), np.kron(eye, bh), np.kron(eye, ch), np.kron(eye, dh))
    return _series(e, h, h)  # type: ignore[return-value]


def _ab13dd(system: tuple[np.ndarray, ...]) -> tuple[float | None, float | None]:
    """``AB13DD``'s norm and peak frequency (rad/sample) of a discrete system, or (None, None)."""
    import control as ct

    try:
        gpeak, fpeak = ct.linfnorm(ct.ss(*system, 1.0), tol=1e-12)
    except Exception:  # noqa: BLE001 - any SLICOT failure leaves the direct refinement alone
        return None, None
    return float(gpeak), float(fpeak)


def hinf_exact(problem: object, taps: np.ndarray) -> ExactNorm | None:
    """``sup_w sigma_max(Q (I - P_wy L))`` of the taps over all frequencies (module notes).

    Parameters
    ----------
    problem : MimoDesignProblem
        The problem (its Q-filter, powers and ``pwy_ss``; None without ``pwy_ss``).
    taps : numpy.ndarray
        ``(len(powers), m, m)``.

    Returns
    -------
    ExactNorm or None
        ``value`` the supremum (AB13DD's norm or the refined direct peak, the
        larger), ``attained`` the direct peak, ``state_space`` AB13DD's norm.
    """
    from scipy.optimize import minimize_scalar

    pwy_ss = getattr(problem, "pwy_ss", None)
    if pwy_ss is None:
        return None
    taps = problem.taps_array(taps)  # type: ignore[attr-defined]
    qfilter = problem.qfilter  # type: ignore[attr-defined]
    system = causal_realisation(pwy_ss, qfilter.sos, taps, problem.powers)  # type: ignore[attr-defined]
    gain, freq = _ab13dd(system)

    def sigma(w: np.ndarray) -> np.ndarray:
        E = problem.error_map(taps, np.atleast_1d(w))  # type: ignore[attr-defined]
        return np.linalg.norm(E, ord=2, axis=(1, 2))

    scan = np.linspace(0.0, np.pi, _SCAN)
    values = sigma(scan)
    peaks = [int(k) for k in np.argsort(values)[-8:]]
    step = scan[1]
    starts = [(max(0.0, scan[k] - step), min(np.pi, scan[k] + step)) for k in peaks]
    if freq is not None and 0.0 <= freq <= np.pi:
        starts.append((max(0.0, freq - step), min(np.pi, freq + step)))
    best, at = float(values.max()), float(scan[values.argmax()])
    for lo, hi in starts:
        opt = minimize_scalar(
            lambda w: -float(sigma(np.array([w]))[0]),
            bounds=(lo, hi),
            method="bounded",
            options={"xatol": 1e-12},
        )
        if -opt.fun > best:
            best, at = float(-opt.fun), float(opt.x)
    value = best if gain is None else max(best, gain)
    converged = gain is not None and abs(gain - best) <= RTOL * max(best, 1e-300)
    return ExactNorm(
        value=value,
        attained=best,
        frequency=at,
        state_space=gain,
        state_space_frequency=freq,
        converged=converged,
    )
