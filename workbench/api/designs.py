"""``wb.design``: the learning filter L by problem (38), verified and certified.

The call behind ``workbench design`` and ``workbench mimo design``: every method of
:data:`workbench.design.METHODS` and backend of :data:`workbench.design.BACKENDS`, the
options of :class:`~workbench.design.DesignSettings` by name.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

from ..core import defaults
from ..core.errors import OptionError
from .common import Channels, Picture, channels, picture, plot_doc
from .result import Result

__all__ = ["design", "DesignOutcome", "design_settings", "check_solver", "certified"]


class DesignOutcome(Result):
    """A design of L (``workbench design``).

    Attributes
    ----------
    problem : DesignProblem
        The problem (38) that was solved.
    result : DesignResult
        The solve, verified from its taps (:mod:`workbench.design.result`).
    inner_loop : InnerLoop
        The loop the design is for.
    made : Design or None
        The certified design (a dense grid, several channels, lag taps), or ``None``.
    """

    command = "workbench design"
    problem: Any
    result: Any
    inner_loop: Any
    made: Any

    @property
    def success(self) -> bool:
        """Whether the design passed its verification (the command's exit code 0)."""
        return bool(self.result.success)

    @property
    def learning_filter(self) -> Any:
        """The learning filter L (:class:`~workbench.control.learning.LearningFilter`)."""
        if self.made is not None:
            return self.made.learning_filter
        return self.result.learning_filter

    @plot_doc(
        """Figs. 5/6 of the report: ``|L|`` (1) and ``|Q (1 - P_wy L)|`` (1) over frequency (Hz).

        One channel only (for several, ``figures=`` of :func:`design` draws them)."""
    )
    def plot(self, path: str | Path | None = None) -> Picture:
        from ..report.html import figure_design

        if self.problem.m != 1:
            raise OptionError("plot", "a design of one channel (use figures=DIR)", self.problem.m)
        ts = self.inner_loop.model.sample_time
        tag = {"hinf": "i", "hinf-bounded": "ii"}.get(self.result.method, "iii")
        title = f"design {self.result.method} with {self.result.backend}/{self.result.solver}"

        def draw(target: Path) -> Path:
            return figure_design(
                lambda omega: self.inner_loop.Pwy(omega / ts),
                self.problem.qfilter,
                {tag: self.learning_filter},
                target,
                title,
                bound=None if self.result.method == "hinf" else self.problem.settings.g,
            )

        return picture(draw, path, "design.png")


def design_settings(channels: int = 1, settings: Any = None, **options: Any) -> Any:
    """The :class:`~workbench.design.DesignSettings` of ``options`` (g: 20 for one channel,
    :data:`~workbench.core.defaults.MIMO_DESIGN_G` for several), or ``settings`` as given.

    Raises
    ------
    OptionError
        An option that is no field of the settings, or a value outside its range.
    """
    from ..design import DesignSettings

    if settings is not None:
        if options:
            name = next(iter(options))
            raise OptionError(name, "left out when settings= is given", options[name])
        return settings
    names = [f.name for f in dataclasses.fields(DesignSettings)]
    for name in options:
        if name not in names:
            raise OptionError("option", "one of " + ", ".join(names), name)
    given = {k: v for k, v in options.items() if v is not None}
    if "g" not in given and channels > 1:
        given["g"] = defaults.MIMO_DESIGN_G
    return DesignSettings(**given)


def check_solver(solver: str | None, backend: str, channels: int) -> None:
    """``solver``, refused before the design (seconds to minutes for several channels)
    if ``backend`` has none of that name (an empty name included)."""
    if solver is None or channels == 1:
        return  # one channel: the backend's own check, before its solve
    from ..design.solvers import SDP_SOLVERS, choose_solver

    available = list(SDP_SOLVERS) if backend == "cvxpy" else ["ipopt"]
    choose_solver(solver, "", available)  # no default: the name given must be one


def certified(
    settings: Any, loop: Any, backend: str, solver: str | None, frequencies: int | None,
    baseline: bool,
) -> Any:  # fmt: skip
    """The certified design (:func:`workbench.design.design`); an interrupt stays one."""
    from ..core import interrupt
    from ..core.errors import RunFailure
    from ..design import design as certify

    try:
        return certify(
            settings,
            backend=backend,
            solver=solver,
            frequencies=frequencies if frequencies is not None else settings.grid,
            baseline=baseline,
            loop=loop,
        )
    except RunFailure:
        interrupt.check()  # a solver that swallowed Ctrl-C or SIGTERM: exit 130 or 143
        raise


def design(
    *,
    inputs: Channels = None,
    outputs: Channels = None,
    order: int = defaults.ORDER,
    backend: str = defaults.DESIGN_BACKEND,
    solver: str | None = None,
    frequencies: int | None = None,
    baseline: bool = True,
    export: str | Path | None = None,
    figures: str | Path | None = None,
    settings: Any = None,
    **options: Any,
) -> DesignOutcome:
    """Design the learning filter L by (38) for the inner loop of a channel set.

    Every result is verified from its taps (the constraints of (38) and the distance of
    the objective from its certificate), whatever the solver's status.

    Parameters
    ----------
    inputs : int, sequence of int or str, optional
        Heated segments of the control inputs (default the paper's channel;
        ``"1,2,3,4"`` for the 4x4 problem).
    outputs : int, sequence of int or str, optional
        Measured segments, as many as the inputs.
    order : int
        Bernstein order M of the design model (1).
    backend : str
        ``cvxpy`` (SOCP; SDP for several channels) or ``casadi`` (NLP).
    solver : str, optional
        Solver of the backend (default Clarabel for cvxpy, IPOPT for casadi).
    frequencies : int, optional
        Certify the design on a dense grid of this many frequencies by the working set
        (default: one channel solves on the grid; several by the working set on it).
    baseline : bool
        Also design the decentralised baseline (several channels).
    export : str or Path, optional
        Write L, Q, the model and P_wy to this ``.json`` or ``.mat`` file.
    figures : str or Path, optional
        Write the coupled and per-channel figures of a certified design into this folder.
    settings : DesignSettings, optional
        The options of (38) as one object (then give none of ``options``).
    **options
        The fields of :class:`~workbench.design.DesignSettings` by name: ``method``
        (one of :data:`workbench.design.METHODS`), ``g`` (bound on ``|L|``, 1), ``omega_r``
        (rad/sample), ``taps``, ``lag_taps``, ``grid``, ``q_order`` (1), ``cutoff_hz``
        (Hz), ``gamma_max`` (1), and any field a method adds. An unknown name is refused.

    Returns
    -------
    DesignOutcome
        Its ``to_dict()`` is what ``workbench design --json`` prints; ``success`` is
        its exit code's verdict.

    Raises
    ------
    OptionError
        A value outside its range, named as on the command line.
    """
    from ..control.innerloop import InnerLoop
    from ..core.errors import check_int
    from ..design import DesignProblem, solve
    from ..design.export import plant_record, save_json, save_mat
    from ..model.analysis import design_model
    from .paths import check_output_file, check_output_folder

    ins, outs = channels(inputs, outputs)
    check_int("order", order, 1, defaults.MAX_ORDER)  # before the design: its own refusal
    if frequencies is not None:
        check_int("frequencies", frequencies, 2)
    check_solver(solver, backend, len(ins))
    chosen = design_settings(len(ins), settings, **options)
    path = None if export is None else check_output_file(str(export), (".json", ".mat"), "export")
    folder = None if figures is None else check_output_folder(str(figures), "figures")
    loop = InnerLoop.design(design_model(order=order, inputs=ins, outputs=outs))
    made = None
    if frequencies is not None or loop.m > 1 or chosen.lag_taps > 0:
        made = certified(chosen, loop, backend, solver, frequencies, baseline)
        problem, result, doc = made.problem, made.result, made.as_dict()
        taps = made.certificate.l
        if folder is not None:
            from ..report.channels import design_figures

            drawn = design_figures(made, folder)
            doc["figures"] = {k: str(v) for k, v in drawn.items()}
    else:
        problem = DesignProblem.from_loop(loop, chosen)
        result = solve(problem, backend=backend, solver=solver)
        doc, taps = result.as_dict(), result.l
    if path is not None and taps is not None:
        lf, plant = problem.learning_filter(taps), plant_record(problem, loop)
        try:
            save = save_json if path.suffix.lower() == ".json" else save_mat
            save(path, lf, problem.qfilter, doc, plant)
        except OSError as exc:
            raise OptionError("export", "a writable .json or .mat file", str(path)) from exc
    return DesignOutcome(doc, problem=problem, result=result, inner_loop=loop, made=made)
