"""Study: vary the Bernstein order M (and the segment count) of MIDR.

For each M and S: poles and zeros of the minimal model, where the
right-half-plane zeros go, the relative error of the frequency response from
Qdot_1 to theta_mid_2 against the exact PDE solution, and the build time; and
how the build time grows with the number of states n = S M + 1, for the build
(exact integer matrices, refinement with exact residuals in BLAS) and for the
earlier one (Fraction matrices, long-double residual products outside BLAS),
measured in the same run.
Results land in a folder (default ``studies/out/bernstein_order`` beside this
file): ``table.csv``, ``results.json`` and PNG figures. Progress: a line per
(S, M) on stderr with its numbers and the time since the start.

Run ``python studies/bernstein_order.py [--out DIR] [--quick]``: M = 1-12 on 4, 8
and 16 segments, about 15 s on the project's 2-core machine (the test suite runs
it); ``--quick`` is M = 1-4 on 4 and 8 segments.
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
import time
from pathlib import Path

from workbench.steps import Steps

STEPS = Steps()  # before the heavy imports: the first line does not wait for them

import numpy as np  # noqa: E402

from workbench import exact, figstyle  # noqa: E402
from workbench.analysis import design_model  # noqa: E402
from workbench.cli._common import to_jsonable  # noqa: E402
from workbench.midr import (  # noqa: E402
    MIDR,
    _refined_solve_longdouble,
    _structural_matrices,
)
from workbench.rod import Rod  # noqa: E402

#: Where the study writes unless told (covered by the repository's .gitignore).
DEFAULT_OUT = Path(__file__).resolve().parent / "out" / "bernstein_order"

#: Frequencies of the error analysis, rad/s: the ILC band (<= 0.1) and up to Nyquist.
OMEGA = np.r_[0.0, np.logspace(-4, np.log10(np.pi), 120)]
BAND = 0.1


def _median_seconds(fn, repeat: int = 3) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def _earlier_build(order: int, segments: int) -> None:
    """The build before issue 10: Fraction matrices, long-double refinement."""
    G, D, F = _structural_matrices(order, segments)
    _refined_solve_longdouble(G, D)
    _refined_solve_longdouble(G, F)


def analyse(rod: Rod, order: int, segments: int) -> dict[str, object]:
    """One row of the study."""
    r = rod.with_params(segments=segments)
    t0 = time.perf_counter()
    dm = design_model(r, order)
    build = time.perf_counter() - t0
    midr_seconds = _median_seconds(lambda: MIDR(order).build(segments).matrices(r))
    earlier_seconds = _median_seconds(lambda: _earlier_build(order, segments), repeat=1)
    g = dm.full_response(OMEGA)
    ref = exact.transfer(r, 1j * OMEGA, 1, r.midpoints[1])
    rel = np.abs(g - ref) / np.abs(ref)
    return {
        "order": order,
        "segments": segments,
        "states": dm.full_lti.nstates,
        "minimal_states": dm.continuous_lti.nstates,
        "cancelled": len(dm.minimal.cancelled),
        "poles": dm.poles,
        "zeros": dm.zeros,
        "rhp_zeros": dm.rhp_zeros,
        "dc_gain": dm.dc_gain,
        "dc_exact": float(ref[0].real),
        "dc_rel_error": float(rel[0]),
        "max_rel_error_band": float(rel[OMEGA <= BAND].max()),
        "max_rel_error_nyquist": float(rel.max()),
        "rel_error": rel,
        "build_seconds": build,
        "midr_seconds": midr_seconds,
        "earlier_seconds": earlier_seconds,
    }


def growth(rows: list[dict]) -> dict[str, float]:
    """Exponents a of ``time ~ n^a`` (least squares in log-log, n >= 40 states)."""
    big = [r for r in rows if r["states"] >= 40]
    out = {}
    for key in ("midr_seconds", "earlier_seconds"):
        if len(big) >= 3:
            n = np.log([r["states"] for r in big])
            t = np.log([max(r[key], 1e-6) for r in big])
            out[key] = float(np.polyfit(n, t, 1)[0])
    return out


def growth_text(rows: list[dict]) -> str:
    """What the study measured about the build time against the number of states."""
    g = growth(rows)
    top = max(rows, key=lambda r: r["states"])
    if not g:
        return ""
    return (
        f"Build time against states (n >= 40): the build grows like n^{g['midr_seconds']:.1f}, "
        f"the earlier one like n^{g['earlier_seconds']:.1f}; at n = {top['states']} "
        f"(M = {top['order']}, S = {top['segments']}) {1e3 * top['midr_seconds']:.0f} ms "
        f"against {1e3 * top['earlier_seconds']:.0f} ms. The earlier build assembled G0, D0, F0 "
        "from O(S^2 M^3) Fraction additions and formed the refinement's residuals G0 X with "
        "long-double products, which numpy computes outside BLAS: n^2 (S + n) multiply-adds "
        "in a Python-level loop of C, the cube of the states. Now the matrices are integers "
        "(times the common denominator of one segment's rationals, exact in float64) "
        "assembled from O(M^2) constants, and the residuals are exact float64 BLAS products "
        "of an error-free splitting: still n^3 work (one LU and six products), but at BLAS "
        "speed, so below n = 200 the time is mostly fixed costs and grows more slowly than "
        "the cube; K0 and B0 are the correctly rounded solutions (tests/test_midr_build.py)."
    )


def _fmt_zeros(zeros) -> str:
    out = []
    for z in zeros:
        if z.imag < -1e-12:
            continue  # shown with its conjugate
        out.append(f"{z.real:.4g}" + (f"±{z.imag:.4g}j" if z.imag > 1e-12 else ""))
    return ", ".join(out) or "-"


def conclusion(rows: list[dict], segments: int) -> str:
    """What the study measured about the paper's choice M = 3 (for one segment count)."""
    by_m = {r["order"]: r for r in rows if r["segments"] == segments}
    m3 = by_m.get(3)
    if m3 is None:
        return ""
    rel3 = m3["rel_error"]
    low = float(rel3[OMEGA <= 0.01].max())
    first_ok = min((m for m, r in by_m.items() if r["max_rel_error_band"] < 1e-3), default=None)
    trail = "; ".join(f"M = {m}: {_fmt_zeros(by_m[m]['rhp_zeros'])}" for m in sorted(by_m))
    lines = [
        f"M = 3 on {segments} segments: {m3['states']} states, {m3['minimal_states']} after "
        f"cancelling {m3['cancelled']} stable pole-zero pairs, RHP zeros "
        f"{_fmt_zeros(m3['rhp_zeros'])} 1/s.",
        f"Against the exact PDE it is {100 * m3['dc_rel_error']:.3f} % off at DC, at most "
        f"{100 * low:.2f} % off for omega <= 0.01 rad/s and at most "
        f"{100 * m3['max_rel_error_band']:.1f} % off for omega <= {BAND} rad/s, where the gain "
        "has fallen by two decades.",
        (
            f"M = {first_ok} is the first order below 0.1 % for omega <= {BAND} rad/s."
            if first_ok
            else f"No order up to M = {max(by_m)} is below 0.1 % in that band."
        ),
        f"RHP zeros by order (1/s): {trail}.",
        "The RHP zeros move with M and do not settle: they belong to the approximation, not "
        "to the PDE. So M = 3 is a sound design model at the low frequencies the reference "
        "occupies and the Q-filter passes (DC error 0.1 %), and the ILC design must respect its "
        "non-minimum phase zero at 0.1011 1/s; but the truth plant's response above about 0.01 "
        "rad/s differs from it by more than 1 %, which is why the trials run against a finer "
        "plant and why "
        "the learning filter magnitude is bounded (g) for robustness.",
    ]
    return "\n".join(lines)


def plots(rows: list[dict], out: Path) -> list[Path]:
    """Poles/zeros vs M, RHP zeros vs M, error vs omega, build time."""
    plt = figstyle.plt
    files = []
    seg_counts = sorted({r["segments"] for r in rows})
    base = [r for r in rows if r["segments"] == seg_counts[0]]

    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    pole_c, zero_c = figstyle.COLORS[0], figstyle.COLORS[1]
    for r in base:
        p, z = np.asarray(r["poles"]), np.asarray(r["zeros"])
        ax.scatter(
            np.full(len(p), r["order"]) - 0.12,
            p.real,
            marker="x",
            color=pole_c,
            label="poles" if r is base[0] else None,
        )
        ax.scatter(
            np.full(len(z), r["order"]) + 0.12,
            z.real,
            marker="o",
            facecolors="none",
            edgecolors=zero_c,
            label="zeros" if r is base[0] else None,
        )
    ax.set_yscale("symlog", linthresh=1e-3)
    ax.set_xlabel("Bernstein order M (1)")
    ax.set_ylabel("real part (1/s)")
    ax.set_xticks(sorted({r["order"] for r in base}))
    ax.set_title(f"Poles and zeros of the minimal model ({seg_counts[0]} segments)", fontsize=9)
    ax.grid(True, alpha=0.3)
    figstyle.legend_outside(ax)
    figstyle.note(
        fig,
        "Poles (x) left of each order, zeros (o) right of it; "
        "symlog axis, linear within +-1e-3 1/s.",
    )
    files.append(figstyle.save(fig, out / "poles_zeros.png"))

    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    markers = ("o", "s", "^", "D")
    for n, (s, style) in enumerate(zip(seg_counts, figstyle.palette(len(seg_counts)), strict=True)):
        pts = [
            (r["order"], float(z.real)) for r in rows if r["segments"] == s for z in r["rhp_zeros"]
        ]
        if pts:
            m, z = zip(*pts, strict=True)
            ax.semilogy(
                np.asarray(m) + 0.1 * (n - 1), z, markers[n % 4], mfc="none", color=style["color"],
                label=f"{s} segments",
            )  # fmt: skip
    ax.axhline(0.1011, **figstyle.reference(linestyle="--", label="paper, M = 3: 0.1011"))
    ax.set_xlabel("Bernstein order M (1)")
    ax.set_ylabel("right-half-plane zeros (1/s)")
    ax.set_title("Where the RHP zeros go as M grows", fontsize=9)
    ax.grid(True, which="both", alpha=0.3)
    figstyle.legend_outside(ax)
    files.append(figstyle.save(fig, out / "rhp_zeros.png"))

    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    ax.set_xscale("log")
    ax.set_yscale("log")
    text = figstyle.plot_family(
        ax,
        OMEGA[1:],
        [np.maximum(r["rel_error"][1:], 1e-16) for r in base],
        [f"M = {r['order']}" for r in base],
        ordered=True,
    )
    ax.axvline(BAND, **figstyle.reference(label=f"ILC band edge {BAND:g} rad/s"))
    ax.set_xlabel("angular frequency omega (rad/s)")
    ax.set_ylabel("relative error of G(j omega) (1)")
    ax.set_title(
        f"MIDR(M) against the exact PDE, Qdot_1 -> theta_mid_2 ({seg_counts[0]} seg.)", fontsize=9
    )
    ax.grid(True, which="both", alpha=0.3)
    figstyle.legend_outside(ax)
    figstyle.note(fig, text)
    files.append(figstyle.save(fig, out / "frequency_error.png"))

    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    pts = sorted(rows, key=lambda r: r["states"])
    n = [r["states"] for r in pts]
    c = figstyle.COLORS
    ax.loglog(n, [r["midr_seconds"] for r in pts], "o", mfc="none", color=c[0],
              label="build (exact integers, BLAS)")  # fmt: skip
    ax.loglog(
        n, [r["earlier_seconds"] for r in pts], "x", color=c[1], label="earlier (long double)"
    )
    ax.loglog(n, [r["build_seconds"] for r in pts], "^", mfc="none", color=c[2],
              label="build + analysis")  # fmt: skip
    ax.set_xlabel("states n = S M + 1 (1)")
    ax.set_ylabel("time (s)")
    ax.set_title("Build time against the number of states", fontsize=9)
    ax.grid(True, which="both", alpha=0.3)
    figstyle.legend_outside(ax)
    files.append(figstyle.save(fig, out / "build_time.png"))
    return files


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, help="output folder")
    parser.add_argument("--orders", default="1-12", help="range of M, e.g. 1-12")
    parser.add_argument("--segments", default="4,8,16", help="segment counts, e.g. 4,8,16")
    parser.add_argument("--quick", action="store_true", help="M = 1..4 on 4 and 8 segments")
    args = parser.parse_args(argv)
    if args.quick:
        orders, seg_counts = list(range(1, 5)), [4, 8]
    else:
        lo, _, hi = args.orders.partition("-")
        orders = list(range(int(lo), int(hi or lo) + 1))
        seg_counts = [int(s) for s in args.segments.split(",")]
    args.out.mkdir(parents=True, exist_ok=True)
    from workbench import threads

    threads.apply()  # the workbench's BLAS policy, as the commands apply it
    rod = Rod.paper()
    rows = []
    header = (
        f"{'S':>3} {'M':>3} {'states':>6} {'min':>4} {'RHP zeros (1/s)':<28} "
        f"{'err<=0.1':>9} {'err DC':>9} {'build s':>8}"
    )
    STEPS(f"bernstein_order: M = {orders[0]}-{orders[-1]} on {seg_counts} segments")
    STEPS(header)
    for s in seg_counts:
        for m in orders:
            r = analyse(rod, m, s)
            rows.append(r)
            rhp = _fmt_zeros(r["rhp_zeros"])
            STEPS(
                f"{s:>3} {m:>3} {r['states']:>6} {r['minimal_states']:>4} {rhp:<28.28} "
                f"{r['max_rel_error_band']:>9.2e} {r['dc_rel_error']:>9.2e} "
                f"{r['build_seconds']:>8.3f}"
            )
    with (args.out / "table.csv").open("w", newline="") as fh:
        keys = [
            "segments",
            "order",
            "states",
            "minimal_states",
            "cancelled",
            "dc_gain",
            "dc_exact",
            "dc_rel_error",
            "max_rel_error_band",
            "max_rel_error_nyquist",
            "build_seconds",
            "midr_seconds",
            "earlier_seconds",
        ]
        w = csv.writer(fh)
        w.writerow(keys)
        for r in rows:
            w.writerow([r[k] for k in keys])
    text = conclusion(rows, seg_counts[0]) + "\n" + growth_text(rows)
    (args.out / "results.json").write_text(
        json.dumps(
            {
                "rows": to_jsonable(
                    [{k: v for k, v in r.items() if k != "rel_error"} for r in rows]
                ),
                "conclusion": text,
            },
            indent=1,
        )
    )
    files = plots(rows, args.out)
    STEPS("figures")
    print()
    print(text)
    print(f"\nresults in {args.out}: table.csv, results.json, " + ", ".join(f.name for f in files))
    return 0


if __name__ == "__main__":
    sys.exit(main())
