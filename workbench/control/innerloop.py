"""The internal control loop of Fig. 2: LQR state feedback, state and disturbance
observer, static feedforward (Sections III and IV of the paper).

The plant is the discrete design model (14) ``x+ = A x + B (u + delta)``,
``y = C x``, with the lumped input disturbance ``delta`` modelled as a
constant (17), ``A_d = C_d = 1``, which gives the augmented model (18)-(19).
The control law (16) is ``u = N w - K_s xhat - deltahat``; the Luenberger
observer (20) runs on the measured y. Gains come from the Riccati equations
(33)-(34) and (36)-(37). The loop from the ILC input w to y is P_wy (30).

Gains are in the state coordinates of the minimal design model
(:class:`workbench.systems.minreal.MinimalRealization`, real modal form), not in the
paper's unpublished coordinates: K_s and K_L differ from the paper's numbers
by that change of coordinates, while N, P_wy and every ILC design do not
depend on it.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import control as ct
import numpy as np

from ..core import defaults
from ..core.errors import OptionError, check_positive, check_range
from ..model.analysis import DesignModel, design_model

__all__ = ["InnerLoopSettings", "InnerLoop"]


@dataclass(frozen=True)
class InnerLoopSettings:
    """Weights of the inner loop's two Riccati designs.

    Parameters
    ----------
    qs_output : float
        Q_s = qs_output * C^T C in the LQR cost (32), 1/K^2 (> 0).
    rs : float
        R_s, weight on the heat flow in (32), 1/W^2 (> 0).
    qo_state : float
        Weight of the state estimation error in Q_o = diag(qo_state I, qo_disturbance) (> 0).
    qo_disturbance : float
        Weight of the disturbance estimation error in Q_o (> 0).
    ro : float
        R_o, weight of the output estimation error in (35) (> 0).
    """

    qs_output: float = defaults.QS_OUTPUT
    rs: float = defaults.RS
    qo_state: float = defaults.QO_STATE
    qo_disturbance: float = defaults.QO_DISTURBANCE
    ro: float = defaults.RO

    def __post_init__(self) -> None:
        low, high = defaults.WEIGHT_RANGE
        for name in ("qs_output", "rs", "qo_state", "qo_disturbance", "ro"):
            value = check_positive(name, getattr(self, name))
            object.__setattr__(self, name, check_range(name, value, low, high))


# The weights as the command line spells them (OptionError.as_flag adds the first "--").
_CONTROL_WEIGHTS = "qs_output, --rs"
_OBSERVER_WEIGHTS = "qo_state, --qo-disturbance, --ro"
_ALL_WEIGHTS = "qs_output, --rs, --qo-state, --qo-disturbance, --ro"


def _dlqr(a: np.ndarray, b: np.ndarray, q: np.ndarray, r: float, weights: str) -> np.ndarray:
    """The LQR gain, or an OptionError naming the weights when the Riccati equation fails."""
    try:
        k, _, _ = ct.dlqr(a, b, q, r)
    except (ValueError, ArithmeticError, RuntimeError, Warning, np.linalg.LinAlgError) as exc:
        reason = " ".join(str(exc).split()) or type(exc).__name__
        raise OptionError(
            weights, "weights whose Riccati equation has a stabilising solution", reason
        ) from None
    k = np.asarray(k)
    if not np.all(np.isfinite(k)):
        raise OptionError(weights, "weights that give a finite gain", "non-finite gain")
    return k


@dataclass(frozen=True)
class InnerLoop:
    """The designed inner loop.

    Attributes
    ----------
    model : DesignModel
        The design model it was designed on.
    settings : InnerLoopSettings
        The weights.
    A, B, C : numpy.ndarray
        Discrete design model (14) of the channel u -> y; ``E`` is the ambient input.
    Ks : numpy.ndarray
        State feedback gain (34), shape (1, n), W/K (minimal-model coordinates).
    KL : numpy.ndarray
        Observer gain (37), shape (n + 1, 1), [K_L1; K_L2].
    N : float
        Static feedforward gain, the inverse DC gain of the closed loop from w to y
        (so that y = w at steady state), W/K.
    """

    model: DesignModel
    settings: InnerLoopSettings
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    E: np.ndarray
    Ks: np.ndarray
    KL: np.ndarray
    N: float

    # -- construction ------------------------------------------------------------
    @classmethod
    def design(cls, model: DesignModel, settings: InnerLoopSettings | None = None) -> InnerLoop:
        """Design K_s (33)-(34), K_L (36)-(37) and N for ``model``."""
        settings = settings or InnerLoopSettings()
        d = model.discrete_lti
        iu = d.input_labels.index(model.input_name)
        A = np.asarray(d.A)
        B = np.asarray(d.B)[:, [iu]]
        C = np.asarray(d.C)
        if "theta_a" in d.input_labels:
            E = np.asarray(d.B)[:, [d.input_labels.index("theta_a")]]
        else:  # the minimal model could not carry the ambient channel exactly (minreal)
            E = np.zeros((A.shape[0], 1))
        n = A.shape[0]
        Ks = _dlqr(A, B, settings.qs_output * (C.T @ C), settings.rs, _CONTROL_WEIGHTS)
        Aa, _, Ca = cls._augment(A, B, C)
        Qo = np.diag(np.r_[np.full(n, settings.qo_state), settings.qo_disturbance])
        # (36)-(37) is the LQR problem of the dual system (A_a^T, C_a^T).
        KLt = _dlqr(Aa.T, Ca.T, Qo, settings.ro, _OBSERVER_WEIGHTS)
        KL = np.asarray(KLt).T
        Ks = np.asarray(Ks)
        Acl_x = A - B @ Ks
        dc = (C @ np.linalg.solve(np.eye(n) - Acl_x, B)).item()
        if not np.isfinite(dc) or dc == 0:
            raise OptionError("inner loop", "a loop with non-zero DC gain", dc)
        loop = cls(model, settings, A, B, C, E, Ks, KL, 1.0 / dc)
        rho = loop.spectral_radius
        if not rho < 1:
            raise OptionError(_ALL_WEIGHTS, "weights that give rho(A_cl) < 1 (28)", rho)
        return loop

    @classmethod
    def paper(cls) -> InnerLoop:
        """The paper's design: M = 3, Q_s = C^T C, R_s = 0.05, Q_o = diag(I, 2), R_o = 1."""
        return cls.design(design_model())

    @staticmethod
    def _augment(A: np.ndarray, B: np.ndarray, C: np.ndarray):
        n = A.shape[0]
        Aa = np.block([[A, B], [np.zeros((1, n)), np.ones((1, 1))]])
        Ba = np.vstack([B, np.zeros((1, 1))])
        Ca = np.hstack([C, np.zeros((1, 1))])
        return Aa, Ba, Ca

    # -- the augmented model (18)-(19) -----------------------------------------------
    @property
    def n(self) -> int:
        """Order of the design model."""
        return self.A.shape[0]

    @cached_property
    def Aa(self) -> np.ndarray:
        """A_a of (19)."""
        return self._augment(self.A, self.B, self.C)[0]

    @cached_property
    def Ba(self) -> np.ndarray:
        """B_a of (19)."""
        return self._augment(self.A, self.B, self.C)[1]

    @cached_property
    def Ca(self) -> np.ndarray:
        """C_a of (19)."""
        return self._augment(self.A, self.B, self.C)[2]

    # -- the controller, one sample at a time ------------------------------------
    def control(self, zhat: np.ndarray, w: float) -> float:
        """The control law (16): ``u = N w - K_s xhat - deltahat`` (W)."""
        return float(self.N * w - self.Ks[0] @ zhat[: self.n] - zhat[self.n])

    def observe(self, zhat: np.ndarray, u: float, y: float) -> np.ndarray:
        """The observer update (20) with the applied u (W) and the measured y (K)."""
        return self.Aa @ zhat + self.Ba[:, 0] * u + self.KL[:, 0] * (y - self.Ca[0] @ zhat)

    # -- the closed loop (21)-(22) and P_wy (30) ---------------------------------
    @cached_property
    def closed_loop(self) -> ct.StateSpace:
        """The closed loop (21)-(22): inputs w, theta_a; outputs y (K) and u (W)."""
        A, B, C, E, Ks, N = self.A, self.B, self.C, self.E, self.Ks, self.N
        n = self.n
        KL1, KL2 = self.KL[:n], self.KL[n:]
        Z = np.zeros
        Acl = np.block(
            [
                [A, -B @ Ks, -B],
                [KL1 @ C, A - B @ Ks - KL1 @ C, Z((n, 1))],
                [KL2 @ C, -KL2 @ C, np.ones((1, 1))],
            ]
        )
        Bcl = np.block([[B * N, E], [B * N, Z((n, 1))], [Z((1, 1)), Z((1, 1))]])
        Ccl = np.block([[C, Z((1, n)), Z((1, 1))], [Z((1, n)), -Ks, -np.ones((1, 1))]])
        Dcl = np.array([[0.0, 0.0], [N, 0.0]])
        states = (
            [f"x_{k}" for k in range(1, n + 1)]
            + [f"xhat_{k}" for k in range(1, n + 1)]
            + ["epshat"]
        )
        return ct.ss(
            Acl,
            Bcl,
            Ccl,
            Dcl,
            self.model.sample_time,
            inputs=["w", "theta_a"],
            outputs=["y", "u"],
            states=states,
            name="inner_loop",
        )

    @property
    def spectral_radius(self) -> float:
        """rho(A_cl), condition (28) holds when it is below 1."""
        return float(np.max(np.abs(np.linalg.eigvals(self.closed_loop.A))))

    @cached_property
    def Pwy_system(self) -> ct.StateSpace:
        """P_wy (30) as a discrete state-space model (21 states)."""
        return self.closed_loop["y", "w"]

    def Pwy(self, omega: np.ndarray | float) -> np.ndarray:
        """Frequency response of P_wy (30) at ``q = exp(j omega T_s)``; omega in rad/s.

        By the separation principle w excites no estimation error, so P_wy equals
        ``N C (qI - A + B K_s)^-1 B``: the 10 plant modes of the closed loop, not
        all 21. Evaluated as a sum over those modes, one pass over the grid each,
        so a dense grid (1e5 frequencies) costs a few milliseconds.
        """
        omega = np.atleast_1d(np.asarray(omega, dtype=float))
        q = np.exp(1j * omega * self.model.sample_time)
        A = self.A - self.B @ self.Ks
        lam, V = np.linalg.eig(A)
        if np.linalg.cond(V) > 1e8:  # nearly defective: evaluate the resolvent directly
            return np.asarray(self.Pwy_system(q), dtype=complex).reshape(-1)
        residues = (self.C[0] @ V) * np.linalg.solve(V, self.B[:, 0]) * self.N
        out = np.zeros(q.shape, dtype=complex)
        tmp = np.empty_like(out)
        for r, p in zip(residues, lam, strict=True):  # in place: no temporaries per mode
            np.subtract(q, p, out=tmp)
            np.divide(r, tmp, out=tmp)
            out += tmp
        return out

    def summary(self) -> dict[str, object]:
        """The numbers ``workbench loop`` prints."""
        return {
            "N": self.N,
            "Ks": self.Ks.ravel(),
            "KL": self.KL.ravel(),
            "spectral_radius": self.spectral_radius,
            "closed_loop_states": self.closed_loop.nstates,
            "coordinates": "real modal coordinates of the minimal design model, slowest mode first",
        }
