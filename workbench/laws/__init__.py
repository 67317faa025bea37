"""Learning laws of the trial runner, behind one interface (:class:`LearningLaw`).

=================  ===========================================  ==========================
name               update                                       needs from the user
=================  ===========================================  ==========================
``paper``          ``Q(v + L e)``, L by (38) (the default)      the design (Q, L)
``p-type``         ``Q(v + gamma e(. + d))`` (Arimoto)          a gain and a shift
``inverse-model``  ``Q(v + gamma L_inv e)``, finite-preview      the model, a gain, preview
                   stable inversion of P_wy
``norm-optimal``   lifted quadratic optimum, factored once      the model, weights
``gradient``       ``v + beta G^T e``, adjoint by simulation    the model, a step
``constrained``    norm-optimal QP within the actuator limits   the model, weights, limits
``data-driven``    P_wy and a bound W on its error estimated    no model: an excitation
                   from the trials, L by (38) robust to W,      amplitude and length, a
                   re-estimated as it learns                    confidence level
=================  ===========================================  ==========================

:func:`make_law` builds one by name from a :class:`LawContext` and its
parameters (validated; an unknown key or a value out of range is one
:class:`~workbench.core.errors.OptionError` naming it and its range).

Every law checks its condition of monotone convergence for the model it is
given when it is built, before trial 1 (:class:`Convergence`, in its
``convergence`` attribute and in ``describe()``): (29) by the exact
all-frequency norm for ``paper``, ``p-type`` and ``inverse-model``, the
conditioning of the lifted normal matrix for ``norm-optimal`` and
``constrained``, ``beta ||G||^2 < 2`` for ``gradient``, the robust bound of
each design for ``data-driven``. Parameters that fail it are refused with a
:class:`ConvergenceError` (an OptionError: one line naming the margin and
where) unless ``force = 1``, which warns (:class:`ConvergenceWarning`).

Every law but ``data-driven`` has a form for m channels (:data:`MULTI_CHANNEL`;
one channel is its 1 x 1 case): v and e are (P, m), and the condition is the
m-channel one, ``sup_w sigma_max(Q(I - P_wy L)) < 1`` with the m x m P_wy for
``paper``, ``p-type`` (L = gamma I z^d) and ``inverse-model`` (the matrix
regularised inverse), and the lifted m x m model's ``||G||_2 <= sum_k ||G_k||_2``
for ``norm-optimal``, ``gradient`` and ``constrained``. ``data-driven`` refuses
several channels with one line (:func:`check_channels`, before any design).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from ..core.errors import OptionError
from ._convergence import Convergence, ConvergenceError, ConvergenceWarning
from .base import LawContext, LearningLaw, Param, check_params
from .constrained import ConstrainedLaw
from .datadriven import DataDrivenLaw
from .gradient import GradientLaw
from .inverse import InverseModelLaw
from .normopt import NormOptimalLaw
from .paper import PaperLaw
from .ptype import PTypeLaw

__all__ = [
    "LAWS",
    "MULTI_CHANNEL",
    "check_channels",
    "LearningLaw",
    "LawContext",
    "Param",
    "check_params",
    "Convergence",
    "ConvergenceError",
    "ConvergenceWarning",
    "make_law",
    "parse_law_params",
    "PaperLaw",
    "PTypeLaw",
    "NormOptimalLaw",
    "GradientLaw",
    "DataDrivenLaw",
    "InverseModelLaw",
    "ConstrainedLaw",
]

#: The laws by name.
LAWS: dict[str, Any] = {
    cls.name: cls
    for cls in (
        PaperLaw,
        PTypeLaw,
        InverseModelLaw,
        NormOptimalLaw,
        GradientLaw,
        ConstrainedLaw,
        DataDrivenLaw,
    )
}


#: The laws with a form for several channels: all but data-driven (it refuses a loop of several).
MULTI_CHANNEL: tuple[str, ...] = tuple(name for name in LAWS if name != DataDrivenLaw.name)


def check_channels(name: str, channels: int) -> None:
    """Refuse a law without a form for ``channels`` channels, before any work.

    The command line calls it with the options, before the inner loop and the
    design; :func:`make_law` calls it too.

    Raises
    ------
    OptionError
        ``law``: a law of one channel only (``data-driven``: its estimate of
        P_wy and the robust design (38) on it are scalar) for several channels.
    """
    if channels > 1 and name in LAWS and name not in MULTI_CHANNEL:
        raise OptionError(
            "law",
            f"one with a form for {channels} channels ({', '.join(MULTI_CHANNEL)}; {name} "
            "identifies and designs for one channel only: give one --inputs and one --outputs)",
            name,
        )


def make_law(
    name: str, context: LawContext, params: Mapping[str, object] | None = None
) -> LearningLaw:
    """The law ``name`` built for ``context`` with ``params`` (defaults for the rest).

    Raises
    ------
    OptionError
        ``law``: not a known name, or one without a form for the loop's channels
        (:func:`check_channels`); ``law_param KEY``: a bad parameter.
    """
    if name not in LAWS:
        raise OptionError("law", "one of " + ", ".join(LAWS), name)
    check_channels(name, context.loop.m)
    law: LearningLaw = LAWS[name](context, dict(params or {}))
    return law


def parse_law_params(items: Sequence[str] | None) -> dict[str, str]:
    """``["KEY=VALUE", ...]`` as a dict (values as text, checked by the law).

    Raises
    ------
    OptionError
        ``law_param``: an item without ``=``, an empty key, or a key given twice.
    """
    out: dict[str, str] = {}
    for item in items or ():
        key, sep, value = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise OptionError("law_param", "KEY=VALUE", item)
        if key in out:
            raise OptionError("law_param", f"each key once ({key} given twice)", item)
        out[key] = value.strip()
    return out
