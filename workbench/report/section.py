"""A channel set's section of the report: model table, design with every backend, trials.

One section for any channel set (m heaters in, m midpoints out): one channel is the
1x1 case, every heater and midpoint the 4x4 one, which ``workbench reproduce --mimo``
(into ``mimo/``) and ``studies/mimo_ilc.py`` write. Into its folder go the figures
(:mod:`workbench.report.channels`: singular values of Q(I - P L) for the design and,
with several channels, the decentralised one side by side, per-channel entries, RMS
per trial and channel, the profile along the rod), the run folder of the trials,
``mimo.json`` and ``note.md`` with the numbers and ``section.html``, the fragment
``report.html`` embeds. :func:`section_trials` runs, continues or reads back the
trials of any section of a reproduction (the paper's runs too).
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..core import defaults
from ..core.errors import OptionError, check_int
from ..core.jsonio import to_jsonable
from ..model.analysis import ALL_SEGMENTS
from ..runner.records import Trial, TrialRun
from .html import embed, table
from .verdicts import Row

__all__ = [
    "laps",
    "check_backends",
    "SectionSettings",
    "channel_section",
    "section_rows",
    "section_trials",
]


def laps(seconds: dict[str, float]) -> Callable[[str], None]:
    """A clock of a section's steps: ``lap("design")`` puts the time (s) since the last call
    (or since this one) into ``seconds["design"]``."""
    clock = [time.perf_counter()]

    def lap(step: str) -> None:
        now = time.perf_counter()
        seconds[step], clock[0] = now - clock[0], now

    return lap


@dataclass(frozen=True)
class SectionSettings:
    """Size of a channel set's section.

    Parameters
    ----------
    taps : int
        Forward taps of every entry of L (1 to :data:`~workbench.core.defaults.MAX_LEARNING_TAPS`).
    grid : int
        Design grid (2 to :data:`~workbench.core.defaults.MAX_DESIGN_GRID`).
    frequencies : int
        Dense certification grid (>= 2).
    orders : tuple of int
        Bernstein orders of the model table (each 1 to :data:`~workbench.core.defaults.MAX_ORDER`).
    trials : int
        Number of trials (1 to 1000).
    samples : int
        Samples per trial (>= 40).
    backends : tuple of str
        The backends that design L (the first one's L runs the trials).

    Raises
    ------
    OptionError
        For a value out of its range, named as above.
    """

    taps: int = defaults.MIMO_SECTION_TAPS
    grid: int = defaults.DESIGN_GRID
    frequencies: int = defaults.MIMO_SECTION_FREQUENCIES
    orders: tuple[int, ...] = tuple(range(1, 13))
    trials: int = defaults.TRIALS
    samples: int = defaults.TRIAL_SAMPLES
    backends: tuple[str, ...] = ("cvxpy", "casadi")

    def __post_init__(self) -> None:
        for name, low, high in (
            ("taps", 1, defaults.MAX_LEARNING_TAPS),
            ("grid", 2, defaults.MAX_DESIGN_GRID),
            ("frequencies", 2, None),
            ("trials", 1, 1000),
            ("samples", 40, defaults.MAX_REFERENCE_SAMPLES),
        ):
            object.__setattr__(self, name, check_int(name, getattr(self, name), low, high))
        orders = tuple(check_int("orders", M, 1, defaults.MAX_ORDER) for M in self.orders)
        if not orders:
            raise OptionError("orders", "at least one Bernstein order", self.orders)
        object.__setattr__(self, "orders", orders)
        object.__setattr__(self, "backends", check_backends(self.backends))


def check_backends(backends: Sequence[str]) -> tuple[str, ...]:
    """``backends`` without repeats, or :class:`OptionError` (``backends``) if any is not
    cvxpy or casadi, or none is given."""
    known = ("cvxpy", "casadi")
    if not backends or any(b not in known for b in backends):
        raise OptionError("backends", "one or both of cvxpy, casadi", backends)
    return tuple(dict.fromkeys(backends))


def channel_section(
    out: str | Path,
    *,
    inputs: Sequence[int] = ALL_SEGMENTS,
    outputs: Sequence[int] = ALL_SEGMENTS,
    plant: str = defaults.PLANT,
    seed: int = defaults.SEED,
    settings: SectionSettings | None = None,
    progress: Callable[[str], None] | None = None,
    resume: bool = False,
) -> dict[str, object]:
    """Write the section of a channel set into ``out`` (made); return its numbers.

    Parameters
    ----------
    out : path-like
        Folder of the section: ``figures/``, the run folder ``run/``, ``mimo.json``,
        ``note.md`` and ``section.html`` (the fragment ``report.html`` embeds).
    inputs, outputs : sequence of int
        Heated segments and measured midpoints, as many of each (default every one:
        the 4x4 problem; ``(1,)`` and ``(2,)`` are the paper's channel).
    plant : str
        Plant of the trials (``pde``, ``midr:M`` or ``fmu:PATH`` for several channels).
    seed : int
        Seed of the sensor noise.
    settings : SectionSettings, optional
        Sizes.
    progress : callable, optional
        Called with a line of text at every step.
    resume : bool
        Continue a section that was interrupted: a finished one (``mimo.json``,
        ``note.md`` and ``section.html`` written) is taken as it is; otherwise the
        designs are computed again and the run folder ``run/`` is continued from
        its last complete trial (or taken as it is, if complete).

    Returns
    -------
    dict
        Settings, model table, each backend's design, the decentralised baseline
        (several channels), RMS per trial and channel.

    Raises
    ------
    RunFailure
        If a design fails (an interrupt during a design is a KeyboardInterrupt).
    OptionError
        For a plant without every heater and sensor of several channels.
    """
    from ..control.innerloop import InnerLoop
    from ..core.fsio import replace_file
    from ..mimo import check_plant_spec
    from ..runner.trials import TrialSettings
    from ..signals.disturbances import DisturbanceSettings
    from ..signals.reference import default_mimo_reference
    from .channels import design_figures, trial_figures

    if len(tuple(inputs)) > 1:
        check_plant_spec(plant)
    st = settings or SectionSettings()
    say = progress or (lambda _m: None)
    out = Path(out)
    if resume and all((out / n).is_file() for n in ("mimo.json", "note.md", "section.html")):
        say(f"section: the section in {out} is finished, kept")
        return json.loads((out / "mimo.json").read_text())
    figures = out / "figures"
    figures.mkdir(parents=True, exist_ok=True)
    seconds: dict[str, float] = {}
    lap = laps(seconds)
    loop = InnerLoop.paper(tuple(inputs), tuple(outputs))
    m, tag = loop.m, f"{loop.m}x{loop.m}"
    say(f"{tag}: MIDR(M) models for M = {_list(st.orders)}, transmission zeros")
    models = _model_table(st.orders, loop.model)
    lap("model")
    designs = _designs(loop, st, tag, say)
    lap("design")
    design = designs[st.backends[0]]
    files = design_figures(design, figures)
    say(f"{tag}: {st.trials} trials on {plant} with the {st.backends[0]} design")
    reference = default_mimo_reference(samples=st.samples, channels=m)
    dist = DisturbanceSettings(heat_flow=0.0, seed=seed)
    trial_settings = TrialSettings(
        trials=st.trials, u_min=defaults.MIMO_HEAT_FLOW_MIN, u_max=defaults.MIMO_HEAT_FLOW_MAX
    )

    def tick(trial: Trial, total: int) -> None:
        rms = ", ".join(f"{v:.4f}" for v in np.atleast_1d(trial.metrics["rms"]))
        say(f"  {tag} trial {trial.k}/{total}: RMS per channel {rms} K")

    lf = design.learning_filter
    args = (loop, design.problem.qfilter, lf, reference, dist, trial_settings)
    config = {"command": "report section", "design": "proposed", "backend": st.backends[0]}
    run = section_trials(
        out / "run",
        plant,
        args,
        {
            "config": config | {"seed": seed},
            "designs": {b: d.as_dict() for b, d in designs.items()},
            "progress": tick,
        },
        resume,
        say,
    )
    lap("trials")
    files |= trial_figures(run, reference, loop.model, figures, dist.segment)
    numbers = _numbers(st, plant, seed, design, designs, models, run)
    numbers |= {"figures": {k: str(v) for k, v in files.items()}, "seconds": seconds}
    # the page last: a section with its three files is a finished one (``resume`` keeps it)
    replace_file(out / "mimo.json", (json.dumps(to_jsonable(numbers), indent=2) + "\n").encode())
    replace_file(out / "note.md", _note(numbers, plant).encode())
    replace_file(out / "section.html", section_html(numbers, files).encode())
    return numbers


def _model_table(orders: Sequence[int], model: Any) -> list[dict[str, object]]:
    """States, minimal states, cancelled pairs and zeros of the channel set's MIDR(M)."""
    from ..model.analysis import design_model

    rows = []
    for M in orders:
        s = design_model(
            order=M, inputs=model.input_segments, outputs=model.output_segments
        ).summary()
        rows.append(
            {"order": s["order"], "full_states": s["states"]}
            | {"minimal_states": s["minimal_states"], "cancelled": len(s["cancelled"])}
            | {"zeros": len(s["zeros"]), "rhp_zeros": s["rhp_zeros"]}
        )
    return rows


def _designs(loop: Any, st: SectionSettings, tag: str, say: Callable[[str], None]) -> dict:
    """Design (iii) of the loop with each backend, certified on the dense grid (the first
    one with the decentralised baseline of several channels)."""
    from ..core import interrupt
    from ..core.errors import RunFailure
    from ..design import DesignSettings, design

    g = defaults.DESIGN_G if loop.m == 1 else defaults.MIMO_DESIGN_G
    ds = DesignSettings(method="proposed", taps=st.taps, grid=st.grid, g=g)
    designs = {}
    for i, backend in enumerate(st.backends):
        say(f"{tag}: design (iii) with {backend}, working set on {st.frequencies} frequencies")
        try:
            designs[backend] = design(
                ds, backend=backend, frequencies=st.frequencies, baseline=i == 0, loop=loop
            )
        except RunFailure:
            interrupt.check()  # a solver that swallowed Ctrl-C or SIGTERM: an interrupt
            raise
        interrupt.check()
    return designs


def _numbers(
    st: SectionSettings,
    plant: str,
    seed: int,
    design: Any,
    designs: Mapping[str, Any],
    table: list[dict[str, object]],
    run: TrialRun,
) -> dict[str, object]:
    """What ``mimo.json`` holds (but its figures and times)."""
    rms = run.metric("rms").reshape(len(run.trials), -1)
    base = design.baseline
    return {
        "settings": {
            "inputs": list(design.loop.model.input_segments),
            "outputs": list(design.loop.model.output_segments),
            "taps": st.taps,
            "grid": st.grid,
            "frequencies": st.frequencies,
            "g": design.problem.settings.g,
            "trials": st.trials,
            "samples": st.samples,
            "plant": plant,
            "seed": seed,
            "u_limits": list(run.settings.limits),
        },
        "model_table": table,
        # each design and (several channels) the decentralised one on the coupled plant,
        # on the design grid, the dense grid and over all frequencies (Design.comparison)
        "designs": {
            b: d.comparison()["design"]
            | {
                "max_sigma_L": d.certificate.max_abs_L,
                "dual_bound": d.certificate.lower_bound,
                # the success rule of `workbench design` on the dense grid (gap, passed)
                "verified": d.result.verified.as_dict(),
                "working_set": d.certificate.working_set,
                "seconds": d.certificate.seconds,
            }
            for b, d in designs.items()
        },
        "decentralised": None
        if base is None
        else design.comparison()["decentralised"] | {"hinf_channels": list(base.hinf_channels)},
        "rms": rms,
        "rms_ratio_last_first": rms[-1] / rms[0],
        "trials_to_threshold": run.trials_to_threshold,
        "threshold": run.settings.threshold,
        "run_dir": str(run.run_dir),
    }


def section_trials(
    folder: Path,
    plant: str,
    args: tuple,
    kwargs: dict[str, Any],
    resume: bool,
    say: Callable[[str], None],
) -> TrialRun:
    """The trials of a section into ``folder``: new, continued, or read back if complete.

    ``args`` are those of :func:`~workbench.runner.trials.run_trials` after the plant
    (made from ``plant``): inner loop, Q, L, reference, disturbances, trial settings;
    ``kwargs`` its keywords (``config`` with the ``design``). A complete run folder is
    refused with :class:`OptionError` (``resume``) if it was made with another design or L.
    """
    from ..plants import make_plant
    from ..runfolder import load_run, run_state
    from ..runner.trials import run_trials

    if resume and (folder / "config.json").is_file():
        stored = load_run(folder)
        done = stored.trial_numbers
        if run_state(folder) == "complete":
            say(f"  {folder.name}: complete ({len(done)} trials), kept")
            _check_stored(folder, stored.config, kwargs["config"]["design"], args[2].coefficients)
            m = args[0].m
            trials = [
                Trial.unflat(k, sig, stored.metrics[k], m)
                for k, sig in zip(done, stored.trials, strict=True)
            ]
            return TrialRun(str(stored.config.get("plant", "")), args[-1], trials, folder)
        if done:
            kept = f"{len(done)} complete trials kept, continuing from {done[-1] + 1}"
            say(f"  {folder.name}: {kept}")
            return run_trials(make_plant(plant), *args, resume=folder, **kwargs)
    return run_trials(make_plant(plant), *args, out=folder, **kwargs)


def _check_stored(folder: Path, config: Mapping[str, Any], design: str, taps: Any) -> None:
    """Refuse a complete run folder made with another design or other taps of L."""
    stored = config.get("learning_filter")
    have = np.asarray(stored.get("taps") if isinstance(stored, dict) else stored, float)
    want = np.asarray(taps, float)
    same_l = have.shape == want.shape and np.all(np.abs(have - want) <= 1e-9 * np.abs(want).max())
    for key, same in (("design", config.get("design") == design), ("learning_filter", same_l)):
        if not same:
            raise OptionError(
                "resume",
                "a reproduction whose run folders were made with its settings",
                f"{folder} ({key} differs)",
            )


def _design_rows(n: Mapping[str, Any]) -> list[list[str]]:
    """Design, max sigma and max spectral radius (dense grid), all-frequency norm and dual
    bound of each backend's design and (several channels) of the decentralised one."""
    m = len(n["settings"]["inputs"])
    names = {"cvxpy": f"cvxpy {'SOCP' if m == 1 else 'SDP'}", "casadi": "CasADi NLP"}
    rows = [(names[b], d) for b, d in n["designs"].items()]
    if n["decentralised"] is not None:
        rows.append((f"decentralised ({m} SISO designs)", n["decentralised"]))
    keys = ("hinf_dense", "spectral_radius_dense", "hinf_exact", "dual_bound")
    return [[name, *(_number(d.get(k)) for k in keys)] for name, d in rows]


def _number(value: float | None) -> str:
    return "-" if value is None else f"{value:.6f}"


#: The columns of the designs' table.
DESIGN_COLUMNS = (
    "design",
    "max sigma Q(I-PL), dense grid",
    "max spectral radius",
    "hinf_exact (all frequencies)",
    "dual bound",
)


def _note(n: Mapping[str, Any], plant: str) -> str:
    st, b = n["settings"], n["decentralised"]
    lines = [
        "# ILC of the channel set " + _name(st["inputs"], st["outputs"]),
        "",
        f"Design (iii), {st['taps']} taps per entry, g = {st['g']:g}, certified on "
        f"{st['frequencies']} frequencies"
        + (" (the decentralised design on the same grid)." if b else "."),
        "",
        "| " + " | ".join(DESIGN_COLUMNS) + " |",
        "|" + " --- |" * len(DESIGN_COLUMNS),
        *("| " + " | ".join(row) + " |" for row in _design_rows(n)),
        "",
    ]
    if b:
        lines += [
            "Per-channel SISO optima of the decentralised design (coupling ignored): "
            + ", ".join(f"{h:.4f}" for h in b["hinf_channels"])
            + ".",
            "",
        ]
    lines += [
        f"Trials on `{plant}`: RMS(last)/RMS(first) per channel "
        + ", ".join(f"{r:.3f}" for r in n["rms_ratio_last_first"])
        + ".",
        "",
        "![sigma](figures/mimo_sigma.png) ![rms](figures/mimo_rms.png) "
        "![profile](figures/mimo_profile.png)",
        "",
    ]
    return "\n".join(lines)


def _name(ins: Sequence[int], outs: Sequence[int]) -> str:
    """The channel set in words: ``4x4, heaters 1, 2, 3, 4 to midpoints 1, 2, 3, 4``."""
    heaters, midpoints = ("heaters", "midpoints") if len(ins) > 1 else ("heater", "midpoint")
    return f"{len(outs)}x{len(ins)}, {heaters} {_list(ins)} to {midpoints} {_list(outs)}"


def _list(items: Sequence[int]) -> str:
    if len(items) > 2 and tuple(items) == tuple(range(items[0], items[-1] + 1)):
        return f"{items[0]}-{items[-1]}"
    return ", ".join(str(i) for i in items)


#: Captions of the section's figures in ``report.html``.
CAPTIONS = {
    "sigma": "Singular values (the largest bold) and spectral radius of Q(I - P L) over "
    "frequency on the coupled plant: the design and (several channels) the decentralised "
    "one (one SISO design of (38) per diagonal channel). Below 1 at every frequency is "
    "monotonic convergence in the sense of the largest singular value.",
    "channels": "Diagonal entries |[Q(I - P L)]_jj| of the designs (one channel: the curve "
    "above). Channels whose entries coincide (in the 4x4 problem 1 with 4 and 2 with 3 by the "
    "rod's symmetry, and all four far from the peak) are named under the figure and drawn "
    "dashed with markers over a wider line.",
    "rms": "RMS of the true tracking error per trial and channel.",
    "profile": "Temperature along the rod at four instants of the last trial (lines; the "
    "trial's applied heat flows replayed on the finite-volume PDE model) against the "
    "references at the sensors (x).",
}


def section_html(n: Mapping[str, Any], files: Mapping[str, Path]) -> str:
    """The section in ``report.html``: tables of the numbers and the embedded figures."""
    import html

    st = n["settings"]
    rms = np.asarray(n["rms"])
    m = rms.shape[1]
    trials = [[k, *(f"{v:.4f}" for v in row)] for k, row in enumerate(rms, start=1)]
    trials.append(["last / first", *(f"{v:.3f}" for v in rms[-1] / rms[0])])
    models = [
        [r["order"], r["full_states"], r["minimal_states"], r["zeros"],
         ", ".join(f"{complex(z).real:.4g}" for z in r["rhp_zeros"]) or "none"]
        for r in n["model_table"]
    ]  # fmt: skip
    parts = [
        "<h2>Beyond the paper: ILC of the channel set "
        + html.escape(_name(st["inputs"], st["outputs"]))
        + "</h2>",
        f"<p>Design (iii) with {st['taps']} forward taps per entry of L, g = {st['g']:g}, on a "
        f"grid of {st['grid']} frequencies, certified on {st['frequencies']} by a working set "
        "(the dual bound: below the optimum on the dense grid; hinf_exact: the largest "
        f"singular value over all frequencies); {st['trials']} trials on plant "
        f"<code>{html.escape(str(st['plant']))}</code> with noise on every sensor, ambient "
        f"drift and heat-flow limits [{st['u_limits'][0]:g}, {st['u_limits'][1]:g}] W on "
        "every heater.</p>",
        table(DESIGN_COLUMNS, _design_rows(n)),
        "<p>The MIDR(M) models of the channel set and their minimal realisations:</p>",
        table(("M", "states", "minimal", "transmission zeros", "in the RHP"), models),
        "<p>RMS of the true tracking error per trial and channel:</p>",
        table(("trial", *(f"RMS channel {j + 1} (K)" for j in range(m))), trials),
    ]
    parts += [
        embed(f"{m}x{m}: {key}", caption, files[key])
        for key, caption in CAPTIONS.items()
        if key in files
    ]
    return "\n".join(parts)


def section_rows(n: Mapping[str, Any]) -> list[Row]:
    """The rows of the report's table that a section adds (not stated in the paper)."""
    designs, base = n["designs"], n["decentralised"]
    rms = np.asarray(n["rms"])
    m = rms.shape[1]
    below = all(d["hinf_dense"] < 1 for d in designs.values())
    converged = "yes" if np.all(rms[-1] < rms[0] / 5) else "no"
    rows = [
        ("mimo_hinf", f"{m}x{m} design (iii): max sigma Q(I-PL), dense grid",
         {b: d["hinf_dense"] for b, d in designs.items()}, "1",
         "below 1: monotonic convergence (largest singular value)" if below
         else "not below 1 on every backend"),
        ("mimo_hinf_exact", f"{m}x{m} design (iii): max sigma Q(I-PL) over all frequencies "
         "(exact)", {b: d["hinf_exact"] for b, d in designs.items()}, "1", ""),
        ("mimo_rms_first", f"{m}x{m} trials: true RMS per channel, trial 1", rms[0].tolist(),
         "K", ""),
        ("mimo_rms_last", f"{m}x{m} trials: true RMS per channel, trial {len(rms)}",
         rms[-1].tolist(), "K", f"every channel below a fifth of trial 1: {converged}"),
    ]  # fmt: skip
    if base is not None:
        cost = base["hinf_dense"] - next(iter(designs.values()))["hinf_dense"]
        rows.insert(2, ("mimo_hinf_decentralised", f"decentralised ({m} SISO designs): max "
                        "sigma Q(I-PL), coupled plant, dense grid", base["hinf_dense"], "1",
                        f"the cost of ignoring the coupling: {cost:+.5g}"))  # fmt: skip
    why = "beyond the paper (issue 12)"
    return [Row(key, what, None, value, unit, why, say) for key, what, value, unit, say in rows]
