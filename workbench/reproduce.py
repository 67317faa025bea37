"""``workbench reproduce``: the paper's case study, from the rod to the report, in one call.

The steps follow the paper: the MIDR(3) model and its minimal realisation
(Section III), the inner loop (Section IV), the three learning-filter designs
(i) H-infinity, (ii) H-infinity with ``|L| <= 20`` and (iii) the proposed
design (38), each solved with both backends (cvxpy and CasADi), and ten trials
of designs (ii) and (iii) against the default plant with the disturbances of
Section V (Figs. 7 and 8). The result is a folder with

``report.html``
    Figs. 3 to 8 and a table that sets each number the paper states beside
    the value of this run (the PNG files are also in ``figures/``);
``summary.json``
    The same table, machine-readable;
``runs/hinf-bounded``, ``runs/proposed``
    The two run folders of the trials (see :mod:`workbench.runstore`).
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from . import defaults
from .errors import OptionError

if TYPE_CHECKING:
    from .design import DesignResult
    from .mimo.section import SectionSettings

__all__ = ["PAPER", "Row", "Reproduction", "reproduce", "verdicts"]

#: The numbers the paper states: key -> (quantity, value, unit, where).
PAPER: dict[str, tuple[str, object, str, str]] = {
    "full_states": ("states of the MIDR(3) model (13)", 13, "1", "Sec. III"),
    "minimal_states": ("states of the minimal realisation (14)", 10, "1", "Sec. III"),
    "cancelled": ("cancelled stable pole-zero pairs", 3, "1", "Sec. III"),
    "zeros": ("zeros of the minimal model", 9, "1", "Sec. III"),
    "rhp_zero": ("right-half-plane zero", 0.1011, "1/s", "Sec. III"),
    "relative_degree": ("relative degree of the discrete model", 1, "1", "Sec. III"),
    "N": ("static feedforward gain N", 4.8575, "W/K", "Sec. V"),
    "closed_loop_states": ("order of the inner closed loop (21)", 21, "1", "Sec. V"),
    "pwy_at_cutoff": ("|P_wy| at the Q cutoff 0.02 Hz", 0.03, "1", "Sec. V (approx.)"),
    "hinf_i": ("H-inf norm |Q(1-P L)|, design (i)", 0.093, "1", "Sec. V, Fig. 5"),
    "hinf_ii": ("H-inf norm |Q(1-P L)|, design (ii)", 0.869, "1", "Sec. V, Fig. 6"),
    "hinf_iii": ("H-inf norm |Q(1-P L)|, design (iii)", 0.931, "1", "Sec. V, Fig. 6"),
    "max_L_ii": ("max |L|, design (ii)", 20.0, "1", "(39), g = 20"),
    "max_L_iii": ("max |L|, design (iii)", 20.0, "1", "(38), g = 20"),
    "trials_iii": (
        "trials until RMS < 0.1 K, design (iii)",
        3,
        "1",
        "Sec. V (experiment; reference only plotted in Fig. 7)",
    ),
}

#: How close a run value must be to the paper's to agree: the paper's last digit (absolute),
#: or a relative share for the value the paper reads off a figure ("approximately 0.03").
AGREE_ABS = {"rhp_zero": 5e-5, "N": 5e-5, "hinf_ii": 5e-4, "hinf_iii": 5e-4}
AGREE_REL = {"pwy_at_cutoff": 0.25}


def _close(key: str, paper: float, value: float) -> bool:
    if key in AGREE_REL:
        return abs(value - paper) <= AGREE_REL[key] * abs(paper)
    return abs(value - paper) <= AGREE_ABS.get(key, 0.0)


def verdicts(
    values: dict[str, object], certificates: dict[str, dict[str, tuple[float, float | None]]]
) -> dict[str, str]:
    """What each comparison of :data:`PAPER` with a run means, as a line of text.

    Parameters
    ----------
    values : dict
        This run's values, by key of :data:`PAPER` (per backend a dict where the
        designs differ by backend).
    certificates : dict
        Per design tag (``i``, ``ii``, ``iii``) and backend: ``(dual bound,
        H-infinity norm over all frequencies)`` of the design.

    Returns
    -------
    dict of str to str
        ``agrees ...``, ``improves on the paper ...`` or ``differs ...`` per key.
    """
    out: dict[str, str] = {}
    for key, (_, paper, _, _) in PAPER.items():
        run = values.get(key)
        if run is None and key == "trials_iii":
            out[key] = "differs: the simulated RMS error never fell below the threshold"
            continue
        if run is None:
            out[key] = "not computed in this run"
            continue
        if key == "trials_iii":
            out[key] = (
                f"differs, and may: the paper's {paper} trials to the threshold are its rig "
                f"experiment (Sec. V); this run's {run} come from a simulation of the "
                "reproduction's plant, with its own noise and disturbances"
            )
            continue
        if key.startswith("max_L"):
            worst: Any = max(run.values()) if isinstance(run, dict) else run
            ok = float(worst) <= float(paper) * (1 + 1e-6)  # type: ignore[arg-type]
            out[key] = (
                f"agrees: the paper states the bound g = {paper:g}, which holds "
                f"(largest max |L| {float(worst):.4f})"
                if ok
                else f"differs: max |L| {float(worst):.4f} breaks the bound g = {paper:g}"
            )
            continue
        if key.startswith("hinf_"):
            tag = key.split("_")[1]
            per: dict[str, Any] = run if isinstance(run, dict) else {"run": run}
            cert = certificates.get(tag, {})
            best = min(per, key=lambda b: float(per[b]))
            value = float(per[best])
            bound, exact = cert.get(best, (None, None))
            extra = []
            if bound is not None:
                extra.append(f"certified lower bound {bound:.4f} on this grid")
            if exact is not None:
                extra.append(f"{exact:.4f} over all frequencies")
            detail = f" ({', '.join(extra)})" if extra else ""
            if all(_close(key, float(paper), float(v)) for v in per.values()):  # type: ignore[arg-type]
                out[key] = f"agrees: {value:.4f} against {paper}{detail}"
            elif value < float(paper):  # type: ignore[arg-type]
                out[key] = (
                    f"improves on the paper: {value:.4f} against the paper's {paper}{detail}; "
                    "no 10-tap L does better on the paper's grid than the certified bound"
                )
            else:
                out[key] = f"differs: {value:.4f} against {paper}{detail}"
            continue
        if isinstance(paper, int) and not isinstance(paper, bool):
            count = run["count"] if isinstance(run, dict) else run
            out[key] = f"agrees: {count}" if count == paper else f"differs: {count} against {paper}"
            continue
        nums = run if isinstance(run, list) else [run]
        ok = len(nums) == 1 and _close(key, float(paper), float(nums[0]))  # type: ignore[arg-type]
        shown = ", ".join(f"{float(v):.4g}" for v in nums)  # type: ignore[arg-type]
        if ok and key in AGREE_REL:
            out[key] = f"agrees within the paper's reading of its figure: {shown} against ~{paper}"
        elif ok:
            out[key] = f"agrees: {shown} against {paper}"
        else:
            out[key] = f"differs: {shown} against {paper}"
    return out


#: Design names of the paper's three designs.
DESIGNS = {"i": "hinf", "ii": "hinf-bounded", "iii": "proposed"}

#: The backends every design is solved with.
BACKENDS = ("cvxpy", "casadi")


@dataclass(frozen=True)
class Row:
    """One line of the comparison table.

    Attributes
    ----------
    key : str
        Identifier (a key of :data:`PAPER`).
    quantity : str
        What it is.
    paper : object
        The paper's value.
    run : object
        This run's value (per backend where the designs differ by backend).
    unit : str
        Unit.
    source : str
        Where the paper states it.
    verdict : str
        What the comparison means: it agrees, improves on the paper, or
        differs (and why); see :func:`verdicts`.
    """

    key: str
    quantity: str
    paper: object
    run: object
    unit: str
    source: str
    verdict: str = ""

    def as_dict(self) -> dict[str, object]:
        """The row as plain values."""
        return {
            "key": self.key,
            "quantity": self.quantity,
            "paper": self.paper,
            "this_run": self.run,
            "unit": self.unit,
            "source": self.source,
            "verdict": self.verdict,
        }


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
    """

    out: Path
    rows: list[Row] = field(default_factory=list)
    seconds: dict[str, float] = field(default_factory=dict)
    files: dict[str, Path] = field(default_factory=dict)

    def summary(self) -> dict[str, object]:
        """The content of ``summary.json``."""
        return {
            "table": [r.as_dict() for r in self.rows],
            "seconds": self.seconds,
            "files": {k: str(v) for k, v in self.files.items()},
        }


def reproduce(
    out: str | os.PathLike[str],
    *,
    plant: str = defaults.PLANT,
    seed: int = defaults.SEED,
    progress: Callable[[str], None] | None = None,
    mimo: bool | SectionSettings = False,
) -> Reproduction:
    """Reproduce the case study of the paper into the folder ``out``.

    Parameters
    ----------
    out : path-like
        Output folder (made; must not hold an earlier reproduction).
    plant : str
        Plant of the trials (see :func:`workbench.plants.make_plant`).
    seed : int
        Seed of the measurement noise.
    progress : callable, optional
        Called with a line of text at every step.
    mimo : bool or SectionSettings
        Also the MIMO section (:func:`workbench.mimo.section.mimo_section`) into
        ``out/mimo`` and ``report.html`` (opt-in: it adds the 4x4 designs and
        trials), with these sizes (True: the defaults of
        :class:`~workbench.mimo.section.SectionSettings`).

    Returns
    -------
    Reproduction

    Raises
    ------
    OptionError
        ``out``, if it is empty, a file, a folder of other files, holds an earlier
        reproduction or another run is writing to it (before any work).
    """
    from .runstore import FolderLock, check_out_folder

    out = check_out_folder(out, "a reproduction folder")
    lock = FolderLock(out, "reproduce")  # one reproduction per folder, before any work
    ended = "failed"
    try:
        if (out / "summary.json").exists() or (out / "runs").exists():
            raise OptionError("out", "a folder without an earlier reproduction in it", str(out))
        result = _reproduce(out, plant=plant, seed=seed, progress=progress, mimo=mimo)
        ended = "complete"
        return result
    except KeyboardInterrupt:
        ended = "interrupted"
        raise
    finally:
        lock.release(ended=ended)


def _reproduce(
    out: Path,
    *,
    plant: str,
    seed: int,
    progress: Callable[[str], None] | None,
    mimo: bool | SectionSettings = False,
) -> Reproduction:
    from . import report
    from .analysis import design_model
    from .design import DesignProblem, DesignSettings, solve
    from .disturbances import Disturbances, DisturbanceSettings
    from .innerloop import InnerLoop
    from .plants import make_plant
    from .reference import default_reference
    from .trials import TrialSettings, run_to_folder

    say = progress or (lambda _msg: None)
    figures = out / "figures"
    try:
        figures.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OptionError("out", "a folder that can be made", f"{out} ({exc})") from None
    result = Reproduction(out)
    clock = time.perf_counter()

    def lap(step: str) -> None:
        nonlocal clock
        now = time.perf_counter()
        result.seconds[step] = now - clock
        clock = now

    # -- Section III: model -------------------------------------------------------
    say("model: MIDR(3), minimal realisation, ZOH discretisation")
    model = design_model()
    zeros = model.zeros
    rhp = model.rhp_zeros
    lap("model")
    # -- Section IV: inner loop ------------------------------------------------------
    say("inner loop: LQR, observer, feedforward")
    loop = InnerLoop.design(model)
    cutoff = defaults.QFILTER_CUTOFF_HZ
    pwy_cut = float(np.abs(loop.Pwy(2 * np.pi * cutoff))[0])
    lap("inner loop")
    # -- designs (i), (ii), (iii), both backends --------------------------------------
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
    lap("designs")
    # -- Section V: trials of (ii) and (iii) ---------------------------------------------
    reference = default_reference()
    disturbances = DisturbanceSettings(seed=seed)
    runs = {}
    for tag in ("ii", "iii"):
        method = DESIGNS[tag]
        res = designs[tag]["cvxpy"]
        say(f"trials: design ({tag}) {method}, {defaults.TRIALS} trials on plant {plant}")

        def tick(trial, total, tag=tag):
            say(f"  ({tag}) trial {trial.k}/{total}: RMS {trial.rms:.4f} K")

        runs[tag] = run_to_folder(
            out / "runs" / method,
            make_plant(plant),
            loop,
            problems[tag].qfilter,
            res.learning_filter,
            reference,
            disturbances,
            TrialSettings(),
            config={"command": "reproduce", "design": method, "backend": "cvxpy"},
            designs={f"{method}/{b}": designs[tag][b].as_dict() for b in BACKENDS},
            progress=tick,
        )
    lap("trials")

    # -- the table ------------------------------------------------------------------------
    def backends(tag: str, attr: str) -> dict[str, float]:
        return {b: float(getattr(designs[tag][b], attr)) for b in BACKENDS}

    values: dict[str, object] = {
        "full_states": int(model.full_lti.nstates),
        "minimal_states": int(model.continuous_lti.nstates),
        "cancelled": len(model.minimal.cancelled),
        "zeros": {"count": int(zeros.size), "values": [complex(z) for z in zeros]},
        "rhp_zero": [float(z.real) for z in rhp],
        "relative_degree": int(model.discrete_relative_degree),
        "N": float(loop.N),
        "closed_loop_states": int(loop.closed_loop.nstates),
        "pwy_at_cutoff": pwy_cut,
        "hinf_i": backends("i", "hinf"),
        "hinf_ii": backends("ii", "hinf"),
        "hinf_iii": backends("iii", "hinf"),
        "max_L_ii": backends("ii", "max_abs_L"),
        "max_L_iii": backends("iii", "max_abs_L"),
        "trials_iii": runs["iii"].trials_to_threshold,
    }
    certificates = {
        tag: {b: (designs[tag][b].dual_bound, designs[tag][b].hinf_exact) for b in BACKENDS}
        for tag in DESIGNS
    }
    verdict = verdicts(values, certificates)  # type: ignore[arg-type]
    for key, (quantity, paper, unit, source) in PAPER.items():
        result.rows.append(Row(key, quantity, paper, values[key], unit, source, verdict[key]))
    extra = {
        "trials_ii": (
            f"trials until RMS < {runs['ii'].settings.threshold:g} K, design (ii)",
            runs["ii"].trials_to_threshold,
        ),
        "rms_iii_trial_10_over_1": (
            f"RMS(trial {runs['iii'].settings.trials}) / RMS(trial 1), design (iii)",
            runs["iii"].metric("rms")[-1] / runs["iii"].metric("rms")[0],
        ),
    }
    for tag in DESIGNS:
        extra[f"hinf_exact_{tag}"] = (
            f"H-inf norm |Q(1-P L)| over all frequencies, design ({tag})",
            {b: designs[tag][b].hinf_exact for b in BACKENDS},
        )
    for key, (quantity, value) in extra.items():
        why = "not stated in the paper"
        if key.startswith("hinf_exact"):
            why += ": the exact supremum, at least the grid's maximum above"
        result.rows.append(Row(key, quantity, None, value, "1", "not stated", why))
    sections: list[str] = []
    mimo_files: dict[str, Path] = {}
    failure: BaseException | None = None
    if mimo:
        from .mimo.section import SectionSettings, mimo_section

        settings = mimo if isinstance(mimo, SectionSettings) else SectionSettings()
        try:
            section = mimo_section(
                out / "mimo", plant=plant, seed=seed, settings=settings, progress=say
            )
        except BaseException as exc:  # the paper's part is reported all the same, then raised
            failure = exc
        else:
            result.rows.extend(_mimo_rows(section))
            sections.append((out / "mimo" / "section.html").read_text())
            mimo_files = {
                "mimo": out / "mimo" / "note.md",
                "mimo_run": Path(str(section["run_dir"])),
            }
        lap("mimo")
    # -- figures and report ------------------------------------------------------------------
    say("report: figures 3 to 8, table" + (", MIMO section" if sections else ""))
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
        threshold=runs["iii"].settings.threshold,
        bound=problems["ii"].settings.g,
        sections=sections,
    )
    lap("report")
    result.files.update(mimo_files)
    result.seconds["total"] = sum(result.seconds.values())
    from .jsonio import to_jsonable

    (out / "summary.json").write_text(json.dumps(to_jsonable(result.summary()), indent=2) + "\n")
    result.files["summary"] = out / "summary.json"
    if failure is not None:
        raise failure
    return result


def _mimo_rows(n: dict[str, Any]) -> list[Row]:
    """The rows of the table that the MIMO section adds (not stated in the paper)."""
    why = "beyond the paper (issue 12)"
    designs, base = n["designs"], n["decentralised"]
    rms = np.asarray(n["rms"])
    k = len(rms)
    converged = bool(np.all(rms[-1] < rms[0] / 5))
    return [
        Row(
            "mimo_hinf",
            "4x4 design (iii): max sigma Q(I-PL), dense grid",
            None,
            {b: d["hinf_dense"] for b, d in designs.items()},
            "1",
            why,
            "below 1: monotonic convergence (largest singular value)"
            if all(d["hinf_dense"] < 1 for d in designs.values())
            else "not below 1 on every backend",
        ),
        Row(
            "mimo_hinf_decentralised",
            "decentralised (4 SISO designs): max sigma Q(I-PL), coupled plant, dense grid",
            None,
            base["hinf_coupled"],
            "1",
            why,
            f"the cost of ignoring the coupling: "
            f"{base['hinf_coupled'] - designs[next(iter(designs))]['hinf_dense']:+.2g}",
        ),
        Row(
            "mimo_rms_first",
            "4x4 trials: RMS per channel, trial 1",
            None,
            rms[0].tolist(),
            "K",
            why,
            "",
        ),
        Row(
            "mimo_rms_last",
            f"4x4 trials: RMS per channel, trial {k}",
            None,
            rms[-1].tolist(),
            "K",
            why,
            f"every channel below a fifth of trial 1: {'yes' if converged else 'no'}",
        ),
    ]
