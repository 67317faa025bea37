"""The robust section of the report (``workbench reproduce --robust``, issue 22).

The robust design (:func:`workbench.sweep.robust.robust_design` over the default
uncertainty, :data:`~workbench.sweep.uncertainty.DEFAULT_UNCERTAINTY`: alpha, lambda,
c_p and rho within +-20 %) with each backend, beside the report's designs (ii) and
(iii), on the same held-out rods (the sweep engine's draws of the spec, a seed
independent of the design's): the margin ``sup_w |Q (1 - P L)|`` of each design on
every rod (:func:`~workbench.sweep.robust.held_out_check`), and the report's trials
(its reference, noise, disturbance and drift) on the ``pde`` plant of the first rods
(:func:`~workbench.sweep.robustcompare.rod_trials`). Into its folder go
``figures/margin_histogram.png``, ``figures/rms_envelope.png``, ``robust.json`` and
``section.html`` (the fragment ``report.html`` embeds); a section with both files is a
finished one (``resume`` keeps it).
"""

from __future__ import annotations

import html
import json
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..core import defaults
from ..core.errors import check_int
from ..core.jsonio import to_jsonable
from ..sweep.robust import (
    DEFAULT_UNCERTAINTY,
    RobustSettings,
    held_out_check,
    parse_uncertainty,
    robust_design,
)
from ..sweep.robustcompare import NAMES, comparison_figures, rod_trials, trial_summary
from .html import embed, table
from .section import check_backends, laps
from .verdicts import Row

__all__ = ["RobustSectionSettings", "robust_section", "robust_rows", "TABLE_COLUMNS"]


@dataclass(frozen=True)
class RobustSectionSettings:
    """Size of the robust section.

    Parameters
    ----------
    rods : int
        Held-out rods of the margins (1 to
        :data:`~workbench.core.defaults.ROBUST_HELD_OUT`, the default uncertainty's draws).
    trial_rods : int
        Of those, the first rods with the report's trials on ``pde`` (1 to ``rods``).
    backends : tuple of str
        The backends of the robust design (the first one's L is measured).

    Raises
    ------
    OptionError
        For a value out of its range, named as above.
    """

    rods: int = defaults.ROBUST_SECTION_RODS
    trial_rods: int = defaults.ROBUST_SECTION_TRIAL_RODS
    backends: tuple[str, ...] = ("cvxpy", "casadi")

    def __post_init__(self) -> None:
        check_int("rods", self.rods, 1, defaults.ROBUST_HELD_OUT)
        check_int("trial_rods", self.trial_rods, 1, self.rods)
        object.__setattr__(self, "backends", check_backends(self.backends))


#: The columns of the section's table.
TABLE_COLUMNS = (
    "design",
    "rods converging monotonically (margin < 1)",
    "largest margin",
    "rods below the threshold by the last trial",
    "median trials to the threshold",
)


def robust_section(
    out: str | Path,
    *,
    loop: Any,
    designs: Mapping[str, tuple[Any, Any]],
    trials: tuple[Any, Any, Any],
    settings: RobustSectionSettings | None = None,
    progress: Callable[[str], None] | None = None,
    resume: bool = False,
) -> dict[str, object]:
    """Write the robust section into ``out`` (made); return its numbers.

    Parameters
    ----------
    out : path-like
        Folder of the section: ``figures/``, ``robust.json``, ``section.html``.
    loop : InnerLoop
        The nominal inner loop (of the report's designs).
    designs : mapping of str to (DesignProblem, numpy.ndarray)
        The report's designs ``hinf-bounded`` and ``proposed``: problem and taps of L.
    trials : (Reference, DisturbanceSettings, TrialSettings)
        The report's protocol of the trials (reference, noise and disturbances, K and W;
        number of trials and the RMS threshold, K).
    settings : RobustSectionSettings, optional
        Sizes.
    progress : callable, optional
        Called with a line of text at every step.
    resume : bool
        Keep a finished section (``robust.json`` and ``section.html`` written); otherwise
        it is computed again.

    Returns
    -------
    dict
        Settings, the robust design of each backend, per design the held-out margins and
        what the trials show, the figures and the times.
    """
    from ..core.fsio import replace_file

    st = settings or RobustSectionSettings()
    say = progress or (lambda _m: None)
    out = Path(out)
    if resume and all((out / n).is_file() for n in ("robust.json", "section.html")):
        say(f"robust: the section in {out} is finished, kept")
        return json.loads((out / "robust.json").read_text())
    (out / "figures").mkdir(parents=True, exist_ok=True)
    seconds: dict[str, float] = {}
    lap = laps(seconds)
    u = parse_uncertainty(DEFAULT_UNCERTAINTY, "default uncertainty")
    made = {}
    for backend in st.backends:
        say(f"robust: design with {backend} over the box {u.study.name} ({u.dim} parameters)")
        made[backend] = robust_design(
            u, loop=loop, backend=backend, certify=False, progress=lambda s: say(f"  {s}")
        )
        if not made[backend].result.success or made[backend].result.l is None:
            raise RuntimeError(
                f"robust design with {backend} failed: {made[backend].result.status}"
            )
    lap("design")
    first = made[st.backends[0]]
    chosen: dict[str, tuple[Any, Any]] = {**designs, "robust": (first.problem, first.result.l)}
    chosen = {name: chosen[name] for name in NAMES}
    margins, held = {}, {}
    check = RobustSettings(held_out=st.rods)
    for name, (problem, taps) in chosen.items():
        h = held_out_check(u, loop, problem, taps, check)
        margins[name], held[name] = h.margins, h
        say(f"robust: held-out {NAMES[name]}: {h.converge} of {h.draws} rods converge "
            f"monotonically, largest margin {h.max_margin:.4f}")  # fmt: skip
    lap("held-out")
    reference, disturbances, trial_settings = trials
    values = u.held_out()[: st.trial_rods]
    rms = {}
    for name, (problem, taps) in chosen.items():
        learning = problem.learning_filter(taps)
        rows = []
        for i, v in enumerate(values, start=1):
            rows.append(rod_trials(
                loop, problem.qfilter, learning, u.rod_at(v), reference, disturbances,
                trial_settings, say=say,
            ))  # fmt: skip
            say(f"  robust trials {NAMES[name]}: rod {i}/{len(values)} on pde, RMS of trial "
                f"{trial_settings.trials} {rows[-1][-1]:.4f} K")  # fmt: skip
        rms[name] = np.array(rows)
    lap("trials")
    threshold = float(trial_settings.threshold)
    files = comparison_figures(out / "figures", margins, rms, threshold)
    numbers = _numbers(st, u, made, held, rms, threshold)
    numbers |= {"figures": {k: str(v) for k, v in files.items()}, "seconds": seconds}
    # the page last: a section with both files is a finished one (``resume`` keeps it)
    replace_file(out / "robust.json", (json.dumps(to_jsonable(numbers), indent=2) + "\n").encode())
    replace_file(out / "section.html", section_html(numbers, files).encode())
    return numbers


def _numbers(
    st: RobustSectionSettings,
    u: Any,
    made: Mapping[str, Any],
    held: Mapping[str, Any],
    rms: Mapping[str, np.ndarray],
    threshold: float,
) -> dict[str, object]:
    """What ``robust.json`` holds (but its figures and times)."""
    return {
        "settings": {
            "rods": st.rods,
            "trial_rods": st.trial_rods,
            "backends": list(st.backends),
            "uncertainty": u.study.name,
            "held_out_seed": u.seed,
            "design_seed": defaults.ROBUST_SEED,
            "threshold": threshold,
        },
        "robust": {
            b: {
                "scenarios": len(d.scenarios),
                "rounds": d.rounds,
                "converged": d.converged,
                "worst_rod": u.describe(d.worst),
                "worst_margin": d.worst_margin,
                "gamma": d.result.hinf,
                "objective": d.result.objective,
                "dual_bound": d.result.dual_bound,
                "seconds": d.seconds,
            }
            for b, d in made.items()
        },
        "designs": {
            name: {
                "rods": h.draws,
                "converge": h.converge,
                "max_margin": h.max_margin,
                "worst_rod": h.worst_rod,
                "margins": h.margins,
                "rms": rms[name],
            }
            | trial_summary(rms[name], threshold)
            for name, h in held.items()
        },
    }


def _fmt(value: object, spec: str = ".4f") -> str:
    return "-" if value is None else format(value, spec)


def _table_rows(n: Mapping[str, Any]) -> list[list[str]]:
    st = n["settings"]
    return [
        [NAMES[name], f"{d['converge']} of {d['rods']}", _fmt(d["max_margin"]),
         f"{d['below_by_last_trial']} of {d['trials_rods']}",
         _fmt(d["median_trials_to_threshold"], "g")
         + ("" if not d["never_below"] else f" ({d['never_below']} never below "
            f"{st['threshold']:g} K)")]
        for name, d in n["designs"].items()
    ]  # fmt: skip


#: The columns of the robust design's table (one row per backend).
DESIGN_COLUMNS = (
    "backend", "scenarios", "rounds", "converged", "worst rod found (SI)",
    "its margin (design grid)", "gamma", "cost (gamma + weight term)", "dual bound of the cost",
    "seconds",
)  # fmt: skip

#: Headings of the section's figures.
TITLES = {
    "histogram": "Robust design: margins of (ii), (iii) and robust on the held-out rods",
    "envelope": "Robust design: RMS error over the trials on rods other than the nominal one",
}

#: Captions of the section's figures.
CAPTIONS = {
    "histogram": "Margin sup_w |Q (1 - P L)| over all frequencies of each design on the same "
    "held-out rods (the nominal inner loop around the exact PDE of each rod); below 1 the ILC "
    "converges monotonically on that rod.",
    "envelope": "RMS of the true tracking error per trial on the pde plant of the first rods "
    "(the report's reference, noise, disturbance and drift; the design and the inner loop on "
    "the nominal rod): per design the median, the 10-90 % band and the extremes over the rods.",
}


def section_html(n: Mapping[str, Any], files: Mapping[str, Path]) -> str:
    """The section in ``report.html``: the robust design, the table, the two figures."""
    st = n["settings"]
    robust = [
        [b, d["scenarios"], d["rounds"], "yes" if d["converged"] else "no",
         ", ".join(f"{k} {v:.4g}" for k, v in d["worst_rod"].items()),
         _fmt(d["worst_margin"], ".6f"), _fmt(d["gamma"], ".6f"), _fmt(d["objective"], ".6f"),
         _fmt(d["dual_bound"], ".6f"), f"{d['seconds']:.1f}"]
        for b, d in n["robust"].items()
    ]  # fmt: skip
    r = n["designs"]["robust"]
    parts = [
        "<h2>Beyond the paper: the robust design on rods other than the nominal one</h2>",
        "<p>The robust design minimises the worst margin |Q (1 - P_k L)| on the design grid "
        f"over a scenario set of rods of the box <code>{html.escape(st['uncertainty'])}</code> "
        "(alpha, lambda, c_p, rho within +-20 %), grown by local searches of the worst rod "
        f"(seed {st['design_seed']}), with |L| &lt;= g and the convergence term of (iii). "
        f"Held out: {st['rods']} rods drawn by the sweep engine (seed {st['held_out_seed']}); "
        f"the robust design converges monotonically on {r['converge']} of {r['rods']}, "
        f"largest margin {r['max_margin']:.4f}. Trials on the pde plant of the first "
        f"{st['trial_rods']} of them with the report's protocol, threshold "
        f"{st['threshold']:g} K.</p>",
        table(DESIGN_COLUMNS, robust),
        f"<p>Designs (ii), (iii) and robust on the same rods (threshold {st['threshold']:g} "
        "K):</p>",
        table(TABLE_COLUMNS, _table_rows(n)),
    ]
    parts += [
        embed(title, CAPTIONS[key], files[key]) for key, title in TITLES.items() if key in files
    ]
    return "\n".join(parts)


def robust_rows(n: Mapping[str, Any]) -> list[Row]:
    """The rows of the report's table that the robust section adds (not stated in the paper)."""
    d, st = n["designs"], n["settings"]
    th = st["threshold"]
    rows = [
        ("robust_converge", f"held-out rods (of {st['rods']}) converging monotonically "
         "(margin < 1), per design", {k: v["converge"] for k, v in d.items()}, "1"),
        ("robust_max_margin", "largest margin sup_w |Q(1-PL)| on the held-out rods, per design",
         {k: v["max_margin"] for k, v in d.items()}, "1"),
        ("robust_below", f"rods (of {st['trial_rods']}) below {th:g} K by the last trial on pde, "
         "per design", {k: v["below_by_last_trial"] for k, v in d.items()}, "1"),
        ("robust_median_trials", f"median trials to {th:g} K on pde, per design",
         {k: v["median_trials_to_threshold"] for k, v in d.items()}, "1"),
    ]  # fmt: skip
    why = "beyond the paper (issue 22)"
    return [Row(key, what, None, value, unit, why, "") for key, what, value, unit in rows]
