"""Each law's condition of monotone convergence, checked for its model before trial 1.

A law is built for a model (:class:`~workbench.laws.LawContext`: the inner
loop, its Q-filter and L) and, before the first trial, states and checks the
condition under which its update converges monotonically on that model. The
result is a :class:`Convergence`: the condition, the certified value of its
left side and its bound, the margin between them, where it is closest (a
frequency, or the lifted plant's gain), the guaranteed rate and the sense of
"monotone". Parameters that violate it are refused with one line naming the
margin and the frequency (:class:`ConvergenceError`, an
:class:`~workbench.core.errors.OptionError`: exit 2 on the command line) unless the
law is given ``force = 1``; then it warns (:class:`ConvergenceWarning`) and runs.

The conditions, by law:

* ``paper``, ``p-type``, ``inverse-model``: the update is
  ``v_{k+1} = Q(v_k + L_law e_k)``; with (28) (a stable inner loop) it
  converges monotonically when (29) ``sup_w |Q (1 - P_wy L_law)| < 1`` over
  *all* frequencies. The supremum is the exact one of
  :func:`workbench.design.hinfnorm.hinf_exact` (the figure ``hinf_exact`` of a
  design), not a grid maximum: :func:`frequency_condition`. The rate is that
  supremum: ``||v_{k+1} - v_inf|| <= gamma ||v_k - v_inf||`` in l2 over an
  infinite trial (on a finite trial the ends add edge effects: the padding of
  Q and the error samples that L would read beyond the trial's end).
* ``norm-optimal`` and ``constrained``: the update minimises a quadratic cost
  on the lifted model, so the cost of the error cannot grow; what the
  implementation needs is a positive definite, well conditioned normal matrix
  ``H = w_e G^T G + (w_Delta + w_v) I`` (:func:`lifted_gain_bound` bounds
  ``||G||_2`` rigorously).
* ``gradient``: ``e_{k+1} = (I - beta G G^T) e_k`` is monotone exactly when
  ``beta ||G||_2^2 <= 2``; checked with the same rigorous bound on ``||G||_2``.
* ``data-driven``: no model before trial 1; every L it designs carries the
  robust bound of (38) on its estimate, and an L without ``gamma < gamma_max``
  is never used (:mod:`workbench.laws.datadriven`).
"""

from __future__ import annotations

import math
import warnings
from collections import OrderedDict
from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ..core.errors import OptionError
from ._supremum import sigma_bound
from .base import Param

if TYPE_CHECKING:
    from ..control.innerloop import InnerLoop
    from ..control.qfilter import QFilter
    from ..design.hinfnorm import ExactNorm

__all__ = [
    "FORCE",
    "Convergence",
    "ConvergenceError",
    "ConvergenceWarning",
    "enforce",
    "frequency_certificate",
    "frequency_condition",
    "gradient_certificate",
    "lifted_gain_bound",
    "quadratic_certificate",
    "quadratic_checked",
]

#: The parameter every law has: run even when its convergence condition fails.
FORCE = Param(
    0, 0, 1, "1", "run even when the convergence condition fails (1, with a warning)", integer=True
)

#: Largest condition number of a normal matrix that the laws' Cholesky solves accept: the
#: update is then exact to about ``cond * eps`` = 2e-8 relative, far below any decrease.
MAX_CONDITION = 1e8

#: The branch-and-bound's budget in :func:`frequency_condition`: most intervals kept at a
#: level (beyond, the bound reached is the value; a flat function near 1, as
#: ``|1 - P L|`` without a Q-filter, is then not certified rather than bounded for minutes).
MAX_INTERVALS = 8192

#: Results of :func:`frequency_condition` kept (a law built again for the same model and
#: parameters, as a study does for every rod, does not recompute its certificate).
_CACHE_SIZE = 32
_cache: OrderedDict[tuple[object, ...], ExactNorm | None] = OrderedDict()


@dataclass(frozen=True)
class Convergence:
    """A law's condition of monotone convergence on its model, and whether it holds.

    Parameters
    ----------
    law : str
        The law's name.
    condition : str
        The condition, as a formula (``sup_w |Q(1 - P_wy L)| < 1``).
    value : float or None
        The certified upper bound of its left side (None: not known before
        trial 1, the data-driven law's case).
    bound : float
        Its right side.
    certified : bool or None
        Whether ``value < bound`` (None: pending, checked later by the law).
    where : str
        Where the left side is largest (a frequency) or what bounds it.
    frequency : float or None
        That frequency, rad/sample.
    rate : float or None
        The guaranteed contraction per trial in the sense of ``sense``
        (1: non-increasing only; None: none guaranteed).
    sense : str
        What is monotone, in which norm.
    method : str
        How ``value`` was computed.
    """

    law: str
    condition: str
    value: float | None
    bound: float
    certified: bool | None
    where: str
    frequency: float | None
    rate: float | None
    sense: str
    method: str

    @property
    def margin(self) -> float | None:
        """``bound - value`` (negative: violated)."""
        return None if self.value is None else self.bound - self.value

    def summary(self) -> str:
        """One line: the condition, its value and margin, where, and the verdict."""
        if self.value is None:
            return f"{self.condition}: {self.where}"
        verdict = "certified" if self.certified else "NOT certified"
        op = "<" if self.certified else ">="
        return (
            f"{self.condition}: {_number(self.value, self.bound)} {op} {self.bound:g} {self.where} "
            f"(margin {self.margin:+.3g}; {self.method}): {verdict}"
        )

    def as_dict(self) -> dict[str, object]:
        """The fields (and the margin) as plain values, for ``config.json``."""
        return {
            "condition": self.condition,
            "value": self.value,
            "bound": self.bound,
            "margin": self.margin,
            "certified": self.certified,
            "where": self.where,
            "frequency": self.frequency,
            "rate": self.rate,
            "sense": self.sense,
            "method": self.method,
        }


class ConvergenceError(OptionError):
    """Parameters that violate the law's convergence condition on its model (one line).

    Parameters
    ----------
    convergence : Convergence
        The failed check.
    params : str
        The parameters that set it (``gain 0.5, shift 1``).
    hint : str
        What to change.
    """

    def __init__(self, convergence: Convergence, params: str, hint: str) -> None:
        self.convergence = convergence
        super().__init__("law_param", "parameters that meet the convergence condition", params)
        self._text = _failure(convergence, params, hint)
        self.args = (f"{self._text}; or law_param force=1 to run it anyway",)

    def as_flag(self) -> str:
        """The message with the override spelled as a command-line option."""
        return f"{self._text}; or --law-param force=1 to run it anyway"


class ConvergenceWarning(UserWarning):
    """A law runs without its convergence guarantee (its parameters were forced)."""


def _number(value: float, bound: float) -> str:
    """``value`` with 4 significant digits, more where it would read as ``bound``."""
    for digits in range(4, 13):
        text = f"{value:.{digits}g}"
        if value == bound or float(text) != bound:
            return text
    return repr(value)


def _failure(conv: Convergence, params: str, hint: str) -> str:
    value = "unknown" if conv.value is None else _number(conv.value, conv.bound)
    margin = "" if conv.margin is None else f", margin {conv.margin:+.3g}"
    return (
        f"law {conv.law} ({params}) is not certified to converge monotonically on this model: "
        f"{conv.condition} fails, {value} {conv.where}{margin}; {hint}"
    )


def enforce(conv: Convergence, force: bool, params: str, hint: str) -> None:
    """Refuse a failed check (or, with ``force``, warn and go on).

    Raises
    ------
    ConvergenceError
        ``conv.certified`` is False and ``force`` is not set.
    """
    if conv.certified is not False:
        return
    if not force:
        raise ConvergenceError(conv, params, hint)
    warnings.warn(
        _failure(conv, params, hint).replace("; " + hint, "") + "; running anyway (force=1)",
        ConvergenceWarning,
        stacklevel=3,
    )


def _pwy_state_space(loop: InnerLoop) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """``(A, b, c)`` of the loop's P_wy, as the design problem takes it."""
    from ..design.problem import DesignProblem

    return DesignProblem.from_loop(loop).pwy_ss


def _key(*parts: object) -> tuple[object, ...]:
    out: list[object] = []
    for part in parts:
        if isinstance(part, np.ndarray):
            out.append((part.shape, part.tobytes()))
        else:
            out.append(part)
    return tuple(out)


def frequency_condition(
    loop: InnerLoop,
    qfilter: QFilter | None,
    taps: np.ndarray,
    delay: int = 0,
    powers: tuple[int, ...] | None = None,
    realised: bool = True,
) -> ExactNorm | None:
    """``sup_w |Q (1 - P_wy L)|`` over all frequencies, L given by its taps.

    Parameters
    ----------
    loop : InnerLoop
        The model: its P_wy (30).
    qfilter : QFilter or None
        The law's Q-filter (None: Q = 1).
    taps : numpy.ndarray
        ``l_1 .. l_s`` of ``L = z^{-delay} (l_1 z + ... + l_s z^s)``.
    delay : int
        See :func:`workbench.design.hinfnorm.hinf_exact`.
    powers : tuple of int, optional
        The powers of q of the ``(s, m, m)`` taps of m channels.
    realised : bool
        m channels: :func:`~workbench.design.hinfnorm.hinf_exact` (AB13DD of a
        realisation of L: for a short L, as the paper's design) or, False, the
        verified bound of :func:`workbench.laws._supremum.sigma_bound` (no
        realisation: for a long L, a shifted gain or a finite-preview inverse).

    Returns
    -------
    ExactNorm or None
        None when P_wy has no finite or modal norm (unstable or defective).
    """
    from ..design.hinfnorm import hinf_exact

    ss = _pwy_state_space(loop)
    if ss is None:
        return None
    taps = np.asarray(taps, float)
    taps = taps.ravel() if powers is None else taps
    q_key = None if qfilter is None else (qfilter.order, qfilter.cutoff_hz, qfilter.sample_time)
    key = _key(*ss, q_key, taps, int(delay), powers, realised or powers is None)
    if key in _cache:
        _cache.move_to_end(key)
        return _cache[key]
    try:
        if powers is not None and not realised:
            return _remember(key, sigma_bound(ss, qfilter, taps, np.asarray(powers)))
        result: ExactNorm | None = hinf_exact(
            ss,
            qfilter,
            taps,
            None if powers is None else np.asarray(powers),
            delay=int(delay),
            max_intervals=MAX_INTERVALS,
        )
    except np.linalg.LinAlgError:
        result = None
    return _remember(key, result)


def _remember(key: tuple[object, ...], result: ExactNorm | None) -> ExactNorm | None:
    """``result`` kept in the cache under ``key`` (the oldest dropped beyond its size)."""
    _cache[key] = result
    while len(_cache) > _CACHE_SIZE:
        _cache.popitem(last=False)
    return result


def frequency_certificate(
    law: str,
    loop: InnerLoop,
    qfilter: QFilter | None,
    taps: np.ndarray,
    delay: int,
    condition: str,
    powers: tuple[int, ...] | None = None,
    realised: bool = True,
) -> Convergence:
    """The check of (28) and (29) for ``v_{k+1} = Q(v_k + L e_k)`` (see the module notes).

    ``taps`` are the taps of one channel, or with ``powers`` the (s, m, m)
    matrices of m channels (the supremum of the largest singular value; with
    ``realised`` False by the verified bound of :mod:`workbench.laws._supremum`).
    """
    sense = "||v_k - v_inf||_2 over an infinite trial, by (29)"
    method = "exact sup over all frequencies (hinf_exact)"
    if powers is not None and not realised:
        method = "verified upper bound of the sup over all frequencies (sigma_bound)"
    if qfilter is None:
        condition = condition.replace("Q(", "(")
    rho = float(loop.spectral_radius)
    if not rho < 1.0:
        return Convergence(
            law, "(28) rho(A_cl) < 1", rho, 1.0, False, "(the inner loop is unstable)", None,
            None, sense, "eigenvalues of A_cl",
        )  # fmt: skip
    exact = frequency_condition(loop, qfilter, taps, delay, powers, realised)
    if exact is None:
        return Convergence(
            law, condition, None, 1.0, False, "(P_wy of the model has no modal form to check)",
            None, None, sense, method,
        )  # fmt: skip
    w = exact.frequency
    where = f"at {w:.4g} rad/sample ({w / (2 * math.pi * loop.model.sample_time) * 1e3:.3g} mHz)"
    if not exact.converged:  # the budget ran out: value is the bound reached, still rigorous
        where = f"(an upper bound; the largest value found is {exact.attained:.6g} {where})"
    ok = exact.value < 1.0
    return Convergence(
        law, condition, exact.value, 1.0, ok, where, w, exact.value if ok else None, sense, method
    )


def lifted_gain_bound(markov_y: np.ndarray) -> float:
    """A rigorous upper bound on ``||G||_2`` of a lifted (lower-triangular Toeplitz) plant.

    ``||G||_2 <= sqrt(||G||_1 ||G||_inf)``, and each of those is at most the sum
    of the absolute Markov parameters ``sum_k |g_k|`` (every column and row of
    G holds a part of them): ``||G||_2 <= ||g||_1``.

    Parameters
    ----------
    markov_y : numpy.ndarray
        The Markov parameters ``g_0 .. g_{P-1}`` of the trial (its first column), K/K;
        for m channels the (P, m, m) blocks (the bound is then ``sum_k ||G_k||_2``).

    Returns
    -------
    float
        The bound, K/K.
    """
    g = np.asarray(markov_y, float)
    if g.ndim == 3:  # m channels: ||G||_2 <= sum_k ||G_k||_2 (G a sum of shifted blocks)
        return float(np.sum(np.linalg.norm(g, 2, axis=(1, 2))))
    return float(np.sum(np.abs(g)))


def quadratic_certificate(
    law: str, markov_y: np.ndarray, we: float, wd: float, wv: float
) -> Convergence:
    """The check of a lifted quadratic update (norm-optimal, constrained): its normal matrix.

    The update minimises ``w_e ||e_{k+1}||^2 + w_Delta ||v_{k+1} - v_k||^2 + w_v
    ||v_{k+1}||^2`` on the model, whose Hessian ``H = w_e G^T G + (w_Delta + w_v) I``
    is positive definite for ``w_Delta + w_v > 0`` with
    ``cond(H) <= (w_e ||G||^2 + w_Delta + w_v) / (w_Delta + w_v)``. With ``w_v = 0``
    ``e_{k+1} = (I + (w_e / w_Delta) G G^T)^{-1} e_k``: ``||e_k||`` never grows
    (rate 1: G is singular, its first row is zero). With ``w_v > 0`` the error
    converges to a limit ``e_inf`` and ``||e_{k+1} - e_inf|| <= w_Delta / (w_Delta + w_v)
    ||e_k - e_inf||``.
    """
    gnorm = lifted_gain_bound(markov_y)
    reg = wd + wv
    cond = (we * gnorm**2 + reg) / reg if reg > 0 else math.inf
    ok = bool(cond <= MAX_CONDITION)
    if wv > 0:
        sense = "||e_k - e_inf||_2 of the model's error on the trial (lifted)"
        rate = wd / reg
    else:
        sense = "||e_k||_2 of the model's error on the trial (lifted), never increasing"
        rate = 1.0
    return Convergence(
        law,
        "cond(w_e G^T G + (w_Delta + w_v) I) <= 1e8",
        cond,
        MAX_CONDITION,
        ok,
        f"(||G||_2 <= ||g||_1 = {gnorm:.4g} K/K)",
        None,
        rate if ok else None,
        sense,
        "rigorous bound from the lifted model's Markov parameters",
    )


def quadratic_checked(
    law: str, params: Mapping[str, float | int], markov_y: np.ndarray
) -> Convergence:
    """:func:`quadratic_certificate` of the weights in a law's ``params``, enforced.

    Raises
    ------
    ConvergenceError
        The check fails and ``params["force"]`` is 0.
    """
    we, wd, wv = (float(params[k]) for k in ("weight_error", "weight_change", "weight_input"))
    conv = quadratic_certificate(law, markov_y, we, wd, wv)
    enforce(
        conv,
        bool(params["force"]),
        f"weight_error {we:g}, weight_change {wd:g}, weight_input {wv:g}",
        "raise weight_change (or weight_input) relative to weight_error",
    )
    return conv


def gradient_certificate(law: str, markov_y: np.ndarray, beta: float) -> Convergence:
    """The check of ``v_{k+1} = v_k + beta G^T e_k``: ``beta ||G||_2^2 < 2``.

    ``e_{k+1} = (I - beta G G^T) e_k`` on the model, whose norm is at most 1
    exactly when ``beta ||G||_2^2 <= 2``; ``||G||_2`` is bounded above by
    :func:`lifted_gain_bound`, so the value checked is an upper bound.
    """
    gnorm = lifted_gain_bound(markov_y)
    value = beta * gnorm**2
    ok = bool(value < 2.0)
    return Convergence(
        law,
        "beta ||G||_2^2 < 2",
        value,
        2.0,
        ok,
        f"(beta {beta:.4g}, ||G||_2 <= ||g||_1 = {gnorm:.4g} K/K)",
        None,
        1.0 if ok else None,
        "||e_k||_2 of the model's error on the trial (lifted), never increasing",
        "rigorous bound from the lifted model's Markov parameters",
    )
