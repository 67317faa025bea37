"""``wb.reproduce`` and ``wb.sweep``: the paper's case study, and a study spec.

The calls behind ``workbench reproduce`` (Figs. 3 to 8, the comparison table and
``report.html``) and ``workbench sweep`` (grids and Monte Carlo on a local pool or a
Dask cluster, one labelled dataset).
"""

from __future__ import annotations

import html
import os
import sys
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ..core import defaults
from ..core.errors import OptionError
from .common import Picture
from .result import Result

if TYPE_CHECKING:  # pragma: no cover
    from ..sweep import Study as Spec

__all__ = [
    "reproduce",
    "check_reproduction",
    "Reproduction",
    "sweep",
    "Study",
    "SWEEP_KEYS",
]

#: Keys of ``workbench sweep --json`` (scripts rely on them).
SWEEP_KEYS = (
    "study", "out", "executor", "tasks", "skipped", "computed", "failed", "retried",
    "interrupted", "seconds", "dataset", "table", "figures", "summary",
)  # fmt: skip


class Reproduction(Result):
    """A reproduction of the paper (``workbench reproduce``).

    The document is ``summary.json``: the report's header, the comparison table (each
    quantity with its unit, the paper's value, this run's and the verdict), the time of
    each step (s) and the files (report, figures).

    Attributes
    ----------
    reproduction : workbench.report.reproduce.Reproduction
        What was made, with the table's rows.
    """

    command = "workbench reproduce"
    reproduction: Any

    def plot(self, figure: str = "fig8") -> Picture:
        """A figure of the report as written (``fig3`` to ``fig8``).

        Parameters
        ----------
        figure : str
            ``fig3`` (P_wy), ``fig4`` (Q), ``fig5`` and ``fig6`` (the designs), ``fig7``
            (reference and disturbance) or ``fig8`` (RMS per trial).

        Returns
        -------
        Picture
            The PNG file of the report.
        """
        files = {k: v for k, v in self["files"].items() if k.startswith("fig")}
        if figure not in files:
            raise OptionError("figure", "one of " + ", ".join(sorted(files)), figure)
        return Picture(Path(files[figure]))

    def _repr_html_(self) -> str:
        """The comparison table of the report."""
        from ..report.verdicts import cell

        head = "<tr><th>quantity</th><th>unit</th><th>paper</th><th>this run</th>"
        head += "<th>verdict</th></tr>"
        rows = "".join(
            "<tr>"
            + "".join(
                f"<td>{html.escape(str(x))}</td>"
                for x in (
                    r["quantity"],
                    r.get("unit", ""),
                    cell(r, "paper"),
                    cell(r, "this_run"),
                    r.get("verdict", ""),
                )  # fmt: skip
            )
            + "</tr>"
            for r in self["table"]
        )
        return f"<table><caption>workbench reproduce: {self['files'].get('report')}</caption>"\
            f"{head}{rows}</table>"  # fmt: skip


def check_reproduction(plant: str, seed: int) -> None:
    """Refuse a bad plant or seed of :func:`reproduce` before any work."""
    from ..plants import make_plant
    from ..signals.disturbances import DisturbanceSettings

    make_plant(plant).stop()
    DisturbanceSettings(seed=seed)


def _stderr(msg: str) -> None:
    from ..runner.progress import elapsed  # the whole process: start-up and imports included

    sys.stderr.write(f"[{elapsed():5.1f} s] {msg}\n")
    sys.stderr.flush()


def reproduce(
    *,
    out: str | os.PathLike[str] | None = None,
    plant: str = defaults.PLANT,
    seed: int = defaults.SEED,
    mimo: bool | Any = False,
    robust: bool | Any = False,
    resume: bool = False,
    force: bool = False,
    progress: Callable[[str], None] | None = None,
    command: str | None = None,
) -> Reproduction:
    """Reproduce the case study of the paper: Figs. 3 to 8, the table and ``report.html``.

    Parameters
    ----------
    out : str or path-like, optional
        Output folder (default a new one in ``runs/``).
    plant : str
        Plant of the trials: ``pde`` (the fine reference), ``midr:M``, ``design``,
        ``fmu:PATH``.
    seed : int
        Seed of the measurement noise.
    mimo : bool or SectionSettings
        Also the MIMO section (the 4x4 designs and trials) with these sizes (``True``:
        the defaults of :class:`~workbench.report.section.SectionSettings`).
    robust : bool or RobustSectionSettings
        Also the robust section (the robust design, held-out margins and trials of (ii),
        (iii) and robust on the same rods) with these sizes (``True``: the defaults of
        :class:`~workbench.report.robust.RobustSectionSettings`).
    resume : bool
        Continue the interrupted reproduction in ``out`` (same settings).
    force : bool
        Replace the reproduction in ``out`` (its own entries only).
    progress : callable, optional
        Called with a line of text at every step (default: lines on stderr with the time
        in s since the process started).
    command : str, optional
        The command line, for the report's header (default: this Python call).

    Returns
    -------
    Reproduction
        Its ``to_dict()`` is what ``workbench reproduce --json`` prints.
    """
    from ..report.reproduce import reproduce as make

    check_reproduction(plant, seed)
    if out is None:
        if resume:
            raise OptionError("resume", "given with --out DIR (the folder to continue)", True)
        from ..runfolder import new_run_dir

        out = new_run_dir(defaults.RUNS_DIR, "reproduce")
    made = make(
        out,
        plant=plant,
        seed=seed,
        progress=progress or _stderr,
        mimo=mimo,
        robust=robust,
        resume=resume,
        force=force,
        command=command,
    )
    return Reproduction(lambda: made.summary(), reproduction=made)


class Study(Result):
    """A study run by ``workbench sweep``: its tasks, the dataset, table and figures.

    Attributes
    ----------
    outcome : object
        How the tasks went (computed, skipped, failed, retried; the executor).
    """

    command = "workbench sweep"
    outcome: Any

    def to_xarray(self) -> Any:
        """The labelled dataset ``results.nc`` (every varied value a coordinate).

        Returns
        -------
        xarray.Dataset
            The results, loaded into memory (the file is closed).
        """
        import xarray as xr

        with xr.open_dataset(self["dataset"], engine="h5netcdf") as ds:
            return ds.load()

    def plot(self, index: int = 0) -> Picture:
        """One of the study's figures (``figures/``), as written.

        Parameters
        ----------
        index : int
            Which figure, from 0.

        Returns
        -------
        Picture
            The PNG file.
        """
        figures = list(self["figures"])
        if not 0 <= index < len(figures):
            raise OptionError("index", f"an integer from 0 to {len(figures) - 1}", index)
        return Picture(Path(figures[index]))


def _default_out(study: Any, spec: str) -> Path:
    """``studies/out/<name>``, refused if the name (from the spec) leads out of it."""
    from ..core import fsio
    from ..core.errors import ConfigError

    base = Path("studies/out")
    try:
        return fsio.inside(base, study.name)
    except ValueError:
        raise ConfigError(
            spec, "study.name", f"a name whose folder stays inside {base}/ (or give --out)",
            study.name,
        ) from None  # fmt: skip


def sweep(
    spec: str | os.PathLike[str] | Spec,
    *,
    out: str | os.PathLike[str] | None = None,
    workers: int | None = None,
    scheduler: str | None = None,
    resume: bool = False,
    progress: Any = None,
) -> Study:
    """Run every task of a study spec and write one labelled dataset, a table, figures.

    Parameters
    ----------
    spec : str, path-like or workbench.sweep.Study
        The study spec: a TOML file (what to vary, what to compute), or a spec already
        loaded by :func:`workbench.sweep.load_spec`.
    out : str or path-like, optional
        Study folder: new, empty, or one to go on with (``resume``); default
        ``studies/out/<name of the study>``.
    workers : int, optional
        Local worker processes, 1 to 512 (default 1: this process).
    scheduler : str, optional
        Address of an existing Dask scheduler (``tcp://127.0.0.1:8786``), instead of
        ``workers``.
    resume : bool
        Go on with the study in ``out``: only the tasks not completed are computed.
    progress : file-like, optional
        Where progress lines go (default stderr).

    Returns
    -------
    Study
        Its ``to_dict()`` is what ``workbench sweep --json`` prints; ``to_xarray()`` the
        dataset.
    """
    from ..core.errors import ConfigError, check_int
    from ..sweep import load_spec, run_study

    if scheduler is not None and workers is not None:
        raise OptionError("workers", "not given with --scheduler (the cluster has its own)",
                          workers)  # fmt: skip
    count = 1 if workers is None else check_int("workers", workers, 1, 512)
    if isinstance(spec, str | os.PathLike):
        name = os.fspath(spec)
        try:  # every problem of the spec is refused here, before any work
            study = load_spec(name)
        except OptionError as exc:
            if type(exc) is OptionError and exc.option == "spec":  # the positional, not a flag
                raise ConfigError("SPEC", "", exc.allowed, exc.value) from None
            raise
    else:
        study, name = spec, str(getattr(spec, "name", "study"))
    folder = Path(out) if out is not None else _default_out(study, name)
    outcome, written = run_study(
        study, folder, workers=count, scheduler=scheduler, resume=resume,
        progress=sys.stderr if progress is None else progress,
    )  # fmt: skip
    doc = {
        "study": study.name,
        "out": str(folder),
        "executor": outcome.executor,
        "tasks": outcome.total,
        "skipped": outcome.skipped,
        "computed": outcome.computed,
        "failed": outcome.failed,
        "retried": outcome.retried,
        "interrupted": outcome.interrupted,
        "seconds": outcome.seconds,
        **{k: written[k] for k in ("dataset", "table", "figures", "summary")},
    }
    return Study({k: doc[k] for k in SWEEP_KEYS}, outcome=outcome)
