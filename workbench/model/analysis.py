"""Analysis of the MIDR model as in Section III: minimal realisation, zeros, discretization.

:func:`design_model` turns a rod, a MIDR order and a channel set (which heaters
are the control inputs, which segment midpoints are measured) into the model
the controller is designed on: the full model (13), its minimal realisation for
those channels and the zero-order-hold discretization (14). The paper's problem
is one channel, ``Qdot_1 -> theta_mid_2`` (the default); all four heaters and
midpoints are the 4x4 problem of its future work. Channel sets are square (as
many midpoints as heaters): the inner loop and the design need that.

With one channel the figures are scalars as in the paper (a gain, a zero list
of the transfer function); with m channels, m x m matrices and transmission
zeros. Zeros come from one routine, Slycot's AB08ND
(:func:`workbench.systems.lti.transmission_zeros`).
"""

from __future__ import annotations

import time
from collections.abc import Iterable
from dataclasses import dataclass
from functools import cached_property
from typing import TYPE_CHECKING, Any, cast

import numpy as np

from ..core import defaults
from ..core.errors import OptionError, RunFailure, check_range
from ..systems.lti import Realization
from ..systems.minreal import MinimalRealization, minimal_realization
from .midr import MIDR, MidrModel
from .rod import Rod

if TYPE_CHECKING:  # pragma: no cover
    import control as ct

__all__ = [
    "DesignModel",
    "design_model",
    "check_channels",
    "relative_degree",
    "MAX_SAMPLE_TIME",
    "MIN_SAMPLE_TIME",
    "ALL_SEGMENTS",
]

#: Longest sample time of the discrete model, s (the slowest rod mode is a few minutes).
MAX_SAMPLE_TIME = 1e4
#: Shortest sample time, s: a microsecond, far below the rod's fastest mode (a denormal
#: T_s such as 1e-320 s gave a model whose every zero sat on the unit circle).
MIN_SAMPLE_TIME = 1e-6
#: Every heater and every midpoint of the paper's rod: the 4x4 problem.
ALL_SEGMENTS = (1, 2, 3, 4)


def relative_degree(sys: Any, rtol: float = 1e-10) -> int:
    """Relative degree of a discrete- or continuous-time model.

    The smallest r >= 1 with ``C A^(r-1) B`` not negligible against
    ``|C| |A|^(r-1) |B|`` (a matrix for several inputs and outputs: its norm);
    ``0`` if ``D`` is not negligible.

    Raises
    ------
    ValueError
        If the transfer function is zero.
    """
    A, B, C, D = (np.asarray(m, dtype=float) for m in (sys.A, sys.B, sys.C, sys.D))
    one = B.shape[1] == 1 and C.shape[0] == 1
    d = abs(D[0, 0]) if one else np.linalg.norm(D)
    if d > rtol * np.linalg.norm(C) * np.linalg.norm(B):
        return 0
    scale = np.linalg.norm(C) * np.linalg.norm(B)
    v = B[:, 0] if one else B
    for r in range(1, A.shape[0] + 1):
        if (abs(C[0] @ v) if one else np.linalg.norm(C @ v)) > rtol * scale:
            return r
        v = A @ v
        scale *= max(float(np.linalg.norm(A, 2)), 1e-300)
    raise ValueError("relative_degree: the transfer function is zero")


def _segments(option: str, value: object, segments: int) -> tuple[int, ...]:
    """``value`` (an int, ``"1,2"`` or a sequence of ints) as distinct segments 1..S."""
    if isinstance(value, str):
        items: list[Any] = value.split(",")
    elif isinstance(value, int | np.integer):
        items = [value]
    else:
        try:
            items = list(cast("Iterable[Any]", value))
        except TypeError:
            items = []
    seq: list[int] = []
    for v in items:
        try:
            f = float(v.strip() if isinstance(v, str) else v)
        except (TypeError, ValueError):
            break
        if isinstance(v, bool) or not 1 <= f <= segments or f != int(f):
            break
        seq.append(int(f))
    if not items or len(seq) != len(items) or len(set(seq)) != len(seq):
        allowed = f"distinct segments from 1 to {segments} (e.g. 1 or 1,2,3,4)"
        raise OptionError(option, allowed, value)
    return tuple(seq)


def check_channels(
    inputs: object, outputs: object, segments: int = defaults.SEGMENTS
) -> tuple[tuple[int, ...], tuple[int, ...]]:
    """A channel set, validated: the heated segments and the measured midpoints.

    Parameters
    ----------
    inputs, outputs : int, str or sequence of int
        Segments (from 1) of the control inputs ``Qdot_i`` and of the measured
        midpoints ``theta_mid_j``: one number, a comma-separated list such as
        ``"1,2,3,4"``, or a sequence. Channel k is ``Qdot_<inputs[k]> ->
        theta_mid_<outputs[k]>``.
    segments : int
        Number of segments S of the rod.

    Returns
    -------
    tuple of tuple of int
        ``(inputs, outputs)``.

    Raises
    ------
    OptionError
        ``inputs`` or ``outputs``: not distinct segments of the rod, or (``outputs``)
        not as many as the inputs: a non-square channel set, which the inner loop
        and the design do not support.
    """
    ins = _segments("inputs", inputs, segments)
    outs = _segments("outputs", outputs, segments)
    if len(outs) != len(ins):
        raise OptionError(
            "outputs",
            f"{len(ins)} segment(s), as many as the inputs (a square channel set; "
            f"{len(ins)} heater(s) and {len(outs)} midpoint(s) is not supported)",
            outputs,
        )
    return ins, outs


@dataclass(frozen=True)
class DesignModel:
    """The rod model at every stage of Section III, for one channel set.

    Attributes
    ----------
    rod : Rod
        The rod.
    model : MidrModel
        The symbolic MIDR(M) model.
    input_segments, output_segments : tuple of int
        Heated segments of the control inputs u and measured segment midpoints y
        (from 1), as many of each.
    sample_time : float
        T_s of the discrete model, s.
    full_lti : Realization
        The continuous MIDR model (13), all inputs and outputs (:attr:`full` is
        the same model in python-control).
    minimal : MinimalRealization
        Its minimal realisation for the channels u -> y (the other inputs carried along).
    build_seconds : float
        Time to build the symbolic model and evaluate it, s.

    Notes
    -----
    The ``siso*`` stages hold the control channels only (u -> y): the paper's
    single-input single-output model for one channel, the m x m one for m.
    """

    rod: Rod
    model: MidrModel
    input_segments: tuple[int, ...]
    output_segments: tuple[int, ...]
    sample_time: float
    full_lti: Realization
    minimal: MinimalRealization
    build_seconds: float

    # -- the channels ----------------------------------------------------------------
    @property
    def channels(self) -> int:
        """Number m of channels (control inputs, as many measured outputs)."""
        return len(self.input_segments)

    @property
    def input_names(self) -> tuple[str, ...]:
        """``Qdot_<i>`` of the control inputs (W)."""
        return tuple(f"Qdot_{i}" for i in self.input_segments)

    @property
    def output_names(self) -> tuple[str, ...]:
        """``theta_mid_<j>`` of the measured outputs (K)."""
        return tuple(f"theta_mid_{j}" for j in self.output_segments)

    def _one(self, values: tuple[Any, ...]) -> Any:
        if len(values) != 1:
            raise OptionError(
                "inputs", "one heater (this needs a single-channel model)", self.input_segments
            )
        return values[0]

    @property
    def input_segment(self) -> int:
        """The heated segment of a single-channel model (OptionError for several)."""
        return int(self._one(self.input_segments))

    @property
    def output_segment(self) -> int:
        """The measured segment of a single-channel model (OptionError for several)."""
        return int(self._one(self.output_segments))

    @property
    def input_name(self) -> str:
        """Name of the control input of a single-channel model, ``Qdot_<i>`` (W)."""
        return str(self._one(self.input_names))

    @property
    def output_name(self) -> str:
        """Name of the measured output of a single-channel model, ``theta_mid_<j>`` (K)."""
        return str(self._one(self.output_names))

    # -- the stages in numpy (no python-control needed) ------------------------------
    @property
    def continuous_lti(self) -> Realization:
        """The minimal continuous model, the inputs it carries, outputs y."""
        return self.minimal.realization

    @cached_property
    def discrete_lti(self) -> Realization:
        """ZOH discretization (14) of the minimal model with period T_s, all its inputs."""
        return self.continuous_lti.sample(self.sample_time)

    @cached_property
    def siso_lti(self) -> Realization:
        """The minimal continuous channels u -> y only."""
        return self.continuous_lti[list(self.output_names), list(self.input_names)]

    @cached_property
    def siso_discrete_lti(self) -> Realization:
        """The discrete channels u -> y: (A, B, C) of (14)."""
        return self.discrete_lti[list(self.output_names), list(self.input_names)]

    # -- the same stages as python-control models (imported on first use) ----------
    @cached_property
    def full(self) -> ct.StateSpace:
        """The continuous MIDR model (13), all inputs and outputs."""
        return self.full_lti.to_control()

    @cached_property
    def continuous(self) -> ct.StateSpace:
        """The minimal continuous model, the inputs it carries, outputs y."""
        return self.minimal.system

    @cached_property
    def discrete(self) -> ct.StateSpace:
        """ZOH discretization (14) of the minimal model with period T_s, all its inputs."""
        return self.discrete_lti.to_control()

    @cached_property
    def siso(self) -> ct.StateSpace:
        """The minimal continuous channels u -> y only."""
        return self.siso_lti.to_control()

    @cached_property
    def siso_discrete(self) -> ct.StateSpace:
        """The discrete channels u -> y: (A, B, C) of (14)."""
        return self.siso_discrete_lti.to_control()

    # -- the numbers of Section III ---------------------------------------------------
    @cached_property
    def zeros(self) -> np.ndarray:
        """(Transmission) zeros of the minimal continuous channels u -> y, 1/s, by real part."""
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
    def dc_gain(self) -> Any:
        """Static gain from u to y, K/W: a float for one channel, else (m, m)."""
        g = np.real(self.siso_lti.dcgain())
        return float(g[0, 0]) if self.channels == 1 else g

    @cached_property
    def discrete_zeros(self) -> np.ndarray:
        """(Transmission) zeros of the discrete channels u -> y, sorted by modulus."""
        z = self.siso_discrete_lti.zeros()
        return z[np.argsort(np.abs(z))]

    @property
    def discrete_relative_degree(self) -> int:
        """Relative degree r of the discrete channels (paper: 1)."""
        return relative_degree(self.siso_discrete_lti)

    def full_response(self, omega: np.ndarray) -> np.ndarray:
        """Response of the full MIDR model u -> y at s = j omega (K/W): (K,) or (K, m, m)."""
        g = self.full_lti[list(self.output_names), list(self.input_names)]
        out = np.asarray(g(1j * np.asarray(omega, dtype=float)), dtype=complex)
        return out.reshape(-1) if self.channels == 1 else np.moveaxis(out, -1, 0)

    def summary(self, omegas: list[float] | None = None) -> dict[str, Any]:
        """The analysis as the JSON document of ``workbench model``.

        With ``omegas`` (rad/s), the response of the full model against the
        exact solution of the PDE at those frequencies (matrices for several
        channels).
        """
        from . import exact

        disc = self.siso_discrete_lti
        out: dict[str, Any] = {
            "order": self.model.order,
            "segments": self.model.segments,
            "inputs": list(self.input_names),
            "outputs": list(self.output_names),
            "states": self.full_lti.nstates,
            "minimal_states": self.continuous_lti.nstates,
            "poles": self.poles,
            "zeros": self.zeros,
            "rhp_zeros": self.rhp_zeros,
            "cancelled": [c.pole for c in self.minimal.cancelled],
            "cancelled_pairs": [
                {"pole": c.pole, "zero": c.zero, "reason": c.reason} for c in self.minimal.cancelled
            ],
            "margin": self.minimal.margin,
            "dc_gain": self.dc_gain,
            "discrete": {
                "ts": self.sample_time,
                "states": disc.nstates,
                "zeros": self.discrete_zeros,
                "relative_degree": self.discrete_relative_degree,
            },
            "build_seconds": self.build_seconds,
            "units": {
                "poles": "1/s",
                "zeros": "1/s",
                "dc_gain": "K/W",
                "ts": "s",
                "frequency_response": "K/W at omega in rad/s",
            },
        }
        if omegas is not None:
            w = np.asarray(omegas, dtype=float)
            model = self.full_response(w).reshape(w.size, self.channels, self.channels)
            ref = np.empty_like(model)
            for a, j in enumerate(self.output_segments):
                z_out = self.rod.midpoints[j - 1]
                for b, i in enumerate(self.input_segments):
                    ref[:, a, b] = exact.transfer(self.rod, 1j * w, i, z_out)
            one = self.channels == 1
            out["frequency_response"] = [
                {
                    "omega": float(wi),
                    "model": complex(mi[0, 0]) if one else mi,
                    "exact": complex(ei[0, 0]) if one else ei,
                }
                for wi, mi, ei in zip(w, model, ref, strict=True)
            ]
        return out


def design_model(
    rod: Rod | None = None,
    order: int = defaults.ORDER,
    inputs: object = defaults.INPUT_SEGMENT,
    outputs: object = defaults.OUTPUT_SEGMENT,
    sample_time: float = defaults.SAMPLE_TIME,
) -> DesignModel:
    """Build and analyse the design model of a rod for a channel set (Section III).

    Parameters
    ----------
    rod : Rod, optional
        The rod; the paper's by default.
    order : int
        Bernstein order M (>= 1).
    inputs, outputs : int, str or sequence of int
        Segments of the control inputs and of the measured midpoints (1 to S),
        as many of each (:func:`check_channels`); the paper's ``1`` and ``2`` by
        default, :data:`ALL_SEGMENTS` for the 4x4 problem.
    sample_time : float
        T_s, s (> 0).

    Returns
    -------
    DesignModel

    Raises
    ------
    OptionError
        For a value out of range or a non-square channel set.
    """
    rod = Rod.paper() if rod is None else rod
    method = MIDR(order)
    ins, outs = check_channels(inputs, outputs, rod.segments)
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
    names_in = tuple(f"Qdot_{i}" for i in ins)
    names_out = tuple(f"theta_mid_{j}" for j in outs)
    try:
        minimal = minimal_realization(full, names_in, names_out)
    except ValueError as exc:
        raise RunFailure(f"minimal realisation of MIDR({order}): {exc}") from None
    return DesignModel(rod, model, ins, outs, sample_time, full, minimal, build_seconds)
