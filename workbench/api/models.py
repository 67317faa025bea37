"""``wb.model`` and ``wb.loop``: the MIDR model of a rod, and the inner loop of Fig. 2.

The calls behind ``workbench model`` and ``workbench loop``; each returns a
:class:`~workbench.api.result.Result` whose :meth:`to_dict` is the command's ``--json``.
"""

from __future__ import annotations

import io
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..core import defaults
from ..core.errors import OptionError
from .common import (
    Channels,
    Picture,
    channels,
    parse_assignments,
    parse_float_list,
    picture,
    plot_doc,
)
from .result import Result

__all__ = ["model", "loop", "ModelResult", "LoopResult", "export_mat", "MAX_FREQ"]

#: Highest angular frequency of ``freq``, rad/s: beyond it the exact response underflows to 0.
MAX_FREQ = 1e4


class ModelResult(Result):
    """The analysis of a design model (``workbench model``).

    Attributes
    ----------
    design_model : DesignModel
        The model: full, minimal and discrete realisations (:mod:`workbench.model.analysis`).
    rod : Rod
        The rod it was built for.
    """

    command = "workbench model"
    design_model: Any
    rod: Any

    @plot_doc("Poles and zeros of the minimal realisation (1/s), RHP zeros marked.")
    def plot(self, path: str | Path | None = None) -> Picture:
        from ..core import figstyle
        from ..core.figstyle import plt

        dm = self.design_model

        def draw(target: Path) -> Path:
            fig, ax = plt.subplots(figsize=(6.4, 4.0))
            poles, zeros = np.asarray(dm.poles), np.asarray(dm.zeros)
            ax.plot(poles.real, poles.imag, "x", color=figstyle.COLORS[0], label="poles")
            ax.plot(zeros.real, zeros.imag, "o", mfc="none", color=figstyle.COLORS[1],
                    label="zeros")  # fmt: skip
            ax.axvline(0.0, **figstyle.reference(label="imaginary axis"))
            ax.set_xscale("symlog", linthresh=1e-3)
            ax.set_xlabel("real part (1/s)")
            ax.set_ylabel("imaginary part (1/s)")
            ax.set_title(f"MIDR(M={dm.model.order}): {len(poles)} poles, "
                         f"{len(np.asarray(dm.rhp_zeros))} RHP zeros", fontsize=9)  # fmt: skip
            ax.grid(True, which="both", alpha=0.3)
            figstyle.legend_outside(ax)
            return figstyle.save(fig, target)

        return picture(draw, path, "model_poles_zeros.png")


class LoopResult(Result):
    """The inner loop of Fig. 2 (``workbench loop``).

    Attributes
    ----------
    inner_loop : InnerLoop
        The loop: LQR, observer and feedforward (:mod:`workbench.control.innerloop`).
    """

    command = "workbench loop"
    inner_loop: Any

    @plot_doc("Fig. 3 of the report: Bode diagram of P_wy (K/K), the Q cutoff dotted.")
    def plot(self, path: str | Path | None = None) -> Picture:
        from ..report.html import figure_pwy

        return picture(
            lambda p: figure_pwy(self.inner_loop, p, defaults.QFILTER_CUTOFF_HZ),
            path,
            "fig3_pwy_bode.png",
        )


def _rod(rod: str, segments: int | None, params: Mapping[str, float] | Sequence[str] | None) -> Any:
    from ..model.rod import PARAMETERS, load_rod

    base = load_rod(rod)
    if params is None or isinstance(params, Mapping):
        given = dict(params or {})
    else:
        given = parse_assignments("param", list(params))
    for name in given:
        if name not in PARAMETERS:
            raise OptionError(
                "param", "a NAME=VALUE with NAME one of " + ", ".join(PARAMETERS), name
            )
    changes: dict[str, object] = {} if segments is None else {"segments": segments}
    try:
        return base.with_params(given, **changes)
    except OptionError as exc:
        if exc.option in PARAMETERS:
            raise OptionError(f"param {exc.option}", exc.allowed, exc.value) from None
        raise


def model(
    *,
    rod: str = defaults.ROD_FILE,
    order: int = defaults.ORDER,
    segments: int | None = None,
    inputs: Channels = None,
    outputs: Channels = None,
    params: Mapping[str, float] | Sequence[str] | None = None,
    ts: float = defaults.SAMPLE_TIME,
    freq: str | Sequence[float] | None = None,
    mat: str | Path | None = None,
) -> ModelResult:
    """Build the MIDR(M) model of a rod and analyse it (Section III of the paper).

    Parameters
    ----------
    rod : str
        Rod definition: a TOML file with units, a path or a name in ``models/``.
    order : int
        Bernstein order M >= 1 of the MIDR approximation (1).
    segments : int, optional
        Number of segments S >= 1 (default: the rod file's, 4 in the paper's).
    inputs : int, sequence of int or str, optional
        Heated segments of the control inputs, from 1 (default the paper's; ``"1,2,3,4"``
        for the 4x4 problem).
    outputs : int, sequence of int or str, optional
        Segments whose midpoints are measured, as many as the inputs.
    params : mapping of str to float, or sequence of str, optional
        Physical parameters in SI units (``{"length": 0.3}`` or ``["length=0.3"]``: m; see
        :data:`workbench.model.rod.PARAMETERS` for each name and unit).
    ts : float
        Sample time of the discrete model, s.
    freq : sequence of float or str, optional
        Angular frequencies (or a text ``"0.01,0.1"``), rad/s (0 to ``MAX_FREQ``), at
        which the model's frequency response is compared with the exact one.
    mat : str or Path, optional
        Also write the full, minimal and discrete models to this MATLAB file.

    Returns
    -------
    ModelResult
        Its ``to_dict()`` is what ``workbench model --json`` prints: states, poles and
        zeros (1/s), the DC gain (K/W), the discretization, the frequency response (K/W).

    Raises
    ------
    OptionError
        A value outside its range, named as on the command line.
    """
    text = freq if isinstance(freq, str) or freq is None else ",".join(map(str, freq))
    omegas = None if text is None else parse_float_list("freq", text)
    if omegas is not None and max(omegas) > MAX_FREQ:  # the exact solution overflows beyond
        raise OptionError("freq", f"angular frequencies from 0 to {MAX_FREQ:g} rad/s", text)
    built = _rod(rod, segments, params)
    ins, outs = channels(inputs, outputs, built.segments)
    from ..model.analysis import design_model

    dm = design_model(built, order, ins, outs, ts)
    doc = dm.summary(omegas)
    if mat is not None:
        doc["mat_file"] = str(export_mat(dm, str(mat)))
    return ModelResult(doc, design_model=dm, rod=built)


def export_mat(dm: Any, path: str) -> Path:
    """Write the full (13), minimal and discrete (14) models to a MATLAB ``.mat`` file.

    Variables ``full_A, full_B, full_C`` (all inputs and outputs), ``min_A, min_B,
    min_C`` and ``disc_A, disc_B, disc_C`` (all inputs, the measured output),
    the signal names, ``Ts`` (s) and a ``units`` note. Temperatures in K relative
    to the initial ambient temperature, heat flows in W, time in s.

    The file is written whole under a temporary name in its folder and renamed over
    ``path`` (:mod:`workbench.core.fsio`: a reader never sees half of it, a link at
    ``path`` is replaced, not followed); the name is used as given, never with a
    suffix added. Returns the file written.
    """
    from scipy.io import savemat

    from ..core.fsio import replace_file
    from .paths import check_output_file

    target = check_output_file(path, (".mat",), "mat")

    doc: dict[str, object] = {"Ts": dm.sample_time}
    stages = (("full", dm.full_lti), ("min", dm.continuous_lti), ("disc", dm.discrete_lti))
    for tag, sys in stages:
        doc[f"{tag}_A"], doc[f"{tag}_B"] = np.asarray(sys.A), np.asarray(sys.B)
        doc[f"{tag}_C"], doc[f"{tag}_D"] = np.asarray(sys.C), np.asarray(sys.D)
        doc[f"{tag}_inputs"] = np.array(sys.input_labels, dtype=object)
        doc[f"{tag}_outputs"] = np.array(sys.output_labels, dtype=object)
        doc[f"{tag}_states"] = np.array(sys.state_labels, dtype=object)
    doc["units"] = "states and outputs K (relative to initial ambient), Qdot W, theta_a K, t s"
    buffer = io.BytesIO()
    savemat(buffer, doc, do_compression=True, appendmat=False)  # type: ignore[arg-type]  # file-like: documented
    try:
        replace_file(target, buffer.getvalue(), sync=True)
    except OSError as exc:
        raise OptionError(
            "mat", f"a file that can be written ({exc.strerror or exc})", path
        ) from None
    return target


def loop(
    *,
    inputs: Channels = None,
    outputs: Channels = None,
    rs: float = defaults.RS,
    qs: float = defaults.QS_OUTPUT,
    qo_state: float = defaults.QO_STATE,
    qo_disturbance: float = defaults.QO_DISTURBANCE,
    ro: float = defaults.RO,
) -> LoopResult:
    """Design the inner loop of Fig. 2: LQR, state and disturbance observer, feedforward.

    Parameters
    ----------
    inputs : int, sequence of int or str, optional
        Heated segments of the control inputs (default the paper's channel).
    outputs : int, sequence of int or str, optional
        Measured segments, as many as the inputs.
    rs : float
        LQR weight R_s of the heat flows, 1/W^2.
    qs : float
        LQR weight of the output: Q_s = qs C^T C, 1/K^2.
    qo_state : float
        Observer weight of the states in Q_o, K^2.
    qo_disturbance : float
        Observer weight of the disturbance in Q_o, K^2.
    ro : float
        Observer weight R_o of the measurement, K^2.

    Returns
    -------
    LoopResult
        Its ``to_dict()`` is what ``workbench loop --json`` prints: N (W/K), the gains,
        the closed loop's spectral radius (1) and ``|P_wy|`` (K/K) at the Q cutoff (Hz).
    """
    from ..control.innerloop import InnerLoop, InnerLoopSettings
    from ..model.analysis import design_model

    ins, outs = channels(inputs, outputs)
    settings = InnerLoopSettings(
        qs_output=qs, rs=rs, qo_state=qo_state, qo_disturbance=qo_disturbance, ro=ro
    )
    built = InnerLoop.design(design_model(inputs=ins, outputs=outs), settings)
    doc = built.summary()
    cutoff = defaults.QFILTER_CUTOFF_HZ
    cut = built.Pwy(2 * np.pi * cutoff, squeeze=False)[0]
    # one channel: |P_wy|; several: the largest singular value of P_wy at the cutoff
    mag = float(abs(cut[0, 0])) if built.siso else float(np.linalg.norm(cut, 2))
    doc["Pwy_at_cutoff"] = {"f_hz": cutoff, "magnitude": mag}
    return LoopResult(doc, inner_loop=built)
