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

import numpy as np

from .. import defaults
from ..jsonio import to_jsonable

__all__ = ["SectionSettings", "mimo_section"]


@dataclass(frozen=True)
class SectionSettings:
    """Size of the MIMO section.

    Parameters
    ----------
    taps : int
        Forward taps of every entry of L.
    grid : int
        Design grid.
    frequencies : int
        Dense certification grid.
    orders : tuple of int
        Bernstein orders of the model table.
    trials : int
        Number of trials.
    samples : int
        Samples per trial.
    """

    taps: int = 3
    grid: int = defaults.DESIGN_GRID
    frequencies: int = 20_000
    orders: tuple[int, ...] = tuple(range(1, 13))
    trials: int = defaults.TRIALS
    samples: int = defaults.TRIAL_SAMPLES


def mimo_section(
    out: str | Path,
    *,
    plant: str = defaults.PLANT,
    seed: int = defaults.SEED,
    settings: SectionSettings | None = None,
    progress: Callable[[str], None] | None = None,
) -> dict[str, object]:
    """Write the MIMO section into ``out`` (made); return its numbers.

    Parameters
    ----------
    out : path-like
        Folder of the section.
    plant : str
        Plant of the trials (``pde`` or ``midr:M``).
    seed : int
        Seed of the sensor noise.
    settings : SectionSettings, optional
        Sizes.
    progress : callable, optional
        Called with a line of text at every step.

    Returns
    -------
    dict
        Model table, both backends' designs, the baseline, RMS per trial and channel.
    """
    from ..disturbances import DisturbanceSettings
    from ..plants import make_plant
    from . import (
        MimoDesignSettings,
        MimoInnerLoop,
        MimoTrialSettings,
        default_mimo_reference,
        design_mimo,
        mimo_model,
        report,
        run_mimo_trials,
        sigma_over,
    )
    from .trials import rod_profiles

    st = settings or SectionSettings()
    say = progress or (lambda _m: None)
    out = Path(out)
    figures = out / "figures"
    figures.mkdir(parents=True, exist_ok=True)
    seconds: dict[str, float] = {}
    clock = time.perf_counter()

    def lap(name: str) -> None:
        nonlocal clock
        seconds[name] = time.perf_counter() - clock
        clock = time.perf_counter()

    say("mimo: 4x4 MIDR(M) models, transmission zeros")
    table = []
    for M in st.orders:
        s = mimo_model(order=M).summary()
        table.append(
            {k: s[k] for k in ("order", "full_states", "minimal_states", "cancelled")}
            | {"zeros": len(s["zeros"]), "rhp_zeros": s["rhp_zeros"]}
        )
    lap("model")
    loop = MimoInnerLoop.paper_mimo()
    ds = MimoDesignSettings(method="proposed", taps=st.taps, grid=st.grid)
    designs = {}
    for backend in ("cvxpy", "casadi"):
        say(f"mimo: design (iii) 4x4 with {backend}, working set on {st.frequencies} frequencies")
        designs[backend] = design_mimo(
            ds, backend=backend, frequencies=st.frequencies, baseline=backend == "cvxpy", loop=loop
        )
    lap("design")
    design = designs["cvxpy"]
    omega = np.linspace(0, np.pi, 4000)
    ts = loop.sample_time
    files = {
        "sigma": report.figure_sigma(omega, design.curves(omega), figures / "mimo_sigma.png", ts),
        "channels": report.figure_channels(
            omega,
            {n: design.problem.error_map(t, omega) for n, t in design.taps().items()},
            figures / "mimo_channels.png",
            ts,
        ),
    }
    say(f"mimo: {st.trials} trials on {plant}")
    reference = default_mimo_reference(samples=st.samples)
    dist = DisturbanceSettings(heat_flow=0.0, seed=seed)
    trial_settings = MimoTrialSettings(
        trials=st.trials, u_min=defaults.MIMO_HEAT_FLOW_MIN, u_max=defaults.MIMO_HEAT_FLOW_MAX
    )
    run = run_mimo_trials(
        make_plant(plant),
        loop,
        design.problem.qfilter,
        design.learning_filter,
        reference,
        dist,
        trial_settings,
        out=out / "run",
        config={"command": "mimo section", "design": "proposed", "backend": "cvxpy"},
        designs={b: d.as_dict() for b, d in designs.items()},
    )
    lap("trials")
    rms = run.metric("rms")
    files["rms"] = report.figure_rms(rms, figures / "mimo_rms.png", trial_settings.threshold)
    p = reference.samples
    instants = [float(round(p * f)) for f in (0.2, 0.35, 0.7, 0.85)]
    rod = loop.model.rod
    z, prof = rod_profiles(rod, run.trials[-1], instants, loop.model.input_segments, dist.segment)
    sensors = (np.array(loop.model.output_segments) - 0.5) * rod.segment_length
    idx = [int(t) for t in instants]
    files["profile"] = report.figure_profiles(
        z, prof, instants, sensors, reference.values[idx], figures / "mimo_profile.png"
    )
    base = design.baseline
    assert base is not None
    dense = np.linspace(0.0, np.pi, st.frequencies)
    E_dec = design.problem.error_map(base.l, dense)
    numbers: dict[str, object] = {
        "model_table": table,
        "designs": {
            b: {
                "hinf_grid": d.result.hinf,
                "hinf_dense": d.certificate.hinf,
                "spectral_radius_dense": d.certificate.spectral_radius,
                "dual_bound": d.certificate.lower_bound,
                # the success rule of `workbench design` on the dense grid (gap, passed)
                "verified": d.result.verified,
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
        "run_dir": str(run.run_dir),
        "figures": {k: str(v) for k, v in files.items()},
        "seconds": seconds,
    }
    (out / "mimo.json").write_text(json.dumps(to_jsonable(numbers), indent=2) + "\n")
    (out / "note.md").write_text(_note(numbers, st, plant))
    return numbers


def _note(n: dict, st: SectionSettings, plant: str) -> str:
    d, b = n["designs"], n["decentralised"]
    lines = [
        "# MIMO ILC of all four segments",
        "",
        f"4x4 design (iii), {st.taps} taps per entry, g = {defaults.MIMO_DESIGN_G:g}, "
        f"certified on {st.frequencies} frequencies.",
        "",
        "| design | max sigma Q(I-PL), coupled plant | max spectral radius |",
        "| --- | --- | --- |",
        f"| MIMO, cvxpy SDP | {d['cvxpy']['hinf_dense']:.6f} | "
        f"{d['cvxpy']['spectral_radius_dense']:.6f} |",
        f"| MIMO, CasADi NLP | {d['casadi']['hinf_dense']:.6f} | "
        f"{d['casadi']['spectral_radius_dense']:.6f} |",
        f"| decentralised (4 SISO designs), same dense grid | {b['hinf_coupled']:.6f} | "
        f"{b['spectral_radius_coupled']:.6f} |",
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
