"""The decentralised baseline of an m-channel design: one design (38) per diagonal channel.

Each channel ``P_jj`` of the coupled plant gets its own one-channel design (the
coupling ignored); the diagonal L is then measured on the coupled plant, on the
design grid and (:class:`DenseFigures`) on a dense grid and over all
frequencies. It is a feasible point of the m-channel problem, so the m-channel
optimum is no worse.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import cast

import numpy as np

from ..core import defaults
from ..core.errors import RunFailure, check_int
from .problem import DesignProblem, sigma_max
from .solve import solve

__all__ = ["Decentralised", "DenseFigures", "decentralised"]


@dataclass(frozen=True)
class Decentralised:
    """m one-channel designs of (38), one per diagonal channel, on the coupled plant.

    Parameters
    ----------
    channel_results : tuple of workbench.design.DesignResult
        The SISO design of each diagonal channel ``P_jj`` (coupling ignored).
    l : numpy.ndarray
        The diagonal L as MIMO taps ``(len(powers), m, m)``.
    hinf_channels : tuple of float
        Each SISO design's ``max |Q (1 - P_jj L_j)|`` on its own channel.
    hinf : float
        Largest singular value of ``Q (I - P L)`` on the coupled plant, over the grid.
    spectral_radius : float
        Largest spectral radius of ``Q (I - P L)`` on the coupled plant, over the grid.
    max_abs_L : float
        Largest singular value of the diagonal L over the grid.
    dense : DenseFigures or None
        The same L measured on the coupled plant on the dense grid, with the
        supremum over all frequencies.
    """

    channel_results: tuple
    l: np.ndarray  # noqa: E741
    hinf_channels: tuple[float, ...]
    hinf: float
    spectral_radius: float
    max_abs_L: float
    dense: DenseFigures | None = None

    def as_dict(self) -> dict[str, object]:
        """Plain values."""
        return {
            "l": np.asarray(self.l).tolist(),
            "hinf_channels": list(self.hinf_channels),
            "hinf_coupled": self.hinf,
            "spectral_radius_coupled": self.spectral_radius,
            "max_abs_L": self.max_abs_L,
            "dense": None if self.dense is None else self.dense.as_dict(),
            "channels": [r.as_dict() for r in self.channel_results],
        }


@dataclass(frozen=True)
class DenseFigures:
    """An m x m L measured on the coupled plant on a dense grid and over all frequencies.

    Parameters
    ----------
    frequencies : int
        Dense grid size in ``[0, pi]``.
    hinf, spectral_radius, max_abs_L : float
        Largest singular value and largest spectral radius of ``Q (I - P L)``,
        largest singular value of L, over the dense grid.
    hinf_exact : float or None
        ``sup sigma_max(Q (I - P L))`` over all frequencies
        (:meth:`DesignProblem.hinf_exact`), None without a realisation of P_wy.
    hinf_exact_state_space : float or None
        ``AB13DD``'s value of it alone (an independent check).
    """

    frequencies: int
    hinf: float
    spectral_radius: float
    max_abs_L: float
    hinf_exact: float | None
    hinf_exact_state_space: float | None

    @classmethod
    def measure(
        cls,
        problem: DesignProblem,
        taps: np.ndarray,
        frequencies: int = defaults.CERTIFY_FREQUENCIES,
        exact: bool = True,
    ) -> DenseFigures:
        """Measure the taps on ``frequencies`` points and (``exact``) over all frequencies."""
        frequencies = check_int("frequencies", frequencies, 2)
        omega = np.linspace(0.0, np.pi, frequencies)
        E = problem.error_map(taps, omega)
        L = problem.response(taps, omega)
        norm = problem.hinf_exact(taps) if exact else None
        return cls(
            frequencies=frequencies,
            hinf=float(sigma_max(E).max()),
            spectral_radius=float(np.abs(np.linalg.eigvals(E)).max()),
            max_abs_L=float(sigma_max(L).max()),
            hinf_exact=None if norm is None else float(norm.value),
            hinf_exact_state_space=None if norm is None else norm.state_space,
        )

    def as_dict(self) -> dict[str, object]:
        """Plain values."""
        return dict(vars(self))


def decentralised(
    problem: DesignProblem,
    backend: str = defaults.DESIGN_BACKEND,
    solver: str | None = None,
    frequencies: int | None = None,
) -> Decentralised:
    """Design one filter (38) per diagonal channel and measure them on the coupled plant.

    Parameters
    ----------
    problem : DesignProblem
        The m-channel problem (its settings give each channel's; lag taps stay zero).
    backend, solver : str
        A backend of :func:`~workbench.design.solve` and its solver.
    frequencies : int, optional
        Also measure the diagonal L on the coupled plant on this dense grid and
        over all frequencies (:class:`DenseFigures`).

    Returns
    -------
    Decentralised
    """
    st = problem.settings
    siso = replace(st, lag_taps=0)
    results = []
    for j in range(problem.m):

        def pjj(omega: np.ndarray, j: int = j) -> np.ndarray:
            return np.asarray(problem.pwy(np.asarray(omega, float)))[:, j, j]

        res = solve(DesignProblem(pjj, siso, problem.sample_time), backend, solver)
        if not res.success:
            raise RunFailure(f"decentralised design of channel {j + 1}: {res.status}")
        results.append(res)
    taps = np.zeros((problem.powers.size, problem.m, problem.m))
    offset = int(np.flatnonzero(problem.powers == 1)[0])
    for j, res in enumerate(results):
        taps[offset : offset + st.taps, j, j] = res.l
    ev = problem.evaluate(taps)
    dense = None if frequencies is None else DenseFigures.measure(problem, taps, frequencies)
    return Decentralised(
        tuple(results),
        taps,
        tuple(float(cast(float, r.hinf)) for r in results),  # successful: hinf set
        ev.hinf,
        ev.spectral_radius,
        ev.max_abs_L,
        dense,
    )
