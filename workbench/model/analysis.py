"""Analysis of the MIDR model as in Section III: minimal realisation, zeros, discretization.

:func:`design_model` turns a rod and a MIDR order into the model the
controller is designed on: the full model (13), its minimal realisation for
the channel from the heat flow of the input segment to the temperature at the
midpoint of the output segment, and the zero-order-hold discretization (14).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from functools import cached_property
from typing import TYPE_CHECKING, Any

import numpy as np

from ..core import defaults
from ..core.errors import OptionError, RunFailure, check_range
from ..systems.lti import Realization
from ..systems.minreal import MinimalRealization, minimal_realization
from .midr import MIDR, MidrModel
from .rod import Rod

if TYPE_CHECKING:  # pragma: no cover
    import control as ct

__all__ = ["DesignModel", "design_model", "relative_degree", "MAX_SAMPLE_TIME", "MIN_SAMPLE_TIME"]

#: Longest sample time of the discrete model, s (the slowest rod mode is a few minutes).
MAX_SAMPLE_TIME = 1e4
#: Shortest sample time, s: a microsecond, far below the rod's fastest mode (a denormal
#: T_s such as 1e-320 s gave a model whose every zero sat on the unit circle).
MIN_SAMPLE_TIME = 1e-6


def relative_degree(sys: Any, rtol: float = 1e-10) -> int:
    """Relative degree of a SISO discrete- or continuous-time model.

    The smallest r >= 1 with ``C A^(r-1) B`` not negligible against
    ``|C| |A|^(r-1) |B|``; ``0`` if ``D`` is not negligible.

    Raises
    ------
    ValueError
        If the transfer function is zero.
    """
    A, B, C, D = (np.asarray(m, dtype=float) for m in (sys.A, sys.B, sys.C, sys.D))
    if abs(D[0, 0]) > rtol * np.linalg.norm(C) * np.linalg.norm(B):
        return 0
    scale = np.linalg.norm(C) * np.linalg.norm(B)
    v = B[:, 0]
    for r in range(1, A.shape[0] + 1):
        if abs(C[0] @ v) > rtol * scale:
            return r
        v = A @ v
        scale *= max(float(np.linalg.norm(A, 2)), 1e-300)
    raise ValueError("relative_degree: the transfer function is zero")


@dataclass(frozen=True)
class DesignModel:
    """The rod model at every stage of Section III.

    Attributes
    ----------
    rod : Rod
        The rod.
    model : MidrModel
        The symbolic MIDR(M) model.
    input_segment, output_segment : int
        Heated segment of the control input u and measured segment midpoint y (from 1).
    sample_time : float
        T_s of the discrete model, s.
    full_lti : Realization
        The continuous MIDR model (13), all inputs and outputs (:attr:`full` is
        the same model in python-control).
    minimal : MinimalRealization
        Its minimal realisation for the channel u -> y (all inputs carried along).
    build_seconds : float
        Time to build the symbolic model and evaluate it, s.
    """

    rod: Rod
    model: MidrModel
    input_segment: int
    output_segment: int
    sample_time: float
    full_lti: Realization
    minimal: MinimalRealization
    build_seconds: float

    @property
    def input_name(self) -> str:
        """Name of the control input, ``Qdot_<input_segment>`` (W)."""
        return f"Qdot_{self.input_segment}"

    @property
    def output_name(self) -> str:
        """Name of the measured output, ``theta_mid_<output_segment>`` (K)."""
        return f"theta_mid_{self.output_segment}"

    # -- the stages in numpy (no python-control needed) ------------------------------
    @property
    def continuous_lti(self) -> Realization:
        """The minimal continuous model, all inputs, output y."""
        return self.minimal.realization

    @cached_property
    def discrete_lti(self) -> Realization:
        """ZOH discretization (14) of the minimal model with period T_s, all inputs."""
        return self.continuous_lti.sample(self.sample_time)

    @cached_property
    def siso_lti(self) -> Realization:
        """The minimal continuous channel u -> y only."""
        return self.continuous_lti[self.output_name, self.input_name]

    @cached_property
    def siso_discrete_lti(self) -> Realization:
        """The discrete channel u -> y: (A, B, C) of (14)."""
        return self.discrete_lti[self.output_name, self.input_name]

    # -- the same stages as python-control models (imported on first use) ----------
    @cached_property
    def full(self) -> ct.StateSpace:
        """The continuous MIDR model (13), all inputs and outputs."""
        return self.full_lti.to_control()

    @cached_property
    def continuous(self) -> ct.StateSpace:
        """The minimal continuous model, all inputs, output y."""
        return self.minimal.system

    @cached_property
    def discrete(self) -> ct.StateSpace:
        """ZOH discretization (14) of the minimal model with period T_s, all inputs."""
        return self.discrete_lti.to_control()

    @cached_property
    def siso(self) -> ct.StateSpace:
        """The minimal continuous channel u -> y only."""
        return self.siso_lti.to_control()

    @cached_property
    def siso_discrete(self) -> ct.StateSpace:
        """The discrete channel u -> y: (A, B, C) of (14)."""
        return self.siso_discrete_lti.to_control()

    # -- the numbers of Section III ---------------------------------------------------
    @cached_property
    def zeros(self) -> np.ndarray:
        """Zeros of the minimal continuous channel u -> y, 1/s, sorted by real part."""
        return np.sort_complex(self.siso_lti.zeros())

    @property
    def poles(self) -> np.ndarray:
        """Poles of the minimal continuous model, 1/s, sorted by real part."""
        return np.sort_complex(self.siso_lti.poles())

    @property
    def rhp_zeros(self) -> np.ndarray:
        """Zeros with positive real part (non-minimum phase), 1/s."""
        z = self.zeros
        return z[z.real > 0]

    @property
    def dc_gain(self) -> float:
        """Static gain from u to y, K/W."""
        return float(np.real(self.siso_lti.dcgain()[0, 0]))

    @cached_property
    def discrete_zeros(self) -> np.ndarray:
        """Zeros of the discrete channel u -> y, sorted by modulus."""
        z = self.siso_discrete_lti.zeros()
        return z[np.argsort(np.abs(z))]

    @property
    def discrete_relative_degree(self) -> int:
        """Relative degree r of the discrete channel (paper: 1)."""
        return relative_degree(self.siso_discrete_lti)

    def full_response(self, omega: np.ndarray) -> np.ndarray:
        """Frequency response of the full MIDR channel u -> y at s = j omega (K/W)."""
        g = self.full_lti[self.output_name, self.input_name]
        return np.asarray(g(1j * np.asarray(omega, dtype=float)), dtype=complex).reshape(-1)


def design_model(
    rod: Rod | None = None,
    order: int = defaults.ORDER,
    input_segment: int = defaults.INPUT_SEGMENT,
    output_segment: int = defaults.OUTPUT_SEGMENT,
    sample_time: float = defaults.SAMPLE_TIME,
) -> DesignModel:
    """Build and analyse the design model of a rod (Section III).

    Parameters
    ----------
    rod : Rod, optional
        The rod; the paper's by default.
    order : int
        Bernstein order M (>= 1).
    input_segment, output_segment : int
        Segment of the control input and of the measured midpoint (1 to S).
    sample_time : float
        T_s, s (> 0).

    Returns
    -------
    DesignModel

    Raises
    ------
    OptionError
        For a value out of range.
    """
    rod = Rod.paper() if rod is None else rod
    method = MIDR(order)
    rod.check_segment("input_segment", input_segment)
    rod.check_segment("output_segment", output_segment)
    sample_time = check_range("ts", sample_time, MIN_SAMPLE_TIME, MAX_SAMPLE_TIME, unit="s")
    t0 = time.perf_counter()
    model = method.build(rod.segments)
    full = model.realization(rod)
    build_seconds = time.perf_counter() - t0
    A = np.asarray(full.A)
    if not (np.all(np.isfinite(A)) and np.all(np.isfinite(np.asarray(full.B)))) or (
        np.abs(A).max() > 1e12
    ):
        raise OptionError(
            "param",
            "physical values that give a model with finite rates (|A| < 1e12 1/s)",
            f"max |A| = {np.abs(A).max():.3g} 1/s",
        )
    try:
        minimal = minimal_realization(full, f"Qdot_{input_segment}", f"theta_mid_{output_segment}")
    except ValueError as exc:
        raise RunFailure(f"minimal realisation of MIDR({order}): {exc}") from None
    return DesignModel(
        rod,
        model,
        int(input_segment),
        int(output_segment),
        sample_time,
        full,
        minimal,
        build_seconds,
    )
