"""The MIMO section of a report: model table, design with both backends, baseline, trials.

Used by ``workbench reproduce --mimo`` and ``studies/mimo_ilc.py``: it writes
into a folder ``mimo/`` the figures (singular values of Q(I - P L) for the MIMO
and the decentralised design side by side, per-channel entries, RMS per trial
and channel, the profile along the rod), a run folder of the trials and
``mimo.json`` and ``note.md`` with the numbers.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..core import defaults
from ..core.jsonio import to_jsonable

if TYPE_CHECKING:
    from ..runner.records import TrialRun as MimoTrialRun

__all__ = ["SectionSettings", "mimo_section"]


@dataclass(frozen=True)
class SectionSettings:
    """Size of the MIMO section.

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
        from ..core.errors import OptionError, check_int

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
        known = ("cvxpy", "casadi")
        if not self.backends or any(b not in known for b in self.backends):
            raise OptionError("backends", "one or both of cvxpy, casadi", self.backends)
        object.__setattr__(self, "backends", tuple(dict.fromkeys(self.backends)))


def mimo_section(
    out: str | Path,
    *,
    plant: str = defaults.PLANT,
    seed: int = defaults.SEED,
    settings: SectionSettings | None = None,
    progress: Callable[[str], None] | None = None,
    resume: bool = False,
) -> dict[str, object]:
    """Write the MIMO section into ``out`` (made); return its numbers.

    Parameters
    ----------
    out : path-like
        Folder of the section: ``figures/``, the run folder ``run/``, ``mimo.json``,
        ``note.md`` and ``section.html`` (the fragment ``report.html`` embeds).
    plant : str
        Plant of the trials (``pde`` or ``midr:M``).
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
        Model table, each backend's design, the baseline, RMS per trial and channel.

    Raises
    ------
    RunFailure
        If a design fails (an interrupt during a design is a KeyboardInterrupt).
    """
    from ..core import interrupt
    from ..core.errors import RunFailure
    from ..plants import make_plant
    from ..signals.disturbances import DisturbanceSettings
    from . import (
        MimoDesignSettings,
        MimoInnerLoop,
        MimoTrialSettings,
        check_plant_spec,
        default_mimo_reference,
        design_mimo,
        mimo_model,
        sigma_over,
    )
    from .report import design_figures, trial_figures

    check_plant_spec(plant)
    st = settings or SectionSettings()
    say = progress or (lambda _m: None)
    out = Path(out)
    if resume and all((out / n).is_file() for n in ("mimo.json", "note.md", "section.html")):
        say(f"mimo: the section in {out} is finished, kept")
        return json.loads((out / "mimo.json").read_text())
    figures = out / "figures"
    figures.mkdir(parents=True, exist_ok=True)
    seconds: dict[str, float] = {}
    clock = time.perf_counter()

    def lap(name: str) -> None:
        nonlocal clock
        seconds[name] = time.perf_counter() - clock
        clock = time.perf_counter()

    say(f"mimo: 4x4 MIDR(M) models for M = {_orders(st.orders)}, transmission zeros")
    table = []
    for M in st.orders:
        s = mimo_model(order=M).summary()
        table.append(
            {"order": s["order"], "full_states": s["states"]}
            | {"minimal_states": s["minimal_states"], "cancelled": len(s["cancelled"])}
            | {"zeros": len(s["zeros"]), "rhp_zeros": s["rhp_zeros"]}
        )
    lap("model")
    loop = MimoInnerLoop.paper_mimo()
    ds = MimoDesignSettings(method="proposed", taps=st.taps, grid=st.grid)
    designs = {}
    for i, backend in enumerate(st.backends):
        say(f"mimo: design (iii) 4x4 with {backend}, working set on {st.frequencies} frequencies")
        try:
            designs[backend] = design_mimo(
                ds, backend=backend, frequencies=st.frequencies, baseline=i == 0, loop=loop
            )
        except RunFailure:
            interrupt.check()  # a solver that swallowed Ctrl-C or SIGTERM: an interrupt
            raise
        interrupt.check()
    lap("design")
    design = designs[st.backends[0]]
    files = design_figures(design, figures)
    say(f"mimo: {st.trials} trials on {plant} with the {st.backends[0]} design")
    reference = default_mimo_reference(samples=st.samples)
    dist = DisturbanceSettings(heat_flow=0.0, seed=seed)
    trial_settings = MimoTrialSettings(
        trials=st.trials, u_min=defaults.MIMO_HEAT_FLOW_MIN, u_max=defaults.MIMO_HEAT_FLOW_MAX
    )

    def tick(trial, total) -> None:  # noqa: ANN001
        rms = ", ".join(f"{v:.4f}" for v in trial.metrics["rms"])
        say(f"  mimo trial {trial.k}/{total}: RMS per channel {rms} K")

    run = _run_section_trials(
        out / "run",
        resume,
        say,
        (
            make_plant(plant),
            loop,
            design.problem.qfilter,
            design.learning_filter,
            reference,
            dist,
            trial_settings,
        ),
        {
            "config": {
                "command": "mimo section",
                "design": "proposed",
                "backend": st.backends[0],
                "seed": seed,
            },
            "designs": {b: d.as_dict() for b, d in designs.items()},
            "progress": tick,
        },
    )
    lap("trials")
    files |= trial_figures(run, reference, loop.model, figures, dist.segment)
    base = design.baseline
    assert base is not None
    dense = np.linspace(0.0, np.pi, st.frequencies)
    E_dec = design.problem.error_map(base.l, dense)
    rms = run.metric("rms")
    numbers: dict[str, object] = {
        "settings": {
            "taps": st.taps,
            "grid": st.grid,
            "frequencies": st.frequencies,
            "g": ds.g,
            "trials": st.trials,
            "samples": st.samples,
            "plant": plant,
            "seed": seed,
            "u_limits": list(trial_settings.limits),
        },
        "model_table": table,
        "designs": {
            b: {
                "hinf_grid": d.result.hinf,
                "hinf_dense": d.certificate.hinf,
                "spectral_radius_dense": d.certificate.spectral_radius,
                "max_sigma_L": d.certificate.max_abs_L,
                "dual_bound": d.certificate.lower_bound,
                # the success rule of `workbench design` on the dense grid (gap, passed)
                "verified": d.result.verified.as_dict(),
                "working_set": d.certificate.working_set,
                "seconds": d.certificate.seconds,
            }
            for b, d in designs.items()
        },
        "decentralised": {
            "hinf_channels": list(base.hinf_channels),
            "hinf_coupled_grid": base.hinf,
            # on the same dense grid as the MIMO certificate, for a side-by-side comparison
            "hinf_coupled": float(sigma_over(E_dec).max()),
            "spectral_radius_coupled": float(np.abs(np.linalg.eigvals(E_dec)).max()),
        },
        "rms": rms,
        "rms_ratio_last_first": rms[-1] / rms[0],
        "trials_to_threshold": run.trials_to_threshold,
        "threshold": trial_settings.threshold,
        "run_dir": str(run.run_dir),
        "figures": {k: str(v) for k, v in files.items()},
        "seconds": seconds,
    }
    from ..core.fsio import replace_file

    # the page last: a section with its three files is a finished one (``resume`` keeps it)
    replace_file(out / "mimo.json", (json.dumps(to_jsonable(numbers), indent=2) + "\n").encode())
    replace_file(out / "note.md", _note(numbers, st, plant).encode())
    replace_file(out / "section.html", section_html(numbers, files).encode())
    return numbers


def _run_section_trials(
    folder: Path, resume: bool, say: Callable[[str], None], args: tuple, kwargs: dict
) -> MimoTrialRun:
    """The section's MIMO trials into ``folder``: new, continued, or read back if complete."""
    from ..runfolder import load_run, run_state
    from ..runner.records import Trial
    from ..runner.records import TrialRun as Run
    from . import run_mimo_trials

    if resume and (folder / "config.json").is_file():
        stored = load_run(folder)
        done = stored.trial_numbers
        if run_state(folder) == "complete":
            say(f"  mimo run: complete ({len(done)} trials), kept")
            taps = np.asarray(stored.config.get("learning_filter", {}).get("taps", []), float)
            if taps.shape != np.shape(args[3].taps) or not np.allclose(taps, args[3].taps):
                from ..core.errors import OptionError

                raise OptionError(
                    "resume",
                    "a reproduction whose MIMO run was made with its design",
                    f"{folder} (learning_filter differs)",
                )
            m = args[1].m
            trials = [
                Trial.unflat(k, sig, stored.metrics[k], m)
                for k, sig in zip(done, stored.trials, strict=True)
            ]
            return Run(str(stored.config.get("plant", "")), args[6], trials, folder)
        if done:
            say(f"  mimo run: {len(done)} complete trials kept, continuing from {done[-1] + 1}")
            return run_mimo_trials(*args, resume=folder, **kwargs)
    return run_mimo_trials(*args, out=folder, **kwargs)


def _orders(orders: tuple[int, ...]) -> str:
    if len(orders) > 2 and orders == tuple(range(orders[0], orders[-1] + 1)):
        return f"{orders[0]}-{orders[-1]}"
    return ", ".join(str(M) for M in orders)


def _design_rows(n: dict) -> list[tuple[str, float, float, object]]:
    """(design, max sigma, max spectral radius, dual bound) of each design, dense grid."""
    names = {"cvxpy": "MIMO, cvxpy SDP", "casadi": "MIMO, CasADi NLP"}
    rows = [
        (names[b], d["hinf_dense"], d["spectral_radius_dense"], d["dual_bound"])
        for b, d in n["designs"].items()
    ]
    b = n["decentralised"]
    rows.append(
        (
            "decentralised (4 SISO designs)",
            b["hinf_coupled"],
            b["spectral_radius_coupled"],
            None,
        )
    )
    return rows


def _note(n: dict, st: SectionSettings, plant: str) -> str:
    b = n["decentralised"]
    lines = [
        "# MIMO ILC of all four segments",
        "",
        f"4x4 design (iii), {st.taps} taps per entry, g = {n['settings']['g']:g}, "
        f"certified on {st.frequencies} frequencies (the decentralised design on the same grid).",
        "",
        "| design | max sigma Q(I-PL), coupled plant | max spectral radius | dual bound |",
        "| --- | --- | --- | --- |",
    ]
    for name, h, rho, bound in _design_rows(n):
        shown = "-" if bound is None else f"{bound:.6f}"
        lines.append(f"| {name} | {h:.6f} | {rho:.6f} | {shown} |")
    lines += [
        "",
        "Per-channel SISO optima of the decentralised design (coupling ignored): "
        + ", ".join(f"{h:.4f}" for h in b["hinf_channels"])
        + ".",
        "",
        f"Trials on `{plant}`: RMS(last)/RMS(first) per channel "
        + ", ".join(f"{r:.3f}" for r in n["rms_ratio_last_first"])
        + ".",
        "",
        "![sigma](figures/mimo_sigma.png) ![rms](figures/mimo_rms.png) "
        "![profile](figures/mimo_profile.png)",
        "",
    ]
    return "\n".join(lines)


#: Captions of the section's figures in ``report.html``.
CAPTIONS = {
    "sigma": "Singular values (the largest bold) and spectral radius of Q(I - P L) over "
    "frequency on the coupled 4x4 plant: the MIMO design and the decentralised one "
    "(four SISO designs of (38), one per diagonal channel). Below 1 at every frequency "
    "is monotonic convergence in the sense of the largest singular value.",
    "channels": "Diagonal entries |[Q(I - P L)]_jj| of both designs. Channels whose entries "
    "coincide (1 with 4 and 2 with 3 by the rod's symmetry, and all four far from the peak) "
    "are named under the figure and drawn dashed with markers over a wider line.",
    "rms": "RMS of the true tracking error per trial and channel.",
    "profile": "Temperature along the rod at four instants of the last trial (lines; the "
    "trial's applied heat flows replayed on the finite-volume PDE model) against the "
    "references at the four sensors (x).",
}


def section_html(n: dict, files: dict[str, Path]) -> str:
    """The MIMO section of ``report.html``: tables of the numbers and the embedded figures."""
    import base64
    import html

    st = n["settings"]
    parts = [
        "<h2>Beyond the paper: MIMO ILC of all four segments</h2>",
        f"<p>The 4x4 problem (every heater in, every midpoint out): design (iii) with "
        f"{st['taps']} forward taps per entry of L, g = {st['g']:g}, on a grid of "
        f"{st['grid']} frequencies, certified on {st['frequencies']} by a working set; "
        f"{st['trials']} trials on plant <code>{html.escape(str(st['plant']))}</code> with "
        f"noise on every sensor, ambient drift and heat-flow limits "
        f"[{st['u_limits'][0]:g}, {st['u_limits'][1]:g}] W on every heater.</p>",
        "<table><tr><th>design</th><th>max sigma Q(I-PL), coupled plant</th>"
        "<th>max spectral radius</th><th>dual bound</th></tr>",
    ]
    for name, h, rho, bound in _design_rows(n):
        shown = "-" if bound is None else f"{bound:.6f}"
        parts.append(f"<tr><td>{name}</td><td>{h:.6f}</td><td>{rho:.6f}</td><td>{shown}</td></tr>")
    parts.append("</table>")
    parts.append(
        "<p>The 4x4 MIDR(M) models and their minimal realisations:</p>"
        "<table><tr><th>M</th><th>states</th><th>minimal</th>"
        "<th>transmission zeros</th><th>in the RHP</th></tr>"
        + "".join(
            f"<tr><td>{r['order']}</td><td>{r['full_states']}</td><td>{r['minimal_states']}"
            f"</td><td>{r['zeros']}</td><td>"
            + (", ".join(f"{complex(z).real:.4g}" for z in r["rhp_zeros"]) or "none")
            + "</td></tr>"
            for r in n["model_table"]
        )
        + "</table>"
    )
    rms = np.asarray(n["rms"])
    parts.append(
        "<p>RMS of the true tracking error per trial and channel:</p><table><tr><th>trial</th>"
        + "".join(f"<th>RMS channel {j + 1} (K)</th>" for j in range(rms.shape[1]))
        + "</tr>"
        + "".join(
            f"<tr><td>{k}</td>" + "".join(f"<td>{v:.4f}</td>" for v in row) + "</tr>"
            for k, row in enumerate(rms, start=1)
        )
        + "<tr><td>last / first</td>"
        + "".join(f"<td>{v:.3f}</td>" for v in rms[-1] / rms[0])
        + "</tr></table>"
    )
    for key, caption in CAPTIONS.items():
        if key in files:
            data = base64.b64encode(Path(files[key]).read_bytes()).decode("ascii")
            parts.append(
                f"<h3>MIMO: {key}</h3><p>{html.escape(caption)}</p>"
                f"<img alt='mimo {key}' src='data:image/png;base64,{data}'>"
            )
    return "\n".join(parts)
