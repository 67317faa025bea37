"""The internal control loop of Fig. 2: LQR state feedback, state and disturbance
observer, static feedforward (Sections III and IV of the paper), for m channels.

The plant is the discrete design model (14) ``x+ = A x + B (u + delta)``,
``y = C x`` with m inputs and m outputs, with one lumped input disturbance per
channel modelled as a constant (17), ``A_d = C_d = I_m``, which gives the
augmented model (18)-(19)::

    A_a = [[A, B], [0, I_m]],   B_a = [B; 0],   C_a = [C, 0].

The control law (16) is ``u = N w - K_s xhat - deltahat``; the Luenberger
observer (20) runs on the measured y. Gains come from the Riccati equations
(33)-(34) with ``Q_s = qs_output C^T C``, ``R_s = rs I_m`` and (36)-(37) with
``Q_o = diag(qo_state I_n, qo_disturbance I_m)``, ``R_o = ro I_m``; the m x m
feedforward ``N = (C (I - A + B K_s)^-1 B)^-1`` gives the loop from w to y unit
DC gain on every channel. The loop from the ILC input w to y is P_wy (30), by
the separation principle ``C (q I - A + B K_s)^-1 B N``. One channel is the
paper's case: the numbers are the paper's (N = 4.8575 W/K), and a one-channel
loop keeps the scalar arithmetic of the recorded figures (its fast path).

Gains are in the state coordinates of the minimal design model
(:class:`workbench.systems.minreal.MinimalRealization`, real modal form), not in the
paper's unpublished coordinates: K_s and K_L differ from the paper's numbers
by that change of coordinates, while N, P_wy and every ILC design do not
depend on it.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import Any

import control as ct
import numpy as np
from numpy.typing import ArrayLike

from ..core import defaults
from ..core.errors import OptionError, check_positive, check_range
from ..model.analysis import ALL_SEGMENTS, DesignModel, design_model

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


def _dlqr(a: np.ndarray, b: np.ndarray, q: np.ndarray, r: object, weights: str) -> np.ndarray:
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
    """The designed inner loop of m channels.

    Attributes
    ----------
    model : DesignModel
        The design model it was designed on (its channel set).
    settings : InnerLoopSettings
        The weights (each multiplies an identity for several channels).
    A, B, C : numpy.ndarray
        Discrete design model (14) of the channels u -> y: A (n, n), B (n, m) K/W,
        C (m, n); ``E`` (n, 1) is the ambient input.
    Ks : numpy.ndarray
        State feedback gain (34), shape (m, n), W/K (minimal-model coordinates).
    KL : numpy.ndarray
        Observer gain (37), shape (n + m, m), [K_L1; K_L2].
    N : numpy.ndarray
        Static feedforward gain, (m, m), W/K: the inverse DC gain of the closed
        loop from w to y (so that y = w at steady state). ``N[0, 0]`` is the
        paper's N for one channel.
    """

    model: DesignModel
    settings: InnerLoopSettings
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    E: np.ndarray
    Ks: np.ndarray
    KL: np.ndarray
    N: np.ndarray

    # -- construction ------------------------------------------------------------
    @classmethod
    def design(cls, model: DesignModel, settings: InnerLoopSettings | None = None) -> InnerLoop:
        """Design K_s (33)-(34), K_L (36)-(37) and N for ``model``.

        Raises
        ------
        OptionError
            For weights without a stabilising design, or a non-square channel set.
        """
        settings = settings or InnerLoopSettings()
        d = model.discrete_lti
        iu = [d.input_labels.index(name) for name in model.input_names]
        A = np.asarray(d.A)
        B = np.asarray(d.B)[:, iu]
        C = np.asarray(d.C)
        if "theta_a" in d.input_labels:
            E = np.asarray(d.B)[:, [d.input_labels.index("theta_a")]]
        else:  # the minimal model could not carry the ambient channel exactly (minreal)
            E = np.zeros((A.shape[0], 1))
        n, m = B.shape
        if C.shape[0] != m:
            raise OptionError(
                "outputs",
                f"{m} midpoint(s), as many as the heaters (a square channel set)",
                C.shape[0],
            )
        one = m == 1
        rs, ro = (
            (settings.rs, settings.ro)
            if one
            else (settings.rs * np.eye(m), settings.ro * np.eye(m))
        )
        Ks = _dlqr(A, B, settings.qs_output * (C.T @ C), rs, _CONTROL_WEIGHTS)
        Aa, _, Ca = cls._augment(A, B, C)
        Qo = np.diag(np.r_[np.full(n, settings.qo_state), np.full(m, settings.qo_disturbance)])
        # (36)-(37) is the LQR problem of the dual system (A_a^T, C_a^T).
        KLt = _dlqr(Aa.T, Ca.T, Qo, ro, _OBSERVER_WEIGHTS)
        KL = np.asarray(KLt).T
        Ks = np.asarray(Ks)
        # two groupings of one formula: the recorded 1x1 and 4x4 figures differ in the last bit
        if one:
            dc = C @ np.linalg.solve(np.eye(n) - (A - B @ Ks), B)
        else:
            dc = C @ np.linalg.solve(np.eye(n) - A + B @ Ks, B)
        if not np.all(np.isfinite(dc)) or np.linalg.cond(dc) > 1e12:
            raise OptionError("inner loop", "a loop with an invertible DC gain", dc.tolist())
        N = np.array([[1.0 / dc.item()]]) if one else np.linalg.inv(dc)
        loop = cls(model, settings, A, B, C, E, Ks, KL, N)
        rho = loop.spectral_radius
        if not rho < 1:
            raise OptionError(_ALL_WEIGHTS, "weights that give rho(A_cl) < 1 (28)", rho)
        return loop

    @classmethod
    def paper(
        cls, inputs: object = None, outputs: object = None, order: int | None = None
    ) -> InnerLoop:
        """The paper's design: M = 3, Q_s = C^T C, R_s = 0.05, Q_o = diag(I, 2), R_o = 1.

        Parameters
        ----------
        inputs, outputs : int, str or sequence of int, optional
            The channel set (default the paper's, 1 and 2; see
            :func:`~workbench.model.analysis.check_channels`).
        order : int, optional
            MIDR order M (default 3).
        """
        kw: dict[str, object] = {} if order is None else {"order": order}
        if inputs is not None:
            kw["inputs"] = inputs
        if outputs is not None:
            kw["outputs"] = outputs
        return cls.design(design_model(**kw))  # type: ignore[arg-type]

    @classmethod
    def paper_mimo(cls, order: int | None = None) -> InnerLoop:
        """The 4x4 loop of the paper's rod with its weights (all heaters, all midpoints)."""
        return cls.paper(ALL_SEGMENTS, ALL_SEGMENTS, order)

    @staticmethod
    def _augment(A: np.ndarray, B: np.ndarray, C: np.ndarray):
        n, m = B.shape
        Aa = np.block([[A, B], [np.zeros((m, n)), np.eye(m)]])
        Ba = np.vstack([B, np.zeros((m, m))])
        Ca = np.hstack([C, np.zeros((m, m))])
        return Aa, Ba, Ca

    # -- sizes, channels and the augmented model (18)-(19) ---------------------------
    @property
    def n(self) -> int:
        """Order of the design model."""
        return self.A.shape[0]

    @property
    def m(self) -> int:
        """Number of control inputs."""
        return self.B.shape[1]

    @property
    def p(self) -> int:
        """Number of measured outputs (= m)."""
        return self.C.shape[0]

    @property
    def siso(self) -> bool:
        """Whether the loop has one channel (the paper's case)."""
        return self.m == 1 and self.p == 1

    @property
    def inputs(self) -> tuple[str, ...]:
        """Names of the control inputs, ``Qdot_<i>`` (W)."""
        return self.model.input_names

    @property
    def outputs(self) -> tuple[str, ...]:
        """Names of the measured outputs, ``theta_mid_<j>`` (K)."""
        return self.model.output_names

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

    # -- the controller, one sample at a time ------------------------------------
    def control(self, zhat: np.ndarray, w: ArrayLike) -> Any:
        """The control law (16): ``u = N w - K_s xhat - deltahat`` (W).

        ``w`` (K) is a vector of m references, or a number for one channel; ``u``
        has the shape of ``w``.
        """
        if self.siso:
            n = self.n
            u = float(self.N[0, 0] * np.ravel(w)[0] - self.Ks[0] @ zhat[:n] - zhat[n])
            return u if np.ndim(w) == 0 else np.array([u])
        return self.N @ np.asarray(w) - self.gain @ zhat

    def observe(self, zhat: np.ndarray, u: ArrayLike, y: ArrayLike) -> np.ndarray:
        """The observer update (20) with the applied u (W) and the measured y (K).

        ``u`` and ``y`` are vectors of m values, or numbers for one channel.
        """
        if self.siso:
            u1, y1 = np.ravel(u)[0], np.ravel(y)[0]
            return self.Aa @ zhat + self.Ba[:, 0] * u1 + self.KL[:, 0] * (y1 - self.Ca[0] @ zhat)
        return self.Aa @ zhat + self.Ba @ np.asarray(u) + self.KL @ (np.asarray(y) - self.Ca @ zhat)

    # -- the closed loop (21)-(22) and P_wy (30) ---------------------------------
    @cached_property
    def closed_loop(self) -> ct.StateSpace:
        """The closed loop (21)-(22): inputs w, theta_a; outputs y (K) and u (W).

        One channel: signals ``w``, ``y``, ``u``; m channels: ``w_1 .. w_m`` and so on.
        """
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
        states = (
            [f"x_{k}" for k in range(1, n + 1)]
            + [f"xhat_{k}" for k in range(1, n + 1)]
            + (["epshat"] if m == 1 else [f"epshat_{j}" for j in range(1, m + 1)])
        )
        names = (lambda s: [s]) if m == 1 else (lambda s: [f"{s}_{j}" for j in range(1, m + 1)])
        return ct.ss(
            Acl,
            Bcl,
            Ccl,
            Dcl,
            self.model.sample_time,
            inputs=names("w") + ["theta_a"],
            outputs=names("y") + names("u"),
            states=states,
            name="inner_loop",
        )

    @property
    def spectral_radius(self) -> float:
        """rho(A_cl), condition (28) holds when it is below 1."""
        return float(np.max(np.abs(np.linalg.eigvals(self.closed_loop.A))))

    @cached_property
    def Pwy_system(self) -> ct.StateSpace:
        """P_wy (30) as a discrete state-space model (2n + m states)."""
        cl = self.closed_loop
        return cl[cl.output_labels[: self.p], cl.input_labels[: self.m]]

    @cached_property
    def _modes(self) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        """Modes of ``A - B K_s``: eigenvalues and the factors of the modal sum (or None)."""
        lam, V = np.linalg.eig(self.A - self.B @ self.Ks)
        if np.linalg.cond(V) > 1e8:  # nearly defective: evaluate the resolvent directly
            return None
        if self.siso:
            residues = (self.C[0] @ V) * np.linalg.solve(V, self.B[:, 0]) * self.N[0, 0]
            return lam, residues, residues
        return lam, self.C @ V, np.linalg.solve(V, self.B @ self.N)

    def Pwy(self, omega: np.ndarray | float, squeeze: bool = True) -> np.ndarray:
        """Frequency response of P_wy (30) at ``q = exp(j omega T_s)``; omega in rad/s.

        Returns shape (K, p, m); with ``squeeze`` (the default) a one-channel loop
        gives (K,), as python-control squeezes a SISO response.

        By the separation principle w excites no estimation error, so P_wy equals
        ``C (qI - A + B K_s)^-1 B N``: the n plant modes of the closed loop, not
        all 2n + m. Evaluated as a sum over those modes, so a dense grid (1e5
        frequencies) costs a few milliseconds.
        """
        omega = np.atleast_1d(np.asarray(omega, dtype=float)).reshape(-1)
        q = np.exp(1j * omega * self.model.sample_time)
        modes = self._modes
        if modes is None:
            M, BN, eye = self.A - self.B @ self.Ks, self.B @ self.N, np.eye(self.n)
            out = np.stack([self.C @ np.linalg.solve(z * eye - M, BN) for z in q])
        elif self.siso:
            lam, residues, _ = modes
            acc = np.zeros(q.shape, dtype=complex)
            tmp = np.empty_like(acc)
            for r, p in zip(residues, lam, strict=True):  # in place: no temporaries per mode
                np.subtract(q, p, out=tmp)
                np.divide(r, tmp, out=tmp)
                acc += tmp
            out = acc[:, None, None]
        else:
            lam, CV, WB = modes
            out = np.einsum("ik,wk,kj->wij", CV, 1.0 / (q[:, None] - lam[None, :]), WB)
        return out.reshape(-1) if squeeze and self.siso else out

    def summary(self) -> dict[str, object]:
        """The numbers ``workbench loop`` prints (N a number for one channel)."""
        return {
            "inputs": list(self.inputs),
            "outputs": list(self.outputs),
            "N": float(self.N[0, 0]) if self.siso else self.N,
            "Ks": self.Ks.ravel() if self.siso else self.Ks,
            "KL": self.KL.ravel() if self.siso else self.KL,
            "spectral_radius": self.spectral_radius,
            "closed_loop_states": self.closed_loop.nstates,
            "pwy_dc": np.real(self.Pwy(np.array([0.0]), squeeze=False)[0]),
            "coordinates": "real modal coordinates of the minimal design model, slowest mode first",
        }
