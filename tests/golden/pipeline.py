"""The figures of the pipeline, computed through the public API: recorded once, compared always.

``pipeline.json`` beside this file holds the figures as the pipeline computed them before the
one-pipeline refactor (issue 19); ``tests/golden/test_pipeline.py`` computes them again and
compares: every figure to 1e-9 relative, every trial RMS bit for bit on the machine and
libraries that recorded them (anywhere else to 1e-12 relative: the last bits of a BLAS kernel
depend on the CPU it runs on).

Record again only when a change of the figures is intended and explained in its commit::

    python3 tests/golden/pipeline.py --record
"""

from __future__ import annotations

import json
import platform
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
RECORD = HERE / "pipeline.json"

#: Plants whose trial RMS is recorded (the lifted path: design, midr; pde: the finite volumes).
PLANTS = ("design", "midr:3", "midr:6", "pde")
#: Sizes of the recorded MIMO design and trials (small enough for the default suite).
MIMO_TAPS = 2
MIMO_GRID = 200
MIMO_FREQUENCIES = 2000
MIMO_TRIALS = 4
MIMO_SAMPLES = 300


def machine() -> dict[str, str]:
    """What decides the last bits of a float: the CPU, numpy and its BLAS."""
    try:
        import threadpoolctl

        blas = [
            f"{i.get('internal_api')} {i.get('version')} {i.get('architecture')}"
            for i in threadpoolctl.threadpool_info()
            if i.get("user_api") == "blas"
        ]
    except Exception:  # pragma: no cover - threadpoolctl is a dependency
        blas = []
    return {
        "machine": platform.machine(),
        "python": platform.python_version(),
        "numpy": np.__version__,
        "blas": "; ".join(sorted(blas)),
    }


def _hex(x: float) -> str:
    return float(x).hex()


def figures() -> dict[str, object]:
    """Every figure: the model, the inner loop, P_wy, designs (i)-(iii) with both backends,
    their dual bounds and all-frequency norms, and the trial RMS of every plant."""
    from workbench import defaults, threads
    from workbench.analysis import design_model
    from workbench.design import DesignProblem, DesignSettings, solve
    from workbench.disturbances import DisturbanceSettings
    from workbench.innerloop import InnerLoop
    from workbench.plants import make_plant
    from workbench.reference import default_reference
    from workbench.trials import TrialSettings, run_trials

    threads.apply()
    out: dict[str, object] = {}
    model = design_model()
    out["model"] = {
        "minimal_states": int(model.continuous_lti.nstates),
        "zeros": sorted([[float(z.real), float(z.imag)] for z in model.zeros]),
        "rhp_zeros": sorted(float(z.real) for z in model.rhp_zeros),
        "relative_degree": int(model.discrete_relative_degree),
    }
    loop = InnerLoop.design(model)
    omega = np.array([0.0, 1e-3, 1e-2, 2 * np.pi * defaults.QFILTER_CUTOFF_HZ, 0.3, 1.0, 3.0])
    P = np.asarray(loop.Pwy(omega)).reshape(-1)
    out["loop"] = {
        "N": float(loop.N),
        "spectral_radius": float(loop.spectral_radius),
        "pwy_abs": np.abs(P).tolist(),
        "pwy_angle": np.angle(P).tolist(),
    }
    designs: dict[str, dict[str, object]] = {}
    learned = {}
    for method in ("hinf", "hinf-bounded", "proposed"):
        problem = DesignProblem.from_loop(loop, DesignSettings(method=method))
        for backend in ("cvxpy", "casadi"):
            r = solve(problem, backend)
            designs[f"{method}/{backend}"] = {
                "objective": float(r.objective),
                "hinf": float(r.hinf),
                "max_abs_L": float(r.max_abs_L),
                "dual_bound": float(r.dual_bound),
                "hinf_exact": float(r.hinf_exact),
                "taps": np.asarray(r.l, float).tolist(),
            }
            if backend == "cvxpy":
                learned[method] = (problem.qfilter, r.learning_filter)
    out["designs"] = designs
    reference = default_reference()
    rms: dict[str, dict[str, list[str]]] = {}
    for method in ("hinf-bounded", "proposed"):
        qfilter, learning = learned[method]
        for plant in PLANTS:
            run = run_trials(
                make_plant(plant),
                loop,
                qfilter,
                learning,
                reference,
                DisturbanceSettings(seed=defaults.SEED),
                TrialSettings(),
            )
            rms.setdefault(method, {})[plant] = [_hex(x) for x in run.metric("rms")]
            rms[method][plant + " measured"] = [_hex(x) for x in run.metric("rms_measured")]
    out["trial_rms"] = rms
    out["mimo"] = _mimo()
    return out


def _mimo() -> dict[str, object]:
    from workbench import defaults
    from workbench.disturbances import DisturbanceSettings
    from workbench.mimo import (
        MimoDesignSettings,
        MimoInnerLoop,
        MimoTrialSettings,
        default_mimo_reference,
        design_mimo,
        run_mimo_trials,
    )
    from workbench.plants import make_plant

    loop = MimoInnerLoop.paper_mimo()
    out: dict[str, object] = {"N": np.asarray(loop.N).tolist()}
    settings = MimoDesignSettings(method="proposed", taps=MIMO_TAPS, grid=MIMO_GRID)
    for backend in ("cvxpy", "casadi"):
        d = design_mimo(settings, backend=backend, frequencies=MIMO_FREQUENCIES, loop=loop)
        out[backend] = {
            "objective": float(d.result.objective),
            "hinf_dense": float(d.certificate.hinf),
            "dual_bound": float(d.certificate.lower_bound),
        }
        if backend == "cvxpy":
            design = d
            out["decentralised_hinf"] = float(d.baseline.hinf) if d.baseline else None
    run = run_mimo_trials(
        make_plant("pde"),
        loop,
        design.problem.qfilter,
        design.learning_filter,
        default_mimo_reference(samples=MIMO_SAMPLES),
        DisturbanceSettings(heat_flow=0.0, seed=defaults.SEED),
        MimoTrialSettings(
            trials=MIMO_TRIALS,
            u_min=defaults.MIMO_HEAT_FLOW_MIN,
            u_max=defaults.MIMO_HEAT_FLOW_MAX,
        ),
    )
    out["trial_rms"] = [[_hex(x) for x in row] for row in run.metric("rms")]
    return out


def main(argv: list[str]) -> int:
    if argv != ["--record"]:
        print(__doc__)
        return 2
    doc = {"machine": machine(), "figures": figures()}
    RECORD.write_text(json.dumps(doc, indent=1, sort_keys=True) + "\n")
    print(f"recorded {RECORD}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
