"""Minimal realisation by cancelling stable pole-zero pairs (Section III of the paper).

A tolerance on the Hankel singular values or on a staircase form, as in
``control.minreal``, is fragile for the rod: its slow diffusion modes have
small but real residues, so MATLAB-style ``minreal`` keeps 12 or 11 of the 13
states of MIDR(3) depending on the tolerance. Here every mode is tested by
itself (the Popov-Belevitch-Hautus test in modal coordinates): a mode whose
left eigenvector is orthogonal to the input (uncontrollable) or whose right
eigenvector is orthogonal to the output (unobservable) is cancelled with its
zero. The measures are relative, so a structural cancellation shows up at
round-off level (1e-16) while every kept mode sits many orders of magnitude
above it; the gap is reported.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import TYPE_CHECKING, Any

import numpy as np
import scipy.linalg

from . import defaults
from .errors import check_range
from .lti import Realization, transmission_zeros

if TYPE_CHECKING:  # pragma: no cover
    import control as ct

__all__ = ["Cancellation", "MinimalRealization", "minimal_realization"]


@dataclass(frozen=True)
class Cancellation:
    """One cancelled pole-zero pair.

    Attributes
    ----------
    pole : complex
        The cancelled pole, 1/s.
    zero : complex
        The zero of the full model nearest to it, 1/s.
    controllability, observability : float
        Relative PBH measures of the mode (0 = exactly uncontrollable/unobservable).
    """

    pole: complex
    zero: complex
    controllability: float
    observability: float

    @property
    def reason(self) -> str:
        """``uncontrollable``, ``unobservable`` or both."""
        parts = []
        if self.controllability < defaults.CANCEL_TOL:
            parts.append("uncontrollable")
        if self.observability < defaults.CANCEL_TOL:
            parts.append("unobservable")
        return " and ".join(parts) or "below tolerance"


@dataclass(frozen=True)
class MinimalRealization:
    """A minimal realisation in real modal coordinates.

    Attributes
    ----------
    realization : Realization
        The minimal model; all inputs of the full model, the one chosen output.
        State ``mode_k`` is the k-th kept mode, slowest first, scaled so that
        its entries in the chosen input and output columns have equal size.
        :attr:`system` is the same model in python-control.
    cancelled : tuple of Cancellation
        The pairs that were removed.
    projection : numpy.ndarray
        ``(n_min, n_full)``: the minimal state of a full state, ``x_min = P x``.
    lift : numpy.ndarray
        ``(n_full, n_min)``: a full state with the minimal state's modes, ``x = T x_min``.
    margin : float
        Smallest measure among kept modes over the largest among cancelled
        ones (inf if nothing was cancelled): how clear the decision was.
    inexact_inputs : tuple of str
        Carried inputs whose channel to the output the minimal model does not
        reproduce: a cancelled mode (uncontrollable from the chosen input) is
        observable and excited by them. Their columns are dropped from
        :attr:`system`.
    """

    realization: Realization
    cancelled: tuple[Cancellation, ...]
    projection: np.ndarray
    lift: np.ndarray
    margin: float
    inexact_inputs: tuple[str, ...] = ()

    @cached_property
    def system(self) -> ct.StateSpace:
        """The minimal model as a ``control.StateSpace`` (imports python-control)."""
        return self.realization.to_control()


def _pbh(w: np.ndarray, v: np.ndarray, b: np.ndarray, c: np.ndarray) -> tuple[float, float]:
    ctrb = abs(w @ b) / (np.linalg.norm(w) * np.linalg.norm(b))
    obsv = abs(c @ v) / (np.linalg.norm(c) * np.linalg.norm(v))
    return float(ctrb), float(obsv)


def minimal_realization(
    sys: Any, input: str, output: str, tol: float = defaults.CANCEL_TOL
) -> MinimalRealization:
    """Cancel the stable pole-zero pairs of the channel ``input -> output``.

    Parameters
    ----------
    sys : Realization or control.StateSpace
        Continuous-time model with named signals, diagonalizable A.
    input, output : str
        The channel that decides which modes are kept (the other inputs are
        carried along in the kept coordinates).
    tol : float
        Relative PBH measure below which a mode is cancelled, in (0, 1).

    Returns
    -------
    MinimalRealization

    Raises
    ------
    ValueError
        If A is not diagonalizable to working accuracy.
    """
    tol = check_range("tol", tol, 0.0, 1.0, low_open=True, high_open=True)
    sys = Realization.of(sys)
    A, B, C = np.asarray(sys.A), np.asarray(sys.B), np.asarray(sys.C)
    iu = sys.input_labels.index(input)
    iy = sys.output_labels.index(output)
    lam, V = scipy.linalg.eig(A)
    if np.linalg.cond(V) > 1e12:
        raise ValueError("minimal_realization: A is not diagonalizable to working accuracy")
    W = np.linalg.inv(V)
    b, c = B[:, iu], C[iy, :]
    measures = [_pbh(W[k], V[:, k], b, c) for k in range(len(lam))]
    drop = [k for k, (mc, mo) in enumerate(measures) if min(mc, mo) < tol and lam[k].real < 0]
    keep = [k for k in range(len(lam)) if k not in drop]

    zeros: np.ndarray = (
        transmission_zeros(A, B[:, [iu]], C[[iy], :], np.zeros((1, 1))) if drop else np.array([])
    )
    cancelled = []
    for k in drop:
        z = zeros[np.argmin(np.abs(zeros - lam[k]))] if len(zeros) else np.nan
        cancelled.append(Cancellation(complex(lam[k]), complex(z), *measures[k]))
    kept_min = min((min(measures[k]) for k in keep), default=np.inf)
    dropped_max = max((min(measures[k]) for k in drop), default=0.0)
    margin = kept_min / dropped_max if dropped_max > 0 else np.inf

    # Real modal form of the kept modes, slowest first; conjugate pairs as 2x2 blocks.
    keep.sort(key=lambda k: (abs(lam[k]), lam[k].imag))
    lam_k, V_k, W_k = lam[keep], V[:, keep], W[keep, :]
    if np.all(np.abs(lam_k.imag) <= 1e-12 * np.maximum(1.0, np.abs(lam_k))):
        V_r, W_r = V_k.real, W_k.real
        # scale each mode so that its input and output entries have equal size
        bk, ck = W_r @ b, c @ V_r
        scale = np.sqrt(np.abs(bk) / np.where(np.abs(ck) > 0, np.abs(ck), 1.0))
        scale = np.where(scale > 0, scale, 1.0) * np.sign(np.where(bk != 0, bk, 1.0))
        V_r, W_r = V_r * scale, W_r / scale[:, None]
    else:
        _, V_r = scipy.linalg.cdf2rdf(lam_k, V_k)
        V_r = np.real(V_r)
        W_r = np.linalg.pinv(V_r)
    A_m = W_r @ A @ V_r
    A_m = np.where(np.abs(A_m) > 1e-13 * np.abs(A_m).max(), A_m, 0.0)
    # A carried input is exact unless it excites a cancelled mode that y observes.
    inexact = [
        name
        for j, name in enumerate(sys.input_labels)
        if any(measures[k][1] >= tol and _pbh(W[k], V[:, k], B[:, j], c)[0] >= tol for k in drop)
    ]
    cols = [j for j, name in enumerate(sys.input_labels) if name not in inexact]
    B_m = W_r @ B[:, cols]
    C_m = C[[iy], :] @ V_r
    system = Realization(
        A_m,
        B_m,
        C_m,
        np.asarray(sys.D)[[iy], :][:, cols],
        tuple(sys.input_labels[j] for j in cols),
        (output,),
        tuple(f"mode_{k}" for k in range(1, len(keep) + 1)),
        f"{sys.name}_min",
    )
    return MinimalRealization(system, tuple(cancelled), W_r, V_r, float(margin), tuple(inexact))
