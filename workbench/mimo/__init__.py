"""MIMO ILC of all heated segments: model, inner loop, design problem, backends, trials.

The paper closes with MIMO design as future work; here the 4x4 problem (all
heaters in, all midpoints out) is a first-class design, with the SISO case of
the paper as its m = 1 special case:

:mod:`.model`
    The square MIDR(M) model, its MIMO minimal realisation, transmission zeros, ZOH.
:mod:`.innerloop`
    LQR, state and disturbance observer (one lumped disturbance per channel),
    the m x m feedforward N with ``P_wy(1) = I``, P_wy as an m x m response.
:mod:`.problem`
    Problem (38) with the largest singular value, apart from any solver.
:mod:`.backends`
    The cvxpy SDP and the CasADi NLP, the dense certification by a working
    set, the decentralised baseline.
:mod:`.trials`
    MIMO trials through the plant protocol, saved in a run folder.

:func:`design_mimo` is the pipeline the command line and the studies use.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import partial
from types import SimpleNamespace
from typing import cast

import numpy as np

from ..control.innerloop import InnerLoop as MimoInnerLoop
from ..control.learning import LearningFilter as FirMatrix
from ..core import defaults
from ..design.result import _verify
from ..model.analysis import ALL_SEGMENTS, design_model
from ..model.analysis import DesignModel as MimoModel
from .backends import (
    BACKENDS,
    Decentralised,
    DenseFigures,
    MimoCertificate,
    MimoDesignResult,
    certify_mimo,
    decentralised,
    sigma_over,
    solve_mimo,
)
from .problem import MimoDesignProblem, MimoDesignSettings
from .trials import (
    MimoReference,
    MimoTrialRun,
    MimoTrialSettings,
    default_mimo_reference,
    load_mimo_reference,
    run_mimo_trials,
)

#: The 4x4 design model (every heater in, every midpoint out) of :func:`design_model`.
mimo_model = partial(design_model, inputs=ALL_SEGMENTS, outputs=ALL_SEGMENTS)

__all__ = [
    "BACKENDS",
    "MimoModel",
    "mimo_model",
    "MimoInnerLoop",
    "MimoDesignSettings",
    "MimoDesignProblem",
    "MimoDesignResult",
    "MimoCertificate",
    "Decentralised",
    "DenseFigures",
    "solve_mimo",
    "certify_mimo",
    "decentralised",
    "sigma_over",
    "FirMatrix",
    "MimoReference",
    "MimoTrialSettings",
    "MimoTrialRun",
    "default_mimo_reference",
    "load_mimo_reference",
    "run_mimo_trials",
    "MimoDesign",
    "design_mimo",
]


@dataclass(frozen=True)
class MimoDesign:
    """A MIMO design from the model to the certified L, with its decentralised baseline.

    Attributes
    ----------
    loop : MimoInnerLoop
        The inner loop.
    problem : MimoDesignProblem
        The design problem on its grid.
    certificate : MimoCertificate
        The design solved on the dense grid by the working set.
    result : MimoDesignResult
        The certified taps measured on the problem's grid (the ``design --json`` keys).
    baseline : Decentralised or None
        The decentralised design on the coupled plant.
    """

    loop: MimoInnerLoop
    problem: MimoDesignProblem
    certificate: MimoCertificate
    result: MimoDesignResult
    baseline: Decentralised | None

    @property
    def learning_filter(self) -> FirMatrix:
        """The certified L as a :class:`FirMatrix`."""
        if self.certificate.l is None:
            raise ValueError(f"no learning filter: {self.certificate.result.status}")
        return FirMatrix(self.certificate.l, tuple(int(k) for k in self.problem.powers))

    def curves(self, omega: np.ndarray) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """sigma_max and spectral radius of ``Q (I - P L)`` on ``omega`` for each design."""
        out = {}
        for name, taps in self.taps().items():
            E = self.problem.error_map(taps, omega)
            out[name] = (sigma_over(E), np.abs(np.linalg.eigvals(E)).max(axis=1))
        return out

    def taps(self) -> dict[str, np.ndarray]:
        """The taps of the MIMO design and (if any) of the decentralised one."""
        out = {"MIMO": np.asarray(self.certificate.l)}
        if self.baseline is not None:
            out["decentralised"] = np.asarray(self.baseline.l)
        return out

    def comparison(self) -> dict[str, dict[str, object]]:
        """The MIMO and the decentralised design side by side on the coupled plant.

        For each: the largest singular value of ``Q (I - P L)`` on the design grid,
        on the dense grid and over all frequencies (``hinf_exact``), and the
        largest spectral radius on the dense grid.
        """
        c = self.certificate
        out: dict[str, dict[str, object]] = {
            "mimo": {
                "hinf_grid": self.result.hinf,
                "hinf_dense": c.hinf,
                "spectral_radius_dense": c.spectral_radius,
                "hinf_exact": c.hinf_exact,
                "frequencies": c.frequencies,
            }
        }
        b = self.baseline
        if b is not None:
            d = b.dense
            out["decentralised"] = {
                "hinf_grid": b.hinf,
                "hinf_dense": None if d is None else d.hinf,
                "spectral_radius_dense": None if d is None else d.spectral_radius,
                "hinf_exact": None if d is None else d.hinf_exact,
                "frequencies": None if d is None else d.frequencies,
            }
        return out

    def as_dict(self) -> dict[str, object]:
        """The ``design --json`` keys, then ``dense``, ``per_channel``, ``decentralised``
        and ``comparison`` (:meth:`comparison`)."""
        out = self.result.as_dict()
        out["dense"] = self.certificate.as_dict()
        taps = cast(np.ndarray, self.certificate.l)  # a design holds a certified (taps set) result
        E = self.problem.error_map(taps, self.problem.omega, self.problem.P)
        out["per_channel"] = {
            "hinf_diagonal": np.abs(np.diagonal(E, axis1=1, axis2=2)).max(axis=0).tolist(),
            "max_abs_L_diagonal": np.abs(
                np.diagonal(self.problem.response(taps, self.problem.omega), axis1=1, axis2=2)
            )
            .max(axis=0)
            .tolist(),
        }
        out["decentralised"] = None if self.baseline is None else self.baseline.as_dict()
        out["comparison"] = self.comparison()
        out["model"] = {
            k: v
            for k, v in self.loop.model.summary().items()
            if k in ("order", "states", "minimal_states", "zeros", "rhp_zeros")
        }
        out["N"] = self.loop.N
        return out


def design_mimo(
    settings: MimoDesignSettings | None = None,
    *,
    order: int = defaults.ORDER,
    backend: str = defaults.DESIGN_BACKEND,
    solver: str | None = None,
    frequencies: int = defaults.CERTIFY_FREQUENCIES,
    baseline: bool = True,
    loop: MimoInnerLoop | None = None,
) -> MimoDesign:
    """Model, inner loop, the MIMO design certified on a dense grid, and the baseline.

    Parameters
    ----------
    settings : MimoDesignSettings, optional
        The design options (default: the paper's design (iii) settings, m x m).
    order : int
        MIDR order M of the model (ignored with ``loop``).
    backend, solver : str
        ``cvxpy`` (SDP) or ``casadi`` (NLP) and its solver.
    frequencies : int
        Size of the dense certification grid.
    baseline : bool
        Also design the decentralised baseline.
    loop : MimoInnerLoop, optional
        A designed loop (default: the paper's weights on the 4x4 model of order M).

    Returns
    -------
    MimoDesign
    """
    from ..core.errors import RunFailure

    loop = loop if loop is not None else MimoInnerLoop.paper_mimo(order)
    problem = MimoDesignProblem.from_loop(loop, settings)
    cert = certify_mimo(problem, backend, solver, frequencies=frequencies)
    if not cert.success:
        raise RunFailure(f"MIMO design with {backend}: {cert.result.status}")
    head = {
        key: getattr(cert.result, key)
        for key in (
            "method",
            "backend",
            "solver",
            "status",
            "success",
            "infeasible",
            "iterations",
        )
    }
    head["solve_seconds"] = cert.seconds
    result = MimoDesignResult.assemble(
        problem, head, np.asarray(cert.l).ravel(), dual_bound=cert.lower_bound
    )
    # the bound is the dense problem's: verify it against the cost measured there
    dense = SimpleNamespace(
        hinf=cert.hinf,
        max_abs_L=cert.max_abs_L,
        convergence_at_omega_r=result.convergence_at_omega_r,
    )
    verification = _verify(problem, dense, problem.settings.g, None, cert.lower_bound)  # type: ignore[arg-type]
    result = MimoDesignResult(
        **{**vars(result), "hinf_exact": cert.hinf_exact, "verification": verification}
    )
    base = decentralised(problem, frequencies=frequencies) if baseline else None
    return MimoDesign(loop, problem, cert, result, base)
