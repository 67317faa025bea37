"""The inner loop of Fig. 2 for m channels: LQR, state and disturbance observer, feedforward.

The design model is ``x+ = A x + B (u + delta)``, ``y = C x`` with m inputs
and m outputs (:class:`~workbench.mimo.model.MimoModel`) and one lumped input
disturbance per channel, each a constant (17): ``delta+ = delta``. So the
augmented model (18)-(19) is::

    A_a = [[A, B], [0, I_m]],   B_a = [B; 0],   C_a = [C, 0].

The control law (16) is ``u = N w - K_s xhat - deltahat`` with the LQR gain
K_s of the cost (32) with ``Q_s = qs_output C^T C`` and ``R_s = rs I_m``, the
observer (20) has the gain K_L of the dual Riccati problem with
``Q_o = diag(qo_state I_n, qo_disturbance I_m)`` and ``R_o = ro I_m``, and the
m x m feedforward ``N = (C (I - A + B K_s)^-1 B)^-1`` gives the loop from w to
y unit DC gain on every channel (``P_wy(1) = I``). By the separation principle
``P_wy(q) = C (q I - A + B K_s)^-1 B N``, an m x m frequency response.

With m = 1 every formula is that of :class:`workbench.control.innerloop.InnerLoop`
(the same weights, the same Riccati equations), and the numbers are the
paper's (tested: N = 4.8575 W/K).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import control as ct
import numpy as np

from ..control.innerloop import InnerLoopSettings
from ..core.errors import OptionError
from .model import MimoModel, mimo_model

__all__ = ["MimoInnerLoop", "InnerLoopSettings"]


@dataclass(frozen=True)
class MimoInnerLoop:
    """The designed m-channel inner loop.

    Attributes
    ----------
    model : MimoModel
        The design model.
    settings : InnerLoopSettings
        The weights (scalars: each multiplies an identity).
    A, B, C, E : numpy.ndarray
        Discrete design model: A (n, n), B (n, m) K/W, C (m, n), E (n, 1) ambient.
    Ks : numpy.ndarray
        State feedback gain, (m, n), W/K.
    KL : numpy.ndarray
        Observer gain, (n + m, m).
    N : numpy.ndarray
        Static feedforward, (m, m), W/K: ``P_wy(1) = I``.
    """

    model: MimoModel
    settings: InnerLoopSettings
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    E: np.ndarray
    Ks: np.ndarray
    KL: np.ndarray
    N: np.ndarray

    @classmethod
    def design(cls, model: MimoModel, settings: InnerLoopSettings | None = None) -> MimoInnerLoop:
        """Design K_s, K_L and N for ``model`` (the Riccati equations (33)-(37))."""
        settings = settings or InnerLoopSettings()
        A, B, C, E = model.matrices
        n, m = B.shape
        Ks, _, _ = ct.dlqr(A, B, settings.qs_output * (C.T @ C), settings.rs * np.eye(m))
        Aa, _, Ca = cls._augment(A, B, C)
        Qo = np.diag(np.r_[np.full(n, settings.qo_state), np.full(m, settings.qo_disturbance)])
        KLt, _, _ = ct.dlqr(Aa.T, Ca.T, Qo, settings.ro * np.eye(m))
        Ks = np.asarray(Ks)
        dc = C @ np.linalg.solve(np.eye(n) - A + B @ Ks, B)
        if not np.all(np.isfinite(dc)) or np.linalg.cond(dc) > 1e12:
            raise OptionError("inner loop", "a loop with an invertible DC gain", dc.tolist())
        loop = cls(model, settings, A, B, C, E, Ks, np.asarray(KLt).T, np.linalg.inv(dc))
        rho = loop.spectral_radius
        if not rho < 1:
            raise OptionError("inner loop weights", "weights that give rho(A_cl) < 1 (28)", rho)
        return loop

    @classmethod
    def paper_mimo(cls, order: int | None = None) -> MimoInnerLoop:
        """The 4x4 loop of the paper's rod with the paper's weights (all heaters, all midpoints)."""
        return cls.design(mimo_model() if order is None else mimo_model(order=order))

    @staticmethod
    def _augment(A: np.ndarray, B: np.ndarray, C: np.ndarray):
        n, m = B.shape
        Aa = np.block([[A, B], [np.zeros((m, n)), np.eye(m)]])
        Ba = np.vstack([B, np.zeros((m, m))])
        Ca = np.hstack([C, np.zeros((m, m))])
        return Aa, Ba, Ca

    # -- sizes and the augmented model ---------------------------------------------------
    @property
    def n(self) -> int:
        """Order of the design model."""
        return self.A.shape[0]

    @property
    def m(self) -> int:
        """Number of channels."""
        return self.B.shape[1]

    @property
    def sample_time(self) -> float:
        """T_s, s."""
        return self.model.sample_time

    @cached_property
    def Aa(self) -> np.ndarray:
        """A_a of (19), (n + m, n + m)."""
        return self._augment(self.A, self.B, self.C)[0]

    @cached_property
    def Ba(self) -> np.ndarray:
        """B_a of (19), (n + m, m)."""
        return self._augment(self.A, self.B, self.C)[1]

    @cached_property
    def Ca(self) -> np.ndarray:
        """C_a of (19), (m, n + m)."""
        return self._augment(self.A, self.B, self.C)[2]

    @cached_property
    def gain(self) -> np.ndarray:
        """``[K_s, I_m]``: the control law is ``u = N w - gain @ zhat``."""
        return np.hstack([self.Ks, np.eye(self.m)])

    # -- one sample ---------------------------------------------------------------
    def control(self, zhat: np.ndarray, w: np.ndarray) -> np.ndarray:
        """The control law (16): ``u = N w - K_s xhat - deltahat`` (W), shape (m,)."""
        return self.N @ w - self.gain @ zhat

    def observe(self, zhat: np.ndarray, u: np.ndarray, y: np.ndarray) -> np.ndarray:
        """The observer update (20) with the applied u (W) and the measured y (K)."""
        return self.Aa @ zhat + self.Ba @ u + self.KL @ (y - self.Ca @ zhat)

    # -- closed loop and P_wy ------------------------------------------------------
    @cached_property
    def closed_loop(self) -> ct.StateSpace:
        """The closed loop (21)-(22): inputs w (m), theta_a; outputs y (m) and u (m)."""
        A, B, C, E, Ks, N = self.A, self.B, self.C, self.E, self.Ks, self.N
        n, m = self.n, self.m
        KL1, KL2 = self.KL[:n], self.KL[n:]
        Z = np.zeros
        Acl = np.block(
            [
                [A, -B @ Ks, -B],
                [KL1 @ C, A - B @ Ks - KL1 @ C, Z((n, m))],
                [KL2 @ C, -KL2 @ C, np.eye(m)],
            ]
        )
        Bcl = np.block([[B @ N, E], [B @ N, Z((n, 1))], [Z((m, m)), Z((m, 1))]])
        Ccl = np.block([[C, Z((m, n)), Z((m, m))], [Z((m, n)), -Ks, -np.eye(m)]])
        Dcl = np.block([[Z((m, m)), Z((m, 1))], [N, Z((m, 1))]])
        ch = range(1, m + 1)
        return ct.ss(
            Acl,
            Bcl,
            Ccl,
            Dcl,
            self.sample_time,
            inputs=[f"w_{j}" for j in ch] + ["theta_a"],
            outputs=[f"y_{j}" for j in ch] + [f"u_{j}" for j in ch],
            name="mimo_inner_loop",
        )

    @property
    def spectral_radius(self) -> float:
        """rho(A_cl); condition (28) holds when it is below 1."""
        return float(np.max(np.abs(np.linalg.eigvals(self.closed_loop.A))))

    @cached_property
    def _modes(self) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        lam, V = np.linalg.eig(self.A - self.B @ self.Ks)
        if np.linalg.cond(V) > 1e8:
            return None
        return lam, self.C @ V, np.linalg.solve(V, self.B @ self.N)

    def Pwy(self, omega: np.ndarray | float) -> np.ndarray:
        """P_wy at ``q = exp(j omega T_s)``, omega in rad/s: shape (K, m, m), complex.

        A sum over the n plant modes of the closed loop (separation principle),
        so a dense grid of 1e5 frequencies costs milliseconds.
        """
        omega = np.atleast_1d(np.asarray(omega, dtype=float)).reshape(-1)
        q = np.exp(1j * omega * self.sample_time)
        modes = self._modes
        if modes is None:  # nearly defective: the resolvent directly
            M = self.A - self.B @ self.Ks
            eye = np.eye(self.n)
            BN = self.B @ self.N
            return np.stack([self.C @ np.linalg.solve(z * eye - M, BN) for z in q])
        lam, CV, WB = modes
        return np.einsum("ik,wk,kj->wij", CV, 1.0 / (q[:, None] - lam[None, :]), WB)

    def Pwy_normalised(self, omega: np.ndarray) -> np.ndarray:
        """P_wy at normalised frequencies ``omega`` in rad/sample, shape (K, m, m)."""
        return self.Pwy(np.asarray(omega, float) / self.sample_time)

    def summary(self) -> dict[str, object]:
        """The numbers ``workbench mimo loop`` prints."""
        return {
            "channels": self.m,
            "N": self.N,
            "Ks": self.Ks,
            "KL": self.KL,
            "spectral_radius": self.spectral_radius,
            "closed_loop_states": self.closed_loop.nstates,
            "pwy_dc": np.real(self.Pwy(np.array([0.0]))[0]),
        }
