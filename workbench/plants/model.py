"""Internal linear plants: any discrete linear model behind the :class:`Plant` protocol.

One class, :class:`LinearPlant`, serves the design model, the full MIDR(M)
model and the finite-volume reference of the PDE: each is a discrete
state-space model ``x(p+1) = A x(p) + B in(p)``, ``out(p) = C x(p)`` with the
standard inputs (heat flows, W, then ambient temperature, K) and midpoint
temperatures as outputs (K). Continuous models are discretised exactly for a
zero-order hold (:func:`zoh`), by the matrix exponential of the block matrix
``[[A, B], [0, 0]] T_s``.

A plant whose state matrix is diagonal (modal coordinates, as the PDE
reference uses) stores only the diagonal, so that a step costs O(n).

Besides the per-sample verbs of the protocol a :class:`LinearPlant` offers
:meth:`LinearPlant.discrete_model`, the numbers behind it. A trial runner that
knows how to simulate a linear plant in closed loop in one compiled pass (see
:mod:`workbench.runner.trials`) uses it; every other caller, and every other plant,
goes through ``reset``/``step``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg

from ..core.errors import check_positive
from ..core.protocols import DiscreteModel, LinearModelSource, PlantInfo, Signal

__all__ = ["DiscreteModel", "LinearPlant", "LinearModelSource", "zoh"]


def zoh(a: np.ndarray, b: np.ndarray, sample_time: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold discretisation of ``dx/dt = a x + b u``.

    Parameters
    ----------
    a : ndarray, shape (n, n)
        Continuous state matrix, 1/s.
    b : ndarray, shape (n, m)
        Continuous input matrix (state unit per input unit and second).
    sample_time : float
        T_s, s.

    Returns
    -------
    ad, bd : ndarray
        ``expm(a T_s)`` and ``int_0^T_s expm(a t) dt b``, from one matrix
        exponential of ``[[a, b], [0, 0]] T_s``.
    """
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    n, m = b.shape
    block = np.zeros((n + m, n + m))
    block[:n, :n] = a * sample_time
    block[:n, n:] = b * sample_time
    e = scipy.linalg.expm(block)
    return e[:n, :n], e[:n, n:]


@dataclass
class LinearPlant:
    """A discrete linear plant behind the :class:`~workbench.core.protocols.Plant` protocol.

    Parameters
    ----------
    a : array_like, shape (n, n) or (n,)
        Discrete state matrix, or its diagonal (modal coordinates).
    b : array_like, shape (n, m)
        Discrete input matrix, state unit per input unit.
    c : array_like, shape (q, n)
        Output matrix, K per state unit.
    sample_time : float
        T_s, s.
    name : str
        Label for run folders and reports.
    inputs, outputs : sequence of Signal
        The m inputs and q outputs, in order.
    details : dict, optional
        Extra facts recorded in :meth:`describe` (order, cells, ...).
    x0 : array_like, optional
        Initial state of every trial (default: zero, the initial ambient temperature).
    """

    a: np.ndarray
    b: np.ndarray
    c: np.ndarray
    sample_time: float
    name: str
    inputs: Sequence[Signal]
    outputs: Sequence[Signal]
    details: dict[str, object] = field(default_factory=dict)
    x0: np.ndarray | None = None
    _x: np.ndarray = field(init=False, repr=False)
    _u: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        self.a = np.array(self.a, dtype=float)
        self.b = np.atleast_2d(np.array(self.b, dtype=float))
        self.c = np.atleast_2d(np.array(self.c, dtype=float))
        self.sample_time = check_positive("sample_time", self.sample_time, "s")
        n = self.a.shape[0]
        if self.a.ndim not in (1, 2) or (self.a.ndim == 2 and self.a.shape != (n, n)):
            raise ValueError(f"a must be (n, n) or (n,), got shape {self.a.shape}")
        if self.b.shape[0] != n or self.c.shape[1] != n:
            raise ValueError(
                f"shapes do not match: a {self.a.shape}, b {self.b.shape}, c {self.c.shape}"
            )
        self.inputs = tuple(self.inputs)
        self.outputs = tuple(self.outputs)
        if len(self.inputs) != self.b.shape[1] or len(self.outputs) != self.c.shape[0]:
            raise ValueError(
                f"{len(self.inputs)} inputs and {len(self.outputs)} outputs named for "
                f"b {self.b.shape} and c {self.c.shape}"
            )
        self.x0 = np.zeros(n) if self.x0 is None else np.array(self.x0, dtype=float)
        self._x = self.x0.copy()
        self._u = np.zeros(self.b.shape[1])

    @classmethod
    def from_continuous(
        cls,
        a: np.ndarray,
        b: np.ndarray,
        c: np.ndarray,
        sample_time: float,
        **kwargs: object,
    ) -> LinearPlant:
        """The exact zero-order-hold discretisation (:func:`zoh`) of a continuous model.

        Parameters
        ----------
        a, b, c : array_like
            Continuous model ``dx/dt = a x + b in``, ``out = c x``.
        sample_time : float
            T_s, s.
        **kwargs
            ``name``, ``inputs``, ``outputs``, ``details``, ``x0`` of :class:`LinearPlant`.
        """
        ts = check_positive("sample_time", sample_time, "s")
        ad, bd = zoh(a, b, ts)
        return cls(ad, bd, c, ts, **kwargs)  # type: ignore[arg-type]

    # -- the Plant protocol ---------------------------------------------------
    def describe(self) -> PlantInfo:
        """Name, sample time (s), signals and details (number of states)."""
        details = {"states": int(self.a.shape[0]), "kind": "linear", **self.details}
        return PlantInfo(
            self.name, self.sample_time, tuple(self.inputs), tuple(self.outputs), details
        )

    def reset(self) -> np.ndarray:
        """Back to the initial state; return the outputs there (K)."""
        self._x = self.x0.copy()  # type: ignore[union-attr]  # set in __post_init__
        return self.c @ self._x

    def step(self, inputs: np.ndarray) -> np.ndarray:
        """Hold ``inputs`` (W, K) over one sample; return the outputs at its end (K)."""
        u = np.asarray(inputs, dtype=float)
        if u.shape != (self.b.shape[1],):
            raise ValueError(f"{self.name}: expected {self.b.shape[1]} inputs, got shape {u.shape}")
        ax = self.a * self._x if self.a.ndim == 1 else self.a @ self._x
        self._x = ax + self.b @ u
        self._u = u.copy()
        return self.c @ self._x

    @property
    def last_inputs(self) -> np.ndarray:
        """The inputs the plant holds now (W, K): those of the last step, or zero after stop."""
        return self._u.copy()

    def stop(self, success: bool = True) -> None:
        """Every heater (actuator input) to zero; nothing else to release. Idempotent.

        Parameters
        ----------
        success : bool
            Whether the run ended normally (the plant protocol's argument; an
            internal model is switched off the same way either way).
        """
        for i, signal in enumerate(self.inputs):
            if signal.kind == "actuator":
                self._u[i] = 0.0

    # -- extras -------------------------------------------------------------------
    def discrete_model(self) -> DiscreteModel:
        """The matrices and the initial state, for a whole-trial simulation."""
        x0 = self.x0.copy()  # type: ignore[union-attr]  # set in __post_init__
        return DiscreteModel(self.a.copy(), self.b.copy(), self.c.copy(), x0)

    def simulate(self, inputs: np.ndarray) -> np.ndarray:
        """Open-loop response from the initial state to a whole input sequence.

        Parameters
        ----------
        inputs : ndarray, shape (T, m)
            Inputs of samples 0 .. T-1 (W, K).

        Returns
        -------
        ndarray, shape (T + 1, q)
            Outputs at samples 0 .. T (K).
        """
        u = np.asarray(inputs, dtype=float)
        x = self.x0.copy()  # type: ignore[union-attr]  # set in __post_init__
        xs = np.empty((u.shape[0] + 1, x.size))
        xs[0] = x
        bu = u @ self.b.T
        diag = self.a.ndim == 1
        for p in range(u.shape[0]):
            x = (self.a * x if diag else self.a @ x) + bu[p]
            xs[p + 1] = x
        return xs @ self.c.T
