"""What a study computes for each task: the output variables, their units and dimensions."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Output", "OUTPUTS", "GROUPS", "MODEL_OMEGA", "BAND", "EXTRA_DIMS", "BOOKKEEPING"]

#: Frequencies of the model error against the exact PDE, rad/s (as studies/bernstein_order.py).
MODEL_OMEGA = np.r_[0.0, np.logspace(-4, np.log10(np.pi), 120)]
#: Band of the ILC (rad/s) in which the model error is summarised.
BAND = 0.1

#: What each extra dimension of an array-valued output counts.
EXTRA_DIMS: dict[str, str] = {
    "pole": "poles of the minimal model, sorted by real part",
    "zero": "zeros of the minimal model, sorted by real part",
    "rhp_zero": "right-half-plane zeros, sorted by real part",
    "model_frequency": "angular frequency of the model error, rad/s",
    "tap": "tap j of L (1 .. s)",
    "trial": "trial k (1 .. K)",
}

#: The groups a spec can ask for in ``compute``.
GROUPS = ("model", "design", "margin", "held_out", "trials")


@dataclass(frozen=True)
class Output:
    """One output variable.

    Parameters
    ----------
    name : str
        Its name in the dataset and the table.
    group : str
        One of :data:`GROUPS`.
    unit : str
        Unit (``1`` for none).
    meaning : str
        What it is.
    dim : str or None
        The extra dimension of an array value (:data:`EXTRA_DIMS`), None for a scalar.
    kind : str
        ``float``, ``int``, ``bool`` or ``str``.
    deterministic : bool
        False for wall times, which differ from run to run.
    """

    name: str
    group: str
    unit: str
    meaning: str
    dim: str | None = None
    kind: str = "float"
    deterministic: bool = True


def _o(*args: object, **kw: object) -> Output:
    return Output(*args, **kw)  # type: ignore[arg-type]


#: Every output, in the order of the dataset.
OUTPUTS: dict[str, Output] = {
    o.name: o
    for o in [
        _o("states", "model", "1", "states of the full MIDR model", kind="int"),
        _o("minimal_states", "model", "1", "states of the minimal realisation", kind="int"),
        _o("cancelled", "model", "1", "cancelled pole-zero pairs", kind="int"),
        _o("rhp_zero_count", "model", "1", "right-half-plane zeros", kind="int"),
        _o("dc_gain", "model", "K/W", "static gain of the minimal model u -> y"),
        _o("dc_exact", "model", "K/W", "static gain of the exact PDE"),
        _o("dc_rel_error", "model", "1", "relative error of the static gain"),
        _o("max_rel_error_band", "model", "1", f"largest relative error for omega <= {BAND} rad/s"),
        _o("max_rel_error_nyquist", "model", "1", "largest relative error up to pi rad/s"),
        _o("poles_real", "model", "1/s", "poles, real part", "pole"),
        _o("poles_imag", "model", "1/s", "poles, imaginary part", "pole"),
        _o("zeros_real", "model", "1/s", "zeros, real part", "zero"),
        _o("zeros_imag", "model", "1/s", "zeros, imaginary part", "zero"),
        _o("rhp_zeros_real", "model", "1/s", "RHP zeros, real part", "rhp_zero"),
        _o("rhp_zeros_imag", "model", "1/s", "RHP zeros, imaginary part", "rhp_zero"),
        _o(
            "rel_error",
            "model",
            "1",
            "relative error of MIDR(M) against the exact PDE",
            "model_frequency",
        ),
        _o(
            "build_seconds",
            "model",
            "s",
            "time to build and evaluate the model",
            deterministic=False,
        ),
        _o("success", "design", "1", "the solver reports a solution", kind="bool"),
        _o("solver_status", "design", "1", "the solver's status", kind="str"),
        _o("objective", "design", "1", "optimal value of the cost of (38)"),
        _o("hinf", "design", "1", "max |Q (1 - P_wy L)| on the design grid"),
        _o("max_abs_L", "design", "1", "max |L| on the design grid"),
        _o("convergence_at_omega_r", "design", "1", "|Q (1 - P_wy L)| at omega_r"),
        _o("dual_bound", "design", "1", "certificate: lower bound on the optimum"),
        _o("gap", "design", "1", "objective - dual bound"),
        _o("l", "design", "1", "taps of L", "tap"),
        _o("solve_seconds", "design", "s", "time of the solver call", deterministic=False),
        _o("nominal_margin", "margin", "1", "max |Q (1 - P_wy L)| on the dense grid, design model"),
        _o(
            "margin",
            "margin",
            "1",
            "convergence margin max |Q (1 - P_true L)| on the dense grid, truth plant",
        ),
        _o("margin_omega", "margin", "rad/sample", "frequency of the margin's maximum"),
        _o(
            "monotonic",
            "margin",
            "1",
            "margin < 1: monotonic convergence on the truth plant",
            kind="bool",
        ),
        _o(
            "held_out_margin",
            "held_out",
            "1",
            "convergence margin sup |Q (1 - P_true L)| over all frequencies, truth plant "
            "(the robust design's held-out certificate; inf: the inner loop is unstable)",
        ),
        _o(
            "held_out_lumped",
            "held_out",
            "K/W",
            "bound on |G - G_lumped| from the truth plant's fast modes lumped for it",
        ),
        _o("rms", "trials", "K", "RMS of the true tracking error per trial", "trial"),
        _o("rms_measured", "trials", "K", "RMS of the measured tracking error per trial", "trial"),
        _o("max_abs_u", "trials", "W", "largest |heat flow| per trial", "trial"),
        _o(
            "trials_to_threshold",
            "trials",
            "1",
            "first trial with RMS below the threshold (NaN: none)",
        ),
        _o("final_rms", "trials", "K", "RMS of the true error in trial K (NaN: stopped before)"),
        _o(
            "trials_completed",
            "trials",
            "1",
            "trials completed (K unless the trials stopped)",
            kind="int",
        ),
        _o(
            "trials_stop",
            "trials",
            "1",
            "why the trials stopped before trial K (an interlock, a plant fault); '' if not",
            kind="str",
        ),
    ]
}

#: Variables of the dataset that are not outputs: the task's bookkeeping.
BOOKKEEPING = ("task_status", "error", "seconds", "task_key")
