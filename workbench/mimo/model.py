"""The square MIMO model of the rod: chosen heat flows in, chosen midpoints out.

The MIDR(M) model (13) has every Peltier heat flow and the ambient temperature
as inputs and every segment midpoint as output. :func:`mimo_model` keeps the
heat flows of ``input_segments`` as the control inputs, the midpoints of
``output_segments`` as the measured outputs (the same number: a square
system), carries the ambient temperature as a disturbance input, cancels the
modes that no chosen input excites or no chosen output sees
(:func:`minimal_realization_mimo`, the Popov-Belevitch-Hautus test of
:mod:`workbench.systems.minreal` with the input and output *sets*), and discretises the
result for a zero-order hold.

With one input and one output this is the SISO design model of
:mod:`workbench.model.analysis` exactly: the same modes cancelled, the same real
modal coordinates and scaling (tested), so the inner loop designed on it
reproduces the paper's numbers.
"""

from __future__ import annotations

import time
from collections.abc import Iterable
from dataclasses import dataclass
from functools import cached_property
from typing import Any, cast

import control as ct
import numpy as np
import scipy.linalg

from ..core import defaults
from ..core.errors import OptionError, RunFailure, check_range
from ..model.analysis import MAX_SAMPLE_TIME
from ..model.midr import MIDR, MidrModel
from ..model.rod import Rod
from ..systems.minreal import Cancellation, modal_reduction

__all__ = [
    "MimoMinimal",
    "MimoModel",
    "minimal_realization_mimo",
    "transmission_zeros",
    "mimo_model",
    "ALL_SEGMENTS",
]

#: The default channels: every Peltier element and every midpoint of the paper's rod.
ALL_SEGMENTS = (1, 2, 3, 4)


def transmission_zeros(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Finite invariant (transmission) zeros of a square ``(a, b, c, 0)``, sorted by real part.

    The finite generalised eigenvalues of the Rosenbrock pencil
    ``[[a, b], [c, 0]] - s [[I, 0], [0, 0]]`` (1/s for a continuous model).
    """
    a, b, c = (np.atleast_2d(np.asarray(x, float)) for x in (a, b, c))
    n, m = b.shape
    if c.shape[0] != m:
        raise ValueError("transmission_zeros: the system must be square")
    pencil = np.block([[a, b], [c, np.zeros((m, m))]])
    mass = np.zeros_like(pencil)
    mass[:n, :n] = np.eye(n)
    alpha, beta = scipy.linalg.eig(pencil, mass, right=False, homogeneous_eigvals=True)
    scale = np.abs(pencil).max()
    finite = np.abs(beta) > 1e-9 * np.abs(alpha) / max(scale, 1.0) * 1e3
    finite &= np.abs(beta) > 1e-12
    z = alpha[finite] / beta[finite]
    z = z[np.abs(z) < 1e8 * max(scale, 1.0)]
    return np.sort_complex(z)


@dataclass(frozen=True)
class MimoMinimal:
    """A minimal realisation of a MIMO channel set, in real modal coordinates.

    Attributes
    ----------
    system : control.StateSpace
        The minimal model: the carried inputs (the control inputs first, then
        ``theta_a`` if it is exact) and the chosen outputs.
    cancelled : tuple of Cancellation
        The modes removed (``zero`` is the nearest transmission zero of the full model).
    margin : float
        Smallest measure among kept modes over the largest among cancelled ones.
    inexact_inputs : tuple of str
        Carried inputs that excite a cancelled mode the outputs observe (dropped).
    """

    system: ct.StateSpace
    cancelled: tuple[Cancellation, ...]
    margin: float
    inexact_inputs: tuple[str, ...] = ()


def minimal_realization_mimo(
    sys: ct.StateSpace,
    inputs: tuple[str, ...],
    outputs: tuple[str, ...],
    carried: tuple[str, ...] = ("theta_a",),
    tol: float = defaults.CANCEL_TOL,
) -> MimoMinimal:
    """Cancel the stable modes that the chosen inputs do not excite or the outputs do not see.

    The generalisation of :func:`workbench.systems.minreal.minimal_realization` to sets
    of inputs and outputs: a mode is kept if its left eigenvector is not
    orthogonal to the input columns *and* its right eigenvector is not
    orthogonal to the output rows (relative norms), and each kept mode is
    scaled so that its input row and output column have equal norm. With one
    input and one output it is that function step for step.

    Parameters
    ----------
    sys : control.StateSpace
        Continuous model with named signals, diagonalizable A.
    inputs, outputs : tuple of str
        The control inputs and measured outputs (as many of each).
    carried : tuple of str
        Further inputs carried along where the minimal model reproduces them exactly.
    tol : float
        Relative PBH measure below which a mode is cancelled, in (0, 1).

    Returns
    -------
    MimoMinimal
    """
    tol = check_range("tol", tol, 0.0, 1.0, low_open=True, high_open=True)
    A, B, C = np.asarray(sys.A), np.asarray(sys.B), np.asarray(sys.C)
    iu = [sys.input_labels.index(n) for n in inputs]
    iy = [sys.output_labels.index(n) for n in outputs]
    b, c = B[:, iu], C[iy, :]
    red = modal_reduction(
        A,
        B,
        b,
        c,
        tol,
        lambda: transmission_zeros(A, b, c) if len(iu) == len(iy) else np.array([]),
        "minimal_realization_mimo",
    )
    # a carried input is exact unless it excites a cancelled mode that the outputs observe
    inexact = [
        n for n in carried if n in sys.input_labels and sys.input_labels.index(n) in red.inexact
    ]
    names = list(inputs) + [n for n in carried if n in sys.input_labels and n not in inexact]
    cols = [sys.input_labels.index(n) for n in names]
    system = ct.ss(
        red.A,
        red.W @ B[:, cols],
        c @ red.V,
        np.zeros((len(iy), len(cols))),
        inputs=names,
        outputs=list(outputs),
        states=[f"mode_{k}" for k in range(1, red.A.shape[0] + 1)],
        name=f"{sys.name}_min",
    )
    return MimoMinimal(system, red.cancelled, red.margin, tuple(inexact))


@dataclass(frozen=True)
class MimoModel:
    """The MIMO design model of a rod at every stage: full, minimal, discrete.

    Attributes
    ----------
    rod : Rod
        The rod.
    model : MidrModel
        The symbolic MIDR(M) model.
    input_segments, output_segments : tuple of int
        Heated segments of the control inputs and measured midpoints (from 1),
        as many of each; channel j is ``Qdot_<input_segments[j]> ->
        theta_mid_<output_segments[j]>``.
    sample_time : float
        T_s, s.
    full : control.StateSpace
        The continuous MIDR model (13), all inputs and outputs.
    minimal : MimoMinimal
        Its minimal realisation for the chosen channels.
    build_seconds : float
        Time to build and evaluate the symbolic model, s.
    """

    rod: Rod
    model: MidrModel
    input_segments: tuple[int, ...]
    output_segments: tuple[int, ...]
    sample_time: float
    full: ct.StateSpace
    minimal: MimoMinimal
    build_seconds: float

    @property
    def channels(self) -> int:
        """Number m of channels (inputs = outputs)."""
        return len(self.input_segments)

    @property
    def input_names(self) -> tuple[str, ...]:
        """``Qdot_<i>`` of the control inputs (W)."""
        return tuple(f"Qdot_{i}" for i in self.input_segments)

    @property
    def output_names(self) -> tuple[str, ...]:
        """``theta_mid_<j>`` of the measured outputs (K)."""
        return tuple(f"theta_mid_{j}" for j in self.output_segments)

    @property
    def continuous(self) -> ct.StateSpace:
        """The minimal continuous model (control inputs, then theta_a if carried)."""
        return self.minimal.system

    @cached_property
    def discrete(self) -> ct.StateSpace:
        """ZOH discretisation of the minimal model with period T_s."""
        return ct.c2d(self.continuous, self.sample_time, method="zoh")

    @cached_property
    def matrices(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Discrete ``A``, ``B`` (n, m) of the controls, ``C`` (m, n), ``E`` (n, 1) of ambient."""
        d = self.discrete
        A, Bd, C = np.asarray(d.A), np.asarray(d.B), np.asarray(d.C)
        m = self.channels
        if "theta_a" in d.input_labels:
            E = Bd[:, [d.input_labels.index("theta_a")]]
        else:  # the minimal model could not carry the ambient channel exactly
            E = np.zeros((A.shape[0], 1))
        return A, Bd[:, :m], C, E

    @cached_property
    def zeros(self) -> np.ndarray:
        """Transmission zeros of the minimal continuous square system, 1/s."""
        s = self.continuous
        m = self.channels
        return transmission_zeros(np.asarray(s.A), np.asarray(s.B)[:, :m], np.asarray(s.C))

    @property
    def rhp_zeros(self) -> np.ndarray:
        """Transmission zeros with positive real part (non-minimum phase), 1/s."""
        z = self.zeros
        return z[z.real > 0]

    @cached_property
    def full_zeros(self) -> np.ndarray:
        """Transmission zeros of the full MIDR model's square channel set, 1/s."""
        f = self.full
        iu = [f.input_labels.index(n) for n in self.input_names]
        iy = [f.output_labels.index(n) for n in self.output_names]
        return transmission_zeros(np.asarray(f.A), np.asarray(f.B)[:, iu], np.asarray(f.C)[iy, :])

    @cached_property
    def discrete_zeros(self) -> np.ndarray:
        """Transmission zeros of the discrete square system, sorted by modulus."""
        A, B, C, _ = self.matrices
        z = transmission_zeros(A, B, C)
        return z[np.argsort(np.abs(z))]

    @property
    def dc_gain(self) -> np.ndarray:
        """Static gain matrix from the control inputs to the outputs, K/W, shape (m, m)."""
        s = self.continuous
        m = self.channels
        A, B, C = np.asarray(s.A), np.asarray(s.B)[:, :m], np.asarray(s.C)
        return -C @ np.linalg.solve(A, B)

    def summary(self) -> dict[str, Any]:
        """States, cancellations and zeros, as plain values."""
        z = self.zeros
        return {
            "order": self.model.order,
            "segments": self.rod.segments,
            "inputs": list(self.input_names),
            "outputs": list(self.output_names),
            "full_states": int(self.full.nstates),
            "minimal_states": int(self.continuous.nstates),
            "cancelled": len(self.minimal.cancelled),
            "margin": self.minimal.margin,
            "zeros": [complex(v) for v in z],
            "rhp_zeros": [complex(v) for v in self.rhp_zeros],
            "discrete_zeros": [complex(v) for v in self.discrete_zeros],
            "dc_gain": self.dc_gain,
            "build_seconds": self.build_seconds,
        }


def _segments(option: str, value: object, segments: int) -> tuple[int, ...]:
    items = cast("Iterable[Any]", value)  # not iterable: TypeError below
    try:
        seq = tuple(int(v) for v in items)
        ok = all(float(v) == int(v) for v in items)
    except (TypeError, ValueError):
        seq, ok = (), False
    if not ok or not seq or len(set(seq)) != len(seq) or not all(1 <= s <= segments for s in seq):
        raise OptionError(option, f"distinct segments from 1 to {segments}", value)
    return seq


def mimo_model(
    rod: Rod | None = None,
    order: int = defaults.ORDER,
    input_segments: tuple[int, ...] | None = None,
    output_segments: tuple[int, ...] | None = None,
    sample_time: float = defaults.SAMPLE_TIME,
) -> MimoModel:
    """Build and analyse the square MIMO design model of a rod.

    Parameters
    ----------
    rod : Rod, optional
        The rod; the paper's by default.
    order : int
        Bernstein order M (>= 1).
    input_segments, output_segments : tuple of int, optional
        Heated segments and measured midpoints, as many of each (default: all
        segments, in order).
    sample_time : float
        T_s, s (> 0).

    Returns
    -------
    MimoModel

    Raises
    ------
    OptionError
        For a value out of range or a non-square channel set.
    """
    rod = Rod.paper() if rod is None else rod
    method = MIDR(order)
    every = tuple(range(1, rod.segments + 1))
    ins = _segments("inputs", every if input_segments is None else input_segments, rod.segments)
    outs = _segments("outputs", every if output_segments is None else output_segments, rod.segments)
    if len(ins) != len(outs):
        raise OptionError("outputs", f"as many segments as the {len(ins)} inputs", outs)
    ts = check_range("ts", sample_time, 0.0, MAX_SAMPLE_TIME, low_open=True, unit="s")
    t0 = time.perf_counter()
    model = method.build(rod.segments)
    full = model.state_space(rod)
    build_seconds = time.perf_counter() - t0
    try:
        minimal = minimal_realization_mimo(
            full, tuple(f"Qdot_{i}" for i in ins), tuple(f"theta_mid_{j}" for j in outs)
        )
    except ValueError as exc:
        raise RunFailure(f"minimal realisation of MIDR({order}): {exc}") from None
    return MimoModel(rod, model, ins, outs, ts, full, minimal, build_seconds)
