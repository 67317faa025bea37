"""The design pipeline for any channel set: model, inner loop, L certified on a dense grid.

:func:`design` runs the model of the channel set
(:func:`~workbench.model.analysis.design_model`), the inner loop
(:class:`~workbench.control.innerloop.InnerLoop`), problem (38)
(:class:`~workbench.design.problem.DesignProblem`), its certification on a dense
grid by the working set (:func:`~workbench.design.certify.certify_dense`) and,
for m > 1 channels, the decentralised baseline
(:func:`~workbench.design.decentralised.decentralised`). One channel is the
paper's problem; ``inputs=outputs=(1, 2, 3, 4)`` the 4x4 one (``workbench mimo
design`` and the MIMO section of the report use it with their defaults).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np

from ..control.learning import LearningFilter
from ..core import defaults
from ..core.errors import RunFailure
from .certify import DenseCertificate, ExchangeRules, certify_dense
from .decentralised import Decentralised, decentralised
from .problem import DesignProblem, DesignSettings, sigma_max
from .result import DesignResult, SolveReport

if TYPE_CHECKING:  # python-control is imported by the inner loop only when one is designed
    from ..control.innerloop import InnerLoop

__all__ = ["Design", "design", "certify", "solve_on_grid"]

#: :func:`~workbench.design.certify.certify_dense` under the pipeline's name.
certify = certify_dense


@dataclass(frozen=True)
class Design:
    """A design from the model to the certified L, with (m > 1) its decentralised baseline.

    Attributes
    ----------
    loop : InnerLoop
        The inner loop.
    problem : DesignProblem
        The design problem on its grid.
    certificate : DenseCertificate
        The design solved on the dense grid by the working set.
    result : DesignResult
        The certified taps measured on the problem's grid (the ``design --json``
        keys), with the success rule applied on the dense grid (``verified``).
    baseline : Decentralised or None
        The decentralised design on the coupled plant.
    """

    loop: InnerLoop
    problem: DesignProblem
    certificate: DenseCertificate
    result: DesignResult
    baseline: Decentralised | None

    @property
    def learning_filter(self) -> LearningFilter:
        """The certified L."""
        if self.certificate.l is None:
            raise ValueError(f"no learning filter: {self.certificate.result.status}")
        return self.problem.learning_filter(self.certificate.l)

    def taps(self) -> dict[str, np.ndarray]:
        """The taps of the design (``MIMO`` for m > 1) and (if any) of the decentralised one."""
        name = "MIMO" if self.problem.m > 1 else "L"
        out = {name: np.asarray(self.certificate.l)}
        if self.baseline is not None:
            out["decentralised"] = np.asarray(self.baseline.l)
        return out

    def curves(self, omega: np.ndarray) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """sigma_max and spectral radius of ``Q (I - P L)`` on ``omega`` for each design."""
        out = {}
        for name, taps in self.taps().items():
            E = self.problem.error_map(taps, omega)
            out[name] = (sigma_max(E), np.abs(np.linalg.eigvals(E)).max(axis=1))
        return out

    def comparison(self) -> dict[str, dict[str, object]]:
        """The design and the decentralised one side by side on the coupled plant.

        For each: the largest singular value of ``Q (I - P L)`` on the design grid,
        on the dense grid and over all frequencies (``hinf_exact``), and the
        largest spectral radius on the dense grid.
        """
        c = self.certificate
        out: dict[str, dict[str, object]] = {
            "design": {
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
        """The ``design --json`` keys, then ``dense``, ``per_channel``, ``decentralised``,
        ``comparison`` (:meth:`comparison`), ``model`` and ``N``."""
        out = self.result.as_dict()
        out["dense"] = self.certificate.as_dict()
        taps = self.certificate.l
        E = self.problem.error_map(taps, self.problem.omega, self.problem.Pm)  # type: ignore[arg-type]
        L = self.problem.response(taps, self.problem.omega)  # type: ignore[arg-type]
        out["per_channel"] = {
            "hinf_diagonal": np.abs(np.diagonal(E, axis1=1, axis2=2)).max(axis=0).tolist(),
            "max_abs_L_diagonal": np.abs(np.diagonal(L, axis1=1, axis2=2)).max(axis=0).tolist(),
        }
        out["decentralised"] = None if self.baseline is None else self.baseline.as_dict()
        out["comparison"] = self.comparison()
        summary = self.loop.model.summary()
        keys = ("order", "inputs", "outputs", "states", "minimal_states", "zeros", "rhp_zeros")
        out["model"] = {k: summary[k] for k in keys}
        out["N"] = self.loop.N
        return out


def _measured(problem: DesignProblem, cert: DenseCertificate) -> DesignResult:
    """The certified taps measured on the problem's grid, the success rule on the dense grid."""
    r = cert.result
    report = SolveReport(
        r.method, r.backend, r.solver, r.status, True, r.infeasible, r.iterations, cert.seconds
    )
    g, omega_r = problem.values()
    measured = DesignResult.assemble(
        problem, report, g, omega_r, coefficients=cert.l, dual_bound=cert.lower_bound
    )
    verified = cert.verified  # the bound is the dense problem's
    return replace(measured, verified=verified, success=verified.passed)


def solve_on_grid(
    problem: DesignProblem, backend: str = defaults.DESIGN_BACKEND, solver: str | None = None
) -> DesignResult:
    """(38) on the problem's own grid; for several channels by the working set.

    One channel: :func:`~workbench.design.solve.solve` (the whole grid, the paper's
    problem, every bit as before). m > 1: :func:`~workbench.design.certify.certify_dense`
    with the dense grid equal to the design grid, which reaches the whole grid's
    optimum (tests/mimo/test_working_set_whole_grid.py: to 1e-7, each certified bound
    below the other's optimum) in 0.03x to 0.10x of its time on the 4x4 default design.

    Returns
    -------
    DesignResult
        Not ``success`` (with the solver's status) when no taps were found.
    """
    if problem.m == 1:
        from . import solve  # the package's (what a caller patches)

        return solve(problem, backend, solver)
    cert = certify_dense(problem, backend, solver, frequencies=problem.settings.grid)
    if cert.l is None:
        return cert.result
    return _measured(problem, cert)


def design(
    settings: DesignSettings | None = None,
    *,
    inputs: object = None,
    outputs: object = None,
    order: int = defaults.ORDER,
    backend: str = defaults.DESIGN_BACKEND,
    solver: str | None = None,
    frequencies: int = defaults.CERTIFY_FREQUENCIES,
    baseline: bool = True,
    loop: InnerLoop | None = None,
    rules: ExchangeRules | None = None,
) -> Design:
    """Model, inner loop, the design certified on a dense grid, and the baseline.

    Parameters
    ----------
    settings : DesignSettings, optional
        The design options (default: the paper's design (iii), with
        :data:`~workbench.core.defaults.MIMO_DESIGN_G` as g for m > 1).
    inputs, outputs : int, str or sequence of int, optional
        The channel set (default the paper's; ignored with ``loop``).
    order : int
        MIDR order M of the model (ignored with ``loop``).
    backend, solver : str
        ``cvxpy`` (SOCP or SDP) or ``casadi`` (NLP) and its solver.
    frequencies : int
        Size of the dense certification grid.
    baseline : bool
        Also design the decentralised baseline (m > 1 only).
    loop : InnerLoop, optional
        A designed loop (default: the paper's weights on the model of the channel set).
    rules : ExchangeRules, optional
        The working set's rules (default: by the problem's form, see
        :func:`~workbench.design.certify.certify_dense`).

    Returns
    -------
    Design

    Raises
    ------
    RunFailure
        When the certification finds no taps (its verdict on taps it found is
        ``result.verified``).
    """
    if loop is None:
        from ..control.innerloop import InnerLoop

        loop = InnerLoop.paper(inputs, outputs, order)
    if settings is None:  # the paper's design (iii); the 4x4 designs' bound g for m > 1
        settings = DesignSettings(g=defaults.DESIGN_G if loop.m == 1 else defaults.MIMO_DESIGN_G)
    problem = DesignProblem.from_loop(loop, settings)
    cert = certify_dense(problem, backend, solver, frequencies=frequencies, rules=rules)
    if cert.l is None:
        raise RunFailure(f"design with {backend}: {cert.result.status}")
    result = _measured(problem, cert)
    base = None
    if baseline and problem.m > 1:
        base = decentralised(problem, frequencies=frequencies)
    return Design(loop, problem, cert, result, base)
