"""Benchmark: co-simulation cost per step of the exported FMU against the internal model.

One step is "set inputs, step, get outputs". The baseline, measured in the same
run, is the internal model path: the exact zero-order-hold update
``x = Ad x + Bd u; y = C x`` in numpy (what the ``midr:3`` plant does). The
goal (issue 5) is at most 15 microseconds per co-simulation step.

Paths measured:

* ``numpy ZOH``: the baseline;
* ``LinearPlant.step``: the internal ``midr:3`` plant through the Plant protocol;
* ``raw ctypes``: the FMU's C functions with preallocated arrays (what FmuPlant uses);
* ``FmuPlant.step``: the plant, with unit conversion and the finiteness check;
* ``fmpy wrappers``: fmpy's ``setReal``/``doStep``/``getReal`` (FMI 2) or
  ``setFloat64``/``doStep``/``getFloat64`` (FMI 3), for comparison;
* ``FmuPlant.step (ME)``: the model-exchange FMU integrated by DOP853;
* ``FmuPlant.step, child process``: the CS FMUs with ``isolation="process"``, the
  path every FMU the workbench did not export takes (issue 8): one request per
  step over two pipes to the child that runs the native code.

Targets: at most 15 microseconds per step for the workbench's own CS FMUs in
process (issue 5), at most 150 microseconds per step in a child process (0.015 %
of the rig's 1 s sample); the isolated rows also print their ratio to the
in-process step. Exits 1 when a target is missed.

Run ``python benchmarks/bench_fmu.py [--steps N] [--repeat R]``.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from workbench.fmi.plant import FmuPlant
from workbench.fmu import ExportConfig, export_fmu
from workbench.model.midr import MIDR
from workbench.model.rod import Rod
from workbench.plants import make_plant, zoh

GOAL_US = 15.0
#: Per-step target of an FMU in a child process, microseconds.
ISOLATED_GOAL_US = 150.0


def per_step(run: Callable[[int], None], steps: int, repeat: int) -> float:
    """Best wall-clock time of ``run(steps)`` over ``repeat`` runs, microseconds per step."""
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        run(steps)
        best = min(best, time.perf_counter() - t0)
    return best / steps * 1e6


def inputs(steps: int) -> np.ndarray:
    rng = np.random.default_rng(1)
    return rng.uniform(0.0, 5.0, size=(steps, 5))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=20000)
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args(argv)
    steps, repeat = args.steps, args.repeat
    u = inputs(steps)
    rod = Rod.paper()
    a, b, c = MIDR(3).build(4).matrices(rod)
    ad, bd = zoh(a, b, 1.0)
    rows: list[tuple[str, float]] = []

    def numpy_zoh(n: int) -> None:
        x = np.zeros(ad.shape[0])
        for k in range(n):
            x = ad @ x + bd @ u[k]
            c @ x

    rows.append(("numpy ZOH (baseline)", per_step(numpy_zoh, steps, repeat)))
    internal = make_plant("midr:3", rod, 1.0)

    def linear_plant(n: int) -> None:
        internal.reset()
        for k in range(n):
            internal.step(u[k])

    rows.append(("LinearPlant.step (midr:3)", per_step(linear_plant, steps, repeat)))

    with tempfile.TemporaryDirectory() as tmp:
        fmus = {
            (kind, fmi): export_fmu(
                ExportConfig(kind=kind, fmi=fmi), Path(tmp) / f"{kind}{fmi}.fmu"
            )
            for kind, fmi in (("cs", 3), ("cs", 2), ("me", 3))
        }
        for fmi in (3, 2):
            plant = FmuPlant(fmus[("cs", fmi)])
            drv = plant._driver  # the raw path FmuPlant uses, without conversions
            assert drv is not None

            def raw(n: int, drv=drv, plant=plant) -> None:
                plant.reset()
                for k in range(n):
                    drv.u[:] = u[k]
                    drv.step(1.0)

            def through_plant(n: int, plant=plant) -> None:
                plant.reset()
                for k in range(n):
                    plant.step(u[k])

            fmu = drv.fmu
            ins = [int(v) for v in plant.bound_map.in_vrs]
            outs = [int(v) for v in plant.bound_map.out_vrs]

            def wrappers(n: int, fmu=fmu, plant=plant, ins=ins, outs=outs, fmi=fmi) -> None:
                plant.reset()
                set_, get = (
                    (fmu.setFloat64, fmu.getFloat64) if fmi == 3 else (fmu.setReal, fmu.getReal)
                )
                for k in range(n):
                    set_(ins, list(u[k]))
                    fmu.doStep(currentCommunicationPoint=float(k), communicationStepSize=1.0)
                    get(outs)

            rows.append((f"raw ctypes, CS FMI {fmi}", per_step(raw, steps, repeat)))
            rows.append((f"FmuPlant.step, CS FMI {fmi}", per_step(through_plant, steps, repeat)))
            rows.append((f"fmpy wrappers, CS FMI {fmi}", per_step(wrappers, steps // 4, repeat)))
            plant.stop()
            child = FmuPlant(fmus[("cs", fmi)], isolation="process")
            assert child.isolated
            rows.append(
                (f"FmuPlant.step, CS FMI {fmi}, child process",
                 per_step(lambda n, p=child: through_plant(n, p), steps // 2, repeat))
            )  # fmt: skip
            child.stop()
        me = FmuPlant(fmus[("me", 3)])

        def me_plant(n: int) -> None:
            me.reset()
            for k in range(n):
                me.step(u[k])

        rows.append(("FmuPlant.step, ME FMI 3 (DOP853)", per_step(me_plant, min(steps, 500), 1)))
        me.stop()

    base = rows[0][1]
    by_name = dict(rows)
    print(
        f"{'path':<44} {'us/step':>9} {'x baseline':>11}  goal (<= {GOAL_US:g} us in process, "
        f"<= {ISOLATED_GOAL_US:g} us in a child)"
    )
    ok = True
    for name, us in rows:
        mark = ""
        if name.endswith("child process"):
            hit = us <= ISOLATED_GOAL_US
            inproc = by_name[name.removesuffix(", child process")]
            mark = ("yes" if hit else "NO") + f"  ({us / inproc:.1f} x in process)"
            ok &= hit
        elif name.startswith(("raw ctypes", "FmuPlant.step, CS")):
            hit = us <= GOAL_US
            ok &= hit
            mark = "yes" if hit else "NO"
        print(f"{name:<44} {us:>9.2f} {us / base:>11.2f}  {mark}")
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
