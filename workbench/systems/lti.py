"""A named state-space model in numpy alone, for the paths that must start fast.

python-control imports scipy.signal and matplotlib (about 1.3 s in a fresh
process), which ``workbench model`` does not need. :class:`Realization` holds
``(A, B, C, D)`` with signal names and computes what the model path asks of a
linear system (poles, transmission zeros, DC gain, frequency response,
zero-order-hold sampling) with the same algorithms python-control uses:
Slycot's AB08ND for the zeros where Slycot is installed (else the QZ pencil of
the Rosenbrock matrix), and the matrix exponential of ``[[A, B], [0, 0]] T_s``
for the ZOH. :meth:`Realization.to_control` gives the python-control model,
importing python-control only then.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import scipy.linalg

if TYPE_CHECKING:  # pragma: no cover
    import control

__all__ = ["Realization", "transmission_zeros"]


def _index(labels: tuple[str, ...], key: Any, what: str) -> list[int]:
    keys = key if isinstance(key, (list, tuple)) else [key]
    out = []
    for k in keys:
        if isinstance(k, str):
            if k not in labels:
                raise ValueError(f"no {what} named {k!r}; {what}s: {', '.join(labels)}")
            out.append(labels.index(k))
        else:
            out.append(int(k))
    return out


def transmission_zeros(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray) -> np.ndarray:
    """Finite transmission zeros of ``(A, B, C, D)``, as ``control.zeros`` computes them.

    Slycot's AB08ND reduces the system pencil to one whose finite generalized
    eigenvalues are the zeros; without Slycot the QZ algorithm runs on the full
    Rosenbrock pencil ``[[A, B], [C, D]] - s [[I, 0], [0, 0]]`` (square systems only).
    """
    n = A.shape[0]
    if n == 0:
        return np.array([], dtype=complex)
    try:
        from slycot import ab08nd
    except ImportError:  # pragma: no cover - Slycot is a dependency of the project
        if C.shape[0] != B.shape[1]:
            raise NotImplementedError("zeros of a non-square system need Slycot") from None
        L = np.block([[A, B], [C, D]])
        M = np.zeros_like(L)
        M[:n, :n] = np.eye(n)
        z = scipy.linalg.eigvals(L, M, overwrite_a=True)
        return np.array([x for x in z if not np.isinf(x)], dtype=complex)
    out = ab08nd(n, B.shape[1], C.shape[0], A, B, C, D)
    nu = out[0]
    if nu == 0:
        return np.array([], dtype=complex)
    return scipy.linalg.eigvals(out[8][0:nu, 0:nu], out[9][0:nu, 0:nu]).astype(complex)


@dataclass(frozen=True, eq=False)
class Realization:
    """``x' = A x + B u, y = C x + D u`` (continuous, ``dt = 0``) or its sampled form.

    Attributes
    ----------
    A, B, C, D : numpy.ndarray
        The matrices (float).
    input_labels, output_labels, state_labels : tuple of str
        Signal names (the attribute names python-control uses).
    name : str
        Name of the system.
    dt : float
        0 for continuous time, else the sample time T_s, s.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    input_labels: tuple[str, ...]
    output_labels: tuple[str, ...]
    state_labels: tuple[str, ...]
    name: str = "sys"
    dt: float = 0.0

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        for key in ("A", "B", "C", "D"):
            set_(self, key, np.atleast_2d(np.asarray(getattr(self, key), dtype=float)))
        for key in ("input_labels", "output_labels", "state_labels"):
            set_(self, key, tuple(str(v) for v in getattr(self, key)))
        n, m, p = self.A.shape[0], self.B.shape[1], self.C.shape[0]
        if self.A.shape != (n, n) or self.B.shape != (n, m) or self.C.shape != (p, n):
            raise ValueError("Realization: A, B, C have inconsistent shapes")
        if self.D.shape != (p, m):
            raise ValueError("Realization: D must be (outputs, inputs)")
        if (len(self.input_labels), len(self.output_labels), len(self.state_labels)) != (m, p, n):
            raise ValueError("Realization: one label per input, output and state")

    @classmethod
    def of(cls, sys: Any) -> Realization:
        """A :class:`Realization` of any object with A, B, C, D and labels (python-control's)."""
        if isinstance(sys, Realization):
            return sys
        return cls(
            np.asarray(sys.A),
            np.asarray(sys.B),
            np.asarray(sys.C),
            np.asarray(sys.D),
            tuple(sys.input_labels),
            tuple(sys.output_labels),
            tuple(sys.state_labels),
            str(getattr(sys, "name", "sys")),
            float(sys.dt or 0.0) if getattr(sys, "dt", 0) is not True else 1.0,
        )

    @property
    def nstates(self) -> int:
        """Number of states."""
        return self.A.shape[0]

    @property
    def ninputs(self) -> int:
        """Number of inputs."""
        return self.B.shape[1]

    @property
    def noutputs(self) -> int:
        """Number of outputs."""
        return self.C.shape[0]

    def __getitem__(self, key: tuple[Any, Any]) -> Realization:
        """The subsystem ``[outputs, inputs]`` (names, indices or lists of them)."""
        outs = _index(self.output_labels, key[0], "output")
        ins = _index(self.input_labels, key[1], "input")
        return Realization(
            self.A,
            self.B[:, ins],
            self.C[outs, :],
            self.D[np.ix_(outs, ins)],
            tuple(self.input_labels[i] for i in ins),
            tuple(self.output_labels[i] for i in outs),
            self.state_labels,
            self.name,
            self.dt,
        )

    def __call__(self, s: complex | np.ndarray) -> np.ndarray:
        """Frequency response at the complex points ``s`` (``z`` in discrete time).

        Returns an array ``(outputs, inputs, len(s))``, squeezed for a SISO system.
        """
        pts = np.atleast_1d(np.asarray(s, dtype=complex))
        n = self.nstates
        out = np.empty((self.noutputs, self.ninputs, pts.size), dtype=complex)
        eye = np.eye(n)
        for k, sk in enumerate(pts):
            out[:, :, k] = self.C @ np.linalg.solve(sk * eye - self.A, self.B) + self.D
        if self.noutputs == 1 and self.ninputs == 1:
            return out[0, 0] if np.ndim(s) else out[0, 0, 0]
        return out

    def poles(self) -> np.ndarray:
        """Eigenvalues of A."""
        return np.linalg.eigvals(self.A).astype(complex)

    def zeros(self) -> np.ndarray:
        """Finite transmission zeros (:func:`transmission_zeros`)."""
        return transmission_zeros(self.A, self.B, self.C, self.D)

    def dcgain(self) -> np.ndarray:
        """Static gain ``D - C A^-1 B`` (continuous) or ``D + C (I - A)^-1 B`` (discrete)."""
        if self.dt:
            return self.D + self.C @ np.linalg.solve(np.eye(self.nstates) - self.A, self.B)
        return self.D - self.C @ np.linalg.solve(self.A, self.B)

    def sample(self, ts: float, name: str | None = None) -> Realization:
        """Zero-order-hold sampling with period ``ts`` (s), as ``control.c2d(sys, ts, 'zoh')``."""
        if self.dt:
            raise ValueError("Realization.sample: the system is already discrete")
        n, m = self.nstates, self.ninputs
        em = np.zeros((n + m, n + m))
        em[:n, :n], em[:n, n:] = self.A, self.B
        ms = scipy.linalg.expm(ts * em)[:n, :]
        return Realization(
            ms[:, :n],
            ms[:, n:],
            self.C,
            self.D,
            self.input_labels,
            self.output_labels,
            self.state_labels,
            name if name is not None else f"{self.name}$sampled",
            float(ts),
        )

    def to_control(self) -> control.StateSpace:
        """The same model as a ``control.StateSpace`` (imports python-control)."""
        import control as ct

        return ct.ss(
            self.A,
            self.B,
            self.C,
            self.D,
            *((self.dt,) if self.dt else ()),
            inputs=list(self.input_labels),
            outputs=list(self.output_labels),
            states=list(self.state_labels),
            name=self.name,
        )
