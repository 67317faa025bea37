"""The paper's update on a finite trial: the spectral radius of ``Q (I - L G)`` lifted.

The condition (29), ``sup_w |Q (1 - P_wy L)| < 1``, is about an infinite
trial. On a trial of P samples the update ``v_{k+1} = Q(v_k + L e_k)`` is the
affine map ``v_{k+1} = T v_k + c`` with ``T = Q (I - L G)``: Q the zero-phase
filter as :meth:`~workbench.control.qfilter.QFilter.apply` runs it (with its end
padding), L the non-causal FIR as :meth:`~workbench.control.learning.LearningFilter.apply`
runs it (reading no sample beyond the trial), G the lifted closed loop
(:class:`~workbench.laws._model.TrialModel`). The learned input converges, from
any start, exactly when the spectral radius ``rho(T) < 1``; its slowest mode
decays as ``rho(T)^k``. The ends matter: the default odd padding of Q keeps the
value at each end of the trial, and y at sample 0 does not depend on v (G's
first row is zero), so ``v(0)`` learns with no feedback and ``rho(T)`` is 1 to
seven digits on the paper's design (the input then drifts over many trials:
about 50 trials on ``midr:3`` before a command leaves the plausible range).
"""

from __future__ import annotations

import numpy as np

from ._model import TrialModel

__all__ = ["finite_trial_radius", "SLOW_RADIUS"]

#: A spectral radius above this is reported as "does not converge in practice": the
#: slowest mode of the learned input would need more than 10,000 trials to decay by e.
SLOW_RADIUS = 1.0 - 1e-4

#: Up to this many unknowns (samples x channels) the radius is taken from the dense T.
_DENSE = 400


def finite_trial_radius(loop, qfilter, learning, samples: int) -> float:  # noqa: ANN001
    """``rho(Q (I - L G))`` on a trial of ``samples`` samples (1 for Q = 1, L = 0).

    Parameters
    ----------
    loop : InnerLoop
        The model: G is its lifted response of y (K) to v (K).
    qfilter : QFilter or None
        The law's Q-filter (None: Q = I).
    learning : LearningFilter
        The learning filter L.
    samples : int
        Samples P of a trial.

    Returns
    -------
    float
        The spectral radius, 1 (dimensionless): the learned input converges on
        the model from any start exactly when it is below 1.
    """
    import scipy.sparse.linalg as sla

    model = TrialModel(loop, samples)
    m = int(loop.m)
    shape = (samples,) if m == 1 else (samples, m)
    size = samples * m

    def t(x: np.ndarray) -> np.ndarray:
        v = np.asarray(x, float).reshape(shape)
        out = v - learning.apply(model.apply(v, "y"))
        if qfilter is not None:
            out = qfilter.apply(out)
        return np.asarray(out, float).reshape(size)

    if size > _DENSE:
        op = sla.LinearOperator((size, size), matvec=t, dtype=float)
        rng = np.random.default_rng(0)  # a fixed start: the same figure on every run
        try:
            values = sla.eigs(
                op, k=1, which="LM", tol=1e-12, v0=rng.standard_normal(size),
                ncv=min(size - 1, 48), maxiter=100, return_eigenvectors=False,
            )  # fmt: skip
            return float(np.max(np.abs(values)))
        except sla.ArpackNoConvergence:
            pass  # eigenvalues of the same modulus crowd the top: the dense matrix decides
    dense = np.column_stack([t(col) for col in np.eye(size)])
    return float(np.max(np.abs(np.linalg.eigvals(dense))))
