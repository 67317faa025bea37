"""A fine reference simulation of the rod's PDE that does not use MIDR.

Method of lines with a cell-centred finite-volume discretisation: the rod is
cut into ``S * cells_per_segment`` equal cells of width ``dz`` (m); cell ``i``
obeys the energy balance::

    kappa1 dtheta_i/dt = lambda (theta_{i-1} - 2 theta_i + theta_{i+1}) / dz^2
                         - kappa2 theta_i + Qdot_seg(i) / (b h l_seg) + kappa2 theta_a,

with no flux through the insulated ends (a boundary cell has one neighbour).
The state matrix is symmetric (equal cells, uniform material), so its
eigen-decomposition ``A = V diag(lambda) V^T`` is orthogonal and the exact
zero-order-hold model is diagonal in modal coordinates ``xi = V^T theta``::

    xi(p+1) = exp(lambda T_s) xi(p) + (exp(lambda T_s) - 1) / lambda V^T B in(p).

An odd number of cells per segment puts a cell centre on each segment
midpoint, where the sensors are. The scheme is second order in ``dz``; with
the default 75 cells per segment the frequency response at the sensors agrees
with :func:`workbench.model.exact.transfer` to a few parts in 10^5.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg

from ..core import defaults
from ..core.errors import OptionError, check_int, check_positive
from ..core.protocols import heat_flow_inputs, midpoint_outputs
from ..model.rod import Rod
from .model import LinearPlant

__all__ = ["FiniteVolume"]


@dataclass(frozen=True)
class FiniteVolume:
    """The finite-volume method of lines for the rod (the method; the rod is the problem).

    Parameters
    ----------
    cells_per_segment : int
        Cells under each Peltier element; odd, so a cell centre sits on the sensor.
    """

    cells_per_segment: int = defaults.PDE_CELLS_PER_SEGMENT

    def __post_init__(self) -> None:
        n = check_int("cells_per_segment", self.cells_per_segment, 1)
        if n % 2 == 0:
            raise OptionError("cells_per_segment", "an odd integer >= 1", n)
        object.__setattr__(self, "cells_per_segment", n)

    def matrices(self, rod: Rod) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Continuous A (1/s), B = [B_Qdot (K/(W s)) | E_theta_a (1/s)] and C of the cells.

        Returns
        -------
        a : ndarray, shape (n, n)
            Symmetric tridiagonal state matrix, n = S * cells_per_segment.
        b : ndarray, shape (n, S + 1)
            Heat flows of the S Peltier elements, then the ambient temperature.
        c : ndarray, shape (S, n)
            Picks the cell centred on each segment midpoint.
        """
        per, segs = self.cells_per_segment, rod.segments
        n = per * segs
        dz = rod.length / n
        diff = rod.conductivity / (rod.kappa1 * dz**2)
        off = np.full(n - 1, diff)
        main = np.full(n, -2.0 * diff)
        main[[0, -1]] = -diff  # insulated ends
        main -= rod.kappa2 / rod.kappa1
        a = np.diag(main) + np.diag(off, 1) + np.diag(off, -1)
        b = np.zeros((n, segs + 1))
        for j in range(segs):
            b[j * per : (j + 1) * per, j] = 1.0 / (
                rod.kappa1 * rod.width * rod.height * rod.segment_length
            )
        b[:, segs] = rod.kappa2 / rod.kappa1
        c = np.zeros((segs, n))
        for j in range(segs):
            c[j, j * per + per // 2] = 1.0
        return a, b, c

    def frequency_response(self, rod: Rod, omega: np.ndarray) -> np.ndarray:
        """Continuous frequency response ``C (j omega I - A)^-1 B``, shape (len(omega), S, S + 1).

        Parameters
        ----------
        rod : Rod
            The rod.
        omega : array_like
            Angular frequencies, rad/s (0 gives the static gains).
        """
        a, b, c = self.matrices(rod)
        lam, v = _eigh(a)
        cv, vb = c @ v, v.T @ b
        s = 1j * np.asarray(omega, dtype=float)
        return np.einsum("ik,wk,kj->wij", cv, 1.0 / (s[:, None] - lam[None, :]), vb)

    def plant(self, rod: Rod, sample_time: float = defaults.SAMPLE_TIME) -> LinearPlant:
        """The exact zero-order-hold plant in modal coordinates (diagonal state matrix).

        Parameters
        ----------
        rod : Rod
            The rod.
        sample_time : float
            T_s, s.
        """
        ts = check_positive("sample_time", sample_time, "s")
        a, b, c = self.matrices(rod)
        lam, v = _eigh(a)
        mu = np.exp(lam * ts)
        gain = np.expm1(lam * ts) / lam  # lam < 0: every mode loses heat to the ambient
        return LinearPlant(
            mu,
            gain[:, None] * (v.T @ b),
            c @ v,
            ts,
            name="pde",
            inputs=heat_flow_inputs(rod.segments),
            outputs=midpoint_outputs(rod.segments),
            details={
                "method": "finite-volume method of lines, exact ZOH in modal coordinates",
                "cells": int(a.shape[0]),
                "cells_per_segment": self.cells_per_segment,
            },
        )


def _eigh(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Eigen-decomposition of the symmetric tridiagonal ``a``."""
    return scipy.linalg.eigh_tridiagonal(np.diag(a).copy(), np.diag(a, 1).copy())
