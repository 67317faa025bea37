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

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import cached_property
from typing import TYPE_CHECKING, Any

import numpy as np
import scipy.linalg

from ..core import defaults
from ..core.errors import check_range
from .lti import Realization, transmission_zeros

if TYPE_CHECKING:  # pragma: no cover
    import control as ct

__all__ = [
    "Cancellation",
    "MinimalRealization",
    "minimal_realization",
    "ModalReduction",
    "modal_reduction",
]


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
        The minimal model; the inputs of the full model it reproduces exactly
        (every one, except :attr:`inexact_inputs`), the chosen output(s).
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

    With several inputs and outputs the PBH measures are of the input columns
    and output rows together (:func:`modal_reduction`).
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
    """Relative PBH measures of one mode: input column(s) ``b``, output row(s) ``c``.

    One-dimensional ``b`` and ``c`` (one channel) or two-dimensional (a set of
    inputs and outputs, the MIMO case); the measures are the norms of ``w b`` and
    ``c v`` relative to those of the vectors.
    """
    wb, cv = w @ b, c @ v
    ctrb = (abs(wb) if np.ndim(wb) == 0 else np.linalg.norm(wb)) / (
        np.linalg.norm(w) * np.linalg.norm(b)
    )
    obsv = (abs(cv) if np.ndim(cv) == 0 else np.linalg.norm(cv)) / (
        np.linalg.norm(c) * np.linalg.norm(v)
    )
    return float(ctrb), float(obsv)


@dataclass(frozen=True)
class ModalReduction:
    """What :func:`modal_reduction` keeps and cancels, in real modal coordinates.

    Attributes
    ----------
    A : numpy.ndarray
        The kept modes' A (real modal form, slowest first; pairs as 2x2 blocks).
    W, V : numpy.ndarray
        Real left and right bases of the kept modes: ``x = V z``, ``z = W x``.
    cancelled : tuple of Cancellation
        The modes removed.
    margin : float
        Smallest measure among kept modes over the largest among cancelled ones.
    inexact : tuple of int
        Columns of the full B that excite a cancelled mode the outputs observe.
    """

    A: np.ndarray
    W: np.ndarray
    V: np.ndarray
    cancelled: tuple[Cancellation, ...]
    margin: float
    inexact: tuple[int, ...]


def modal_reduction(
    A: np.ndarray,
    B: np.ndarray,
    b: np.ndarray,
    c: np.ndarray,
    tol: float,
    zeros: Callable[[], np.ndarray],
    name: str = "minimal_realization",
) -> ModalReduction:
    """Cancel the stable modes that the inputs ``b`` do not excite or the outputs ``c`` do not see.

    The one algorithm behind :func:`minimal_realization` (one channel: ``b`` a
    column, ``c`` a row, both one-dimensional) and the MIMO model's minimal
    realisation (``b`` the input columns, ``c`` the output rows): a mode is kept
    if both PBH measures (:func:`_pbh`) reach ``tol``; each kept real mode is
    scaled so that its input row and output column have equal norm, its sign
    making the first input's entry positive.

    Parameters
    ----------
    A, B : numpy.ndarray
        The full model's A and B (every input: each column is checked for exactness).
    b, c : numpy.ndarray
        The chosen input column(s) and output row(s).
    tol : float
        Relative PBH measure below which a mode is cancelled (checked by the caller).
    zeros : callable
        The full channel's transmission zeros, asked for only when a mode is cancelled.
    name : str
        The caller's name, for the error.

    Raises
    ------
    ValueError
        If A is not diagonalizable to working accuracy.
    """
    lam, V = scipy.linalg.eig(A)
    if np.linalg.cond(V) > 1e12:
        raise ValueError(f"{name}: A is not diagonalizable to working accuracy")
    W = np.linalg.inv(V)
    measures = [_pbh(W[k], V[:, k], b, c) for k in range(len(lam))]
    drop = [k for k, (mc, mo) in enumerate(measures) if min(mc, mo) < tol and lam[k].real < 0]
    keep = [k for k in range(len(lam)) if k not in drop]

    found = zeros() if drop else np.array([])
    cancelled = []
    for k in drop:
        z = found[np.argmin(np.abs(found - lam[k]))] if len(found) else np.nan
        cancelled.append(Cancellation(complex(lam[k]), complex(z), *measures[k]))
    kept_min = min((min(measures[k]) for k in keep), default=np.inf)
    dropped_max = max((min(measures[k]) for k in drop), default=0.0)
    margin = kept_min / dropped_max if dropped_max > 0 else np.inf

    # Real modal form of the kept modes, slowest first; conjugate pairs as 2x2 blocks.
    keep.sort(key=lambda k: (abs(lam[k]), lam[k].imag))
    lam_k, V_k, W_k = lam[keep], V[:, keep], W[keep, :]
    if np.all(np.abs(lam_k.imag) <= 1e-12 * np.maximum(1.0, np.abs(lam_k))):
        V_r, W_r = V_k.real, W_k.real
        # scale each mode so that its input and output entries have equal size (norms of
        # its row of W b and column of c V: for one channel, their absolute values)
        bk, ck = W_r @ b, c @ V_r
        bn = np.abs(bk) if bk.ndim == 1 else np.linalg.norm(bk, axis=1)
        cn = np.abs(ck) if ck.ndim == 1 else np.linalg.norm(ck, axis=0)
        first = bk if bk.ndim == 1 else bk[:, 0]
        scale = np.sqrt(bn / np.where(cn > 0, cn, 1.0))
        scale = np.where(scale > 0, scale, 1.0) * np.sign(np.where(first != 0, first, 1.0))
        V_r, W_r = V_r * scale, W_r / scale[:, None]
    else:
        _, V_r = scipy.linalg.cdf2rdf(lam_k, V_k)
        V_r = np.real(V_r)
        W_r = np.linalg.pinv(V_r)
    A_m = W_r @ A @ V_r
    A_m = np.where(np.abs(A_m) > 1e-13 * np.abs(A_m).max(), A_m, 0.0)
    # A carried input is exact unless it excites a cancelled mode that the outputs observe.
    inexact = tuple(
        j
        for j in range(B.shape[1])
        if any(measures[k][1] >= tol and _pbh(W[k], V[:, k], B[:, j], c)[0] >= tol for k in drop)
    )
    return ModalReduction(A_m, W_r, V_r, tuple(cancelled), float(margin), inexact)


def minimal_realization(
    sys: Any,
    input: str | Sequence[str],
    output: str | Sequence[str],
    tol: float = defaults.CANCEL_TOL,
) -> MinimalRealization:
    """Cancel the stable pole-zero pairs of the channels ``input -> output``.

    Parameters
    ----------
    sys : Realization or control.StateSpace
        Continuous-time model with named signals, diagonalizable A.
    input, output : str or sequence of str
        The channel (a name each) or the channel set (as many outputs as
        inputs or not) that decides which modes are kept: a mode is kept if the
        inputs excite it and the outputs see it (:func:`modal_reduction`). The
        other inputs are carried along in the kept coordinates; the outputs are
        those named, in that order. One channel is the paper's case (its
        arithmetic is that of the PBH measures of one column and one row).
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
    ins = (input,) if isinstance(input, str) else tuple(input)
    outs = (output,) if isinstance(output, str) else tuple(output)
    iu = [sys.input_labels.index(n) for n in ins]
    iy = [sys.output_labels.index(n) for n in outs]
    one = len(iu) == 1 and len(iy) == 1  # one column and one row: vectors, not matrices
    red = modal_reduction(
        A,
        B,
        B[:, iu[0]] if one else B[:, iu],
        C[iy[0], :] if one else C[iy, :],
        tol,
        lambda: transmission_zeros(A, B[:, iu], C[iy, :], np.zeros((len(iy), len(iu)))),
    )
    W_r, V_r = red.W, red.V
    inexact = [sys.input_labels[j] for j in red.inexact]
    cols = [j for j, name in enumerate(sys.input_labels) if name not in inexact]
    B_m = W_r @ B[:, cols]
    C_m = C[iy, :] @ V_r
    system = Realization(
        red.A,
        B_m,
        C_m,
        np.asarray(sys.D)[iy, :][:, cols],
        tuple(sys.input_labels[j] for j in cols),
        outs,
        tuple(f"mode_{k}" for k in range(1, red.A.shape[0] + 1)),
        f"{sys.name}_min",
    )
    return MinimalRealization(system, red.cancelled, W_r, V_r, red.margin, tuple(inexact))
