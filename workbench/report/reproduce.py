"""``workbench reproduce``: the paper's case study, from the rod to the report, in one call.

The steps follow the paper: the MIDR(3) model and its minimal realisation
(Section III), the inner loop (Section IV), the three learning-filter designs
(i) H-infinity, (ii) H-infinity with ``|L| <= 20`` and (iii) the proposed
design (38), each solved with both backends (cvxpy and CasADi), and ten trials
of designs (ii) and (iii) against the default plant with the disturbances of
Section V (Figs. 7 and 8). The result is a folder with

``report.html``
    A header (workbench version, date, command, plant, noise, seeds), Figs. 3
    to 8, a table that sets each number the paper states beside the value of
    this run with a verdict, and the rules of the verdicts (the PNG files are
    also in ``figures/``);
``summary.json``
    The same table and header, machine-readable;
``runs/hinf-bounded``, ``runs/proposed``
    The two run folders of the trials (see :mod:`workbench.runfolder`);
``reproduction.json``
    What this reproduction is: its settings, command, state and its own entries.

A reproduction can be run again into its folder: ``resume=True`` continues an
interrupted one (each section is a run folder or a file: the run folders are
continued, the finished files kept), ``force=True`` replaces it (only its own
entries are removed, and they are named first). The designs are computed again
(they are deterministic, and checked against the run folders' records).
"""

from __future__ import annotations

import json
import os
import shutil
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..core import defaults
from ..core.errors import OptionError
from .robust import RobustSectionSettings, robust_rows, robust_section
from .section import SectionSettings, channel_section, laps, section_rows, section_trials
from .verdicts import PAPER, RULES, Row, below_from, verdicts

if TYPE_CHECKING:
    from ..design import DesignResult
    from ..runner.trials import TrialRun

__all__ = ["PAPER", "RULES", "ENTRIES", "Row", "Reproduction", "reproduce", "verdicts"]

#: Design names of the paper's three designs.
DESIGNS = {"i": "hinf", "ii": "hinf-bounded", "iii": "proposed"}

#: The backends every design is solved with.
BACKENDS = ("cvxpy", "casadi")

#: The entries of a reproduction folder that are the reproduction's own (``force``
#: removes those, and nothing else; ``lock.json`` is the folder's lock and stays).
ENTRIES = (
    "report.html", "summary.json", "figures", "runs", "mimo", "robust", "reproduction.json",
)  # fmt: skip

_MANIFEST = "reproduction.json"


@dataclass
class Reproduction:
    """What :func:`reproduce` made.

    Attributes
    ----------
    out : Path
        The folder.
    rows : list of Row
        The comparison table.
    seconds : dict of str to float
        Wall time of each step, s.
    files : dict of str to Path
        Report, summary and figures.
    header : dict of str to str
        Version, date, command, plant, noise, seeds (the report's header).
    """

    out: Path
    rows: list[Row] = field(default_factory=list)
    seconds: dict[str, float] = field(default_factory=dict)
    files: dict[str, Path] = field(default_factory=dict)
    header: dict[str, str] = field(default_factory=dict)

    def summary(self) -> dict[str, object]:
        """The content of ``summary.json``."""
        return {
            "header": self.header,
            "table": [r.as_dict() for r in self.rows],
            "seconds": self.seconds,
            "files": {k: str(v) for k, v in self.files.items()},
        }


def _write_json(path: Path, doc: Mapping[str, object]) -> None:
    from ..core.fsio import replace_file
    from ..core.jsonio import to_jsonable

    replace_file(path, (json.dumps(to_jsonable(doc), indent=2) + "\n").encode())


def _read_manifest(out: Path) -> dict[str, Any]:
    try:
        doc = json.loads((out / _MANIFEST).read_text())
    except (OSError, ValueError):
        return {}
    return doc if isinstance(doc, dict) else {}


def _state(out: Path) -> str:
    """``new``, ``complete`` or ``interrupted`` (an earlier reproduction that did not end)."""
    manifest = _read_manifest(out)
    if manifest.get("status") == "complete" or (not manifest and (out / "summary.json").exists()):
        return "complete"
    if manifest or any((out / name).exists() for name in ENTRIES):
        return "interrupted"
    return "new"


def _own_entries(out: Path) -> list[str]:
    """The reproduction's entries that exist, as a reader is told of them."""
    shown = []
    for name in ENTRIES:
        p = out / name
        if p.is_dir() and not p.is_symlink():
            count = sum(1 for x in p.rglob("*") if x.is_file())
            shown.append(f"{name}/ ({count} files)")
        elif p.exists() or p.is_symlink():
            shown.append(name)
    return shown


def _remove_own(out: Path) -> None:
    for name in ENTRIES:
        p = out / name
        if p.is_dir() and not p.is_symlink():
            shutil.rmtree(p)
        elif p.exists() or p.is_symlink():
            p.unlink()


def _settings(
    plant: str, seed: int, mimo: bool | SectionSettings, robust: bool | RobustSectionSettings
) -> dict[str, object]:
    from dataclasses import asdict, is_dataclass

    def shown(part: object) -> object:
        return asdict(part) if is_dataclass(part) else bool(part)  # type: ignore[arg-type]

    return {"plant": plant, "seed": seed, "mimo": shown(mimo), "robust": shown(robust)}


def _check_same(out: Path, manifest: Mapping[str, Any], settings: Mapping[str, object]) -> None:
    """Refuse to resume with other settings than the folder's reproduction was made with."""
    from ..core.jsonio import to_jsonable

    before = manifest.get("settings")
    if not isinstance(before, dict):
        return  # a reproduction of an earlier version: the run folders check their settings
    now = json.loads(json.dumps(to_jsonable(settings)))
    sections = ("mimo", "robust")
    for key in ("plant", "seed", *sections):
        if key in sections and key not in before and not now.get(key):
            continue  # a reproduction of a version without that section: off
        if before.get(key) != now.get(key):
            shown = before.get(key) if key not in sections else ("on" if before.get(key) else "off")
            raise OptionError(
                key,
                f"as the interrupted reproduction in {out} was made (--resume continues it with "
                f"its options: {key} {shown})",
                now.get(key) if key not in sections else ("on" if now.get(key) else "off"),
            )


def reproduce(
    out: str | os.PathLike[str],
    *,
    plant: str = defaults.PLANT,
    seed: int = defaults.SEED,
    progress: Callable[[str], None] | None = None,
    mimo: bool | SectionSettings = False,
    robust: bool | RobustSectionSettings = False,
    resume: bool = False,
    force: bool = False,
    command: str | None = None,
) -> Reproduction:
    """Reproduce the case study of the paper into the folder ``out``.

    Parameters
    ----------
    out : path-like
        Output folder (made if missing).
    plant : str
        Plant of the trials (see :func:`workbench.plants.make_plant`).
    seed : int
        Seed of the measurement noise.
    progress : callable, optional
        Called with a line of text at every step.
    mimo : bool or SectionSettings
        Also the section of the 4x4 problem
        (:func:`workbench.report.section.channel_section`) into ``out/mimo`` and
        ``report.html`` (opt-in: it adds the 4x4 designs and trials), with these
        sizes (True: the defaults of :class:`~workbench.report.section.SectionSettings`).
    robust : bool or RobustSectionSettings
        Also the robust section (:func:`workbench.report.robust.robust_section`) into
        ``out/robust`` and ``report.html`` (opt-in: it adds the robust design, the held-out
        margins of (ii), (iii) and robust, and trials on rods other than the nominal one),
        with these sizes (True: the defaults of
        :class:`~workbench.report.robust.RobustSectionSettings`).
    resume : bool
        Continue the interrupted reproduction in ``out`` (same settings): its
        complete run folders and finished files are kept, an interrupted run
        folder is continued from its last complete trial.
    force : bool
        Replace the reproduction in ``out``: its own entries (:data:`ENTRIES`)
        are named (through ``progress``) and removed first; nothing else is.
    command : str, optional
        The command line, for the report's header (default: this Python call).

    Returns
    -------
    Reproduction

    Raises
    ------
    OptionError
        ``out``, if it is empty, a file, a folder of other files, holds an earlier
        reproduction and neither ``resume`` nor ``force`` is given, or another run
        is writing to it; ``resume`` for a folder without an interrupted
        reproduction or with other settings; all before any work.
    """
    from ..runfolder import FolderLock, check_out_folder

    say = progress or (lambda _msg: None)
    if resume and force:
        raise OptionError("resume", "not given with --force (one of the two)", True)
    out = check_out_folder(out, "a reproduction folder")
    lock = FolderLock(out, "reproduce")  # one reproduction per folder, before any work
    ended = "failed"
    settings = _settings(plant, seed, mimo, robust)
    manifest = _read_manifest(out)
    try:
        state = _state(out)
        if state != "new" and not (resume or force):
            what = "a finished" if state == "complete" else "an interrupted"
            raise OptionError(
                "out",
                "a folder without an earlier reproduction (--resume continues an interrupted "
                "one, --force replaces it)",
                f"{out} (it holds {what} reproduction)",
            )
        if resume and state != "interrupted":
            raise OptionError(
                "resume",
                "a folder with an interrupted reproduction (--force replaces a finished one)",
                f"{out} ({'a finished reproduction' if state == 'complete' else 'none in it'})",
            )
        if resume:
            _check_same(out, manifest, settings)
        if force and state != "new":
            say(
                f"--force: removing the earlier reproduction in {out}: "
                + ", ".join(_own_entries(out))
            )
            _remove_own(out)
            manifest = {}
        now = time.strftime("%Y-%m-%d %H:%M:%S %z")
        if not resume or not manifest:
            from ..core.version import __version__

            manifest = {
                "kind": "workbench reproduction",
                "workbench": __version__,
                "settings": settings,
                "command": command or _python_call(plant, seed, mimo, robust),
                "started": now,
                "resumed": [],
                "entries": list(ENTRIES),
            }
        else:
            manifest["resumed"] = [*manifest.get("resumed", []), now]
        _write_json(out / _MANIFEST, manifest | {"status": "running"})
        try:
            result = _reproduce(
                out, plant=plant, seed=seed, progress=say, mimo=mimo, robust=robust,
                resume=resume, manifest=manifest,
            )  # fmt: skip
        except KeyboardInterrupt:
            _write_json(out / _MANIFEST, manifest | {"status": "interrupted"})
            raise
        except BaseException:
            _write_json(out / _MANIFEST, manifest | {"status": "failed"})
            raise
        _write_json(out / _MANIFEST, manifest | {"status": "complete"})
        ended = "complete"
        return result
    except KeyboardInterrupt:
        ended = "interrupted"
        raise
    finally:
        lock.release(ended=ended)


def _python_call(plant: str, seed: int, mimo: object, robust: object) -> str:
    return (
        f"workbench.report.reproduce(plant={plant!r}, seed={seed!r}, mimo={bool(mimo)!r}, "
        f"robust={bool(robust)!r}) (Python)"
    )


def _header(
    manifest: Mapping[str, Any],
    config: Mapping[str, Any],
    disturbances: Any,
    threshold: float,
    grid: int,
) -> dict[str, str]:
    """The report's header: what made it, when, and the settings a reader must know."""
    simulated = bool(config.get("plant_simulated", True))
    d = disturbances
    trials = config.get("trials", {})
    samples = config.get("reference", {}).get("samples", "?")
    header = {
        "workbench": str(manifest.get("workbench", "")),
        "date": time.strftime("%Y-%m-%d %H:%M:%S %z"),
        "command": str(manifest.get("command", "")),
        "started": str(manifest.get("started", "")),
        "plant": f"{config.get('plant', '?')}: "
        + ("simulated (not the design model)" if simulated else "measured (a rig)"),
        "noise": f"{d.noise_std:g} K (standard deviation, white, Gaussian) added to the "
        "measured output"
        if simulated
        else "the sensors' own (a measured plant gets no added noise)",
        "seeds": f"noise seed {d.seed} (the noise of trial k depends on the seed and k only); "
        "the designs draw no random numbers",
        "disturbances": f"Qdot_{d.segment} = {d.heat_flow:g} W from trial {d.from_trial} "
        f"(rising at {d.start:g} s over {d.ramp:g} s); ambient rise {d.ambient_rise:g} K "
        "over the run",
        "trials": f"{trials.get('trials', '?')} of {samples} samples, T_s = "
        f"{config.get('sample_time', 1.0):g} s, RMS threshold {threshold:g} K",
        "designs": f"(38) on {grid} frequencies in [0, pi], with cvxpy and CasADi "
        "(the figures and the trials use the cvxpy designs)",
    }
    if manifest.get("resumed"):
        header["resumed"] = ", ".join(manifest["resumed"])
    return header


def _designs(loop: Any, say: Callable[[str], None]) -> tuple[dict, dict]:
    from ..design import DesignProblem, DesignSettings, solve

    designs: dict[str, dict[str, DesignResult]] = {}
    problems = {}
    for tag, method in DESIGNS.items():
        problems[tag] = DesignProblem.from_loop(loop, DesignSettings(method=method))
        for backend in BACKENDS:
            say(f"design ({tag}) {method} with {backend}")
            res = solve(problems[tag], backend)
            if not res.success:
                raise RuntimeError(f"design ({tag}) with {backend} failed: {res.status}")
            designs.setdefault(tag, {})[backend] = res
    return designs, problems


def _reproduce(
    out: Path,
    *,
    plant: str,
    seed: int,
    progress: Callable[[str], None],
    mimo: bool | SectionSettings,
    robust: bool | RobustSectionSettings,
    resume: bool,
    manifest: Mapping[str, Any],
) -> Reproduction:
    from ..control.innerloop import InnerLoop
    from ..model.analysis import design_model
    from ..runner.trials import TrialSettings
    from ..signals.disturbances import Disturbances, DisturbanceSettings
    from ..signals.reference import default_reference

    say = progress
    figures = out / "figures"
    try:
        figures.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OptionError("out", "a folder that can be made", f"{out} ({exc})") from None
    result = Reproduction(out)
    lap = laps(result.seconds)

    # -- Section III: model -------------------------------------------------------
    say("model: MIDR(3), minimal realisation, ZOH discretisation")
    model = design_model()
    lap("model")
    # -- Section IV: inner loop ------------------------------------------------------
    say("inner loop: LQR, observer, feedforward")
    loop = InnerLoop.design(model)
    pwy_cut = float(np.abs(loop.Pwy(2 * np.pi * defaults.QFILTER_CUTOFF_HZ))[0])
    lap("inner loop")
    # -- designs (i), (ii), (iii), both backends --------------------------------------
    designs, problems = _designs(loop, say)
    lap("designs")
    # -- Section V: trials of (ii) and (iii) ---------------------------------------------
    reference = default_reference()
    disturbances = DisturbanceSettings(seed=seed)
    runs: dict[str, TrialRun] = {}
    for tag in ("ii", "iii"):
        method = DESIGNS[tag]
        res = designs[tag]["cvxpy"]
        say(f"trials: design ({tag}) {method}, {defaults.TRIALS} trials on plant {plant}")

        def tick(trial, total, tag=tag):
            say(f"  ({tag}) trial {trial.k}/{total}: RMS {trial.rms:.4f} K")

        runs[tag] = section_trials(
            out / "runs" / method,
            plant,
            (loop, problems[tag].qfilter, res.learning_filter, reference, disturbances,
             TrialSettings()),
            {
                "config": {"command": "reproduce", "design": method, "backend": "cvxpy"},
                "designs": {f"{method}/{b}": designs[tag][b].as_dict() for b in BACKENDS},
                "progress": tick,
            },
            resume,
            say,
        )  # fmt: skip
    lap("trials")
    config = json.loads((out / "runs" / DESIGNS["iii"] / "config.json").read_text())
    threshold = runs["iii"].settings.threshold
    grid = problems["iii"].settings.grid
    result.header = _header(manifest, config, disturbances, threshold, grid)
    result.rows = _rows(model, loop, pwy_cut, designs, runs, config, disturbances, grid)
    sections, mimo_files, failure = _mimo_part(out, result, plant, seed, mimo, resume, say)
    if mimo:
        lap("mimo")
    protocol = (reference, disturbances, runs["iii"].settings)
    more, robust_files, robust_failure = _robust_part(
        out, result, loop, problems, designs, protocol, robust, resume, say
    )
    named = [w for w, part in (("MIMO", sections), ("robust", more)) if part]
    sections += more
    failure = failure or robust_failure
    if robust:
        lap("robust")
    # -- figures and report ------------------------------------------------------------------
    from . import html as report

    say("report: figures 3 to 8, table" + "".join(f", {w} section" for w in named))
    dist = Disturbances(
        disturbances, defaults.TRIALS, reference.samples, reference.sample_time, model.rod.segments
    )
    result.files = report.write_report(
        out,
        loop=loop,
        qfilter=problems["iii"].qfilter,
        learning={tag: designs[tag]["cvxpy"].learning_filter for tag in DESIGNS},
        reference=reference,
        disturbance=dist.heat_flow_profile(),
        rms={tag: runs[tag].metric("rms") for tag in ("ii", "iii")},
        rms_measured={tag: runs[tag].metric("rms_measured") for tag in ("ii", "iii")},
        rows=[r.as_dict() for r in result.rows],
        plant=plant,
        disturbances=disturbances,
        threshold=threshold,
        bound=problems["ii"].settings.g,
        sections=sections,
        header=result.header,
        rules=RULES,
        simulated=bool(config.get("plant_simulated", True)),
        keep=resume,
    )
    lap("report")
    result.files.update(mimo_files)
    result.files.update(robust_files)
    result.seconds["total"] = sum(result.seconds.values())
    result.files["summary"] = out / "summary.json"
    _write_json(out / "summary.json", result.summary())
    if failure is not None:
        raise failure
    return result


def _mimo_part(
    out: Path,
    result: Reproduction,
    plant: str,
    seed: int,
    mimo: bool | SectionSettings,
    resume: bool,
    say: Callable[[str], None],
) -> tuple[list[str], dict[str, Path], BaseException | None]:
    """The MIMO section (if asked for): its HTML, its files, and what stopped it (to be raised
    once the paper's part is reported)."""
    if not mimo:
        return [], {}, None
    settings = mimo if isinstance(mimo, SectionSettings) else SectionSettings()
    try:
        section = channel_section(
            out / "mimo", plant=plant, seed=seed, settings=settings, progress=say, resume=resume
        )
    except BaseException as exc:  # the paper's part is reported all the same, then raised
        return [], {}, exc
    result.rows.extend(section_rows(section))
    files = {"mimo": out / "mimo" / "note.md", "mimo_run": Path(str(section["run_dir"]))}
    return [(out / "mimo" / "section.html").read_text()], files, None


def _robust_part(
    out: Path,
    result: Reproduction,
    loop: Any,
    problems: Mapping[str, Any],
    designs: Mapping[str, Mapping[str, DesignResult]],
    protocol: tuple[Any, Any, Any],
    robust: bool | RobustSectionSettings,
    resume: bool,
    say: Callable[[str], None],
) -> tuple[list[str], dict[str, Path], BaseException | None]:
    """The robust section (if asked for): its HTML, its files, and what stopped it (to be
    raised once the paper's part is reported)."""
    if not robust:
        return [], {}, None
    settings = robust if isinstance(robust, RobustSectionSettings) else RobustSectionSettings()
    chosen = {DESIGNS[t]: (problems[t], designs[t]["cvxpy"].l) for t in ("ii", "iii")}
    try:
        section = robust_section(
            out / "robust", loop=loop, designs=chosen, trials=protocol, settings=settings,
            progress=say, resume=resume,
        )  # fmt: skip
    except BaseException as exc:  # the paper's part is reported all the same, then raised
        return [], {}, exc
    result.rows.extend(robust_rows(section))
    files = {"robust": out / "robust" / "robust.json"}
    return [(out / "robust" / "section.html").read_text()], files, None


def _rows(
    model: Any,
    loop: Any,
    pwy_cut: float,
    designs: Mapping[str, Mapping[str, DesignResult]],
    runs: Mapping[str, TrialRun],
    config: Mapping[str, Any],
    disturbances: Any,
    grid: int,
) -> list[Row]:
    """The comparison table: the paper's numbers with verdicts, then what it does not state."""

    def backends(tag: str, attr: str) -> dict[str, float]:
        return {b: float(getattr(designs[tag][b], attr)) for b in BACKENDS}

    zeros = model.zeros
    iii = runs["iii"]
    threshold = iii.settings.threshold
    measured = iii.metric("rms_measured")
    first_measured = next((k for k, v in enumerate(measured, 1) if v < threshold), None)
    values: dict[str, object] = {
        "full_states": int(model.full_lti.nstates),
        "minimal_states": int(model.continuous_lti.nstates),
        "cancelled": len(model.minimal.cancelled),
        "zeros": {"count": int(zeros.size), "values": [complex(z) for z in zeros]},
        "rhp_zero": [float(z.real) for z in model.rhp_zeros],
        "relative_degree": int(model.discrete_relative_degree),
        "N": float(loop.N[0, 0]),
        "closed_loop_states": int(loop.closed_loop.nstates),
        "pwy_at_cutoff": pwy_cut,
        "hinf_i": backends("i", "hinf"),
        "hinf_ii": backends("ii", "hinf"),
        "hinf_iii": backends("iii", "hinf"),
        "max_L_ii": backends("ii", "max_abs_L"),
        "max_L_iii": backends("iii", "max_abs_L"),
        "trials_iii": first_measured,
    }
    certificates = {
        tag: {b: (designs[tag][b].dual_bound, designs[tag][b].hinf_exact) for b in BACKENDS}
        for tag in DESIGNS
    }
    trials = {
        "measured": measured.tolist(),
        "threshold": threshold,
        "noise": disturbances.noise_std,
        "plant": config.get("plant", "?"),
        "simulated": bool(config.get("plant_simulated", True)),
    }
    verdict = verdicts(values, certificates, trials=trials, grid=grid)
    rows = [
        Row(key, quantity, paper, values[key], unit, source, verdict[key])
        for key, (quantity, paper, unit, source) in PAPER.items()
    ]
    simulated = bool(config.get("plant_simulated", True))
    true_what = (
        "the true (noise-free) error of the simulation; no rig can measure it"
        if simulated
        else "a measured plant has no true error"
    )
    extra: list[tuple[str, str, object, str, str]] = [
        (
            "trials_iii_true",
            f"trials until the true RMS < {threshold:g} K, design (iii)",
            iii.trials_to_threshold,
            "1",
            f"not stated in the paper: {true_what}; " + below_from(iii.metric("rms"), threshold),
        ),
        (
            "trials_ii",
            f"trials until the true RMS < {runs['ii'].settings.threshold:g} K, design (ii)",
            runs["ii"].trials_to_threshold,
            "1",
            "not stated in the paper: " + below_from(runs["ii"].metric("rms"), threshold),
        ),
        (
            "rms_iii_trial_10_over_1",
            f"true RMS(trial {iii.settings.trials}) / RMS(trial 1), design (iii)",
            iii.metric("rms")[-1] / iii.metric("rms")[0],
            "1",
            "not stated in the paper",
        ),
    ]
    for tag in DESIGNS:
        extra.append(
            (
                f"hinf_exact_{tag}",
                f"H-inf norm |Q(1-P L)| over all frequencies (exact), design ({tag})",
                {b: designs[tag][b].hinf_exact for b in BACKENDS},
                "1",
                "not stated in the paper: the exact supremum over [0, pi] (not a grid), "
                "at least the grid's maximum above",
            )
        )
    for key, quantity, value, unit, why in extra:
        rows.append(Row(key, quantity, None, value, unit, "not stated", why))
    return rows
