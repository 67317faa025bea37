"""The numbers the paper states, and how a reproduction's numbers are judged against them.

Every comparison is like for like: a count against a count, a stated number
against the same quantity computed here, a measured RMS against the paper's
measured RMS (its rig experiment). What has no counterpart in the paper (the true,
noise-free error of a simulation, the exact all-frequency norms) is shown beside
it, labelled as such, without a verdict against the paper.

The rules (:data:`RULES`, printed in the report):

- a count agrees if it is equal;
- a number agrees if it is within half a unit of the paper's last stated digit
  (4.8575: +-0.00005; "approximately 0.03": +-0.005); the value shown in a verdict
  is formatted as in its column (:func:`format_value`), never more coarsely;
- a bound the paper states (``|L| <= g``) agrees if it holds within 1e-6 relative;
- an H-infinity norm lower than the paper's beyond that tolerance improves on it
  (a smaller norm is faster convergence);
- trials to an RMS threshold: the first trial whose measured RMS is below it,
  against the paper's measured figure.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from decimal import Decimal
from typing import Any

__all__ = ["PAPER", "RULES", "Row", "below_from", "cell", "format_value", "tolerance", "verdicts"]

#: The numbers the paper states: key -> (quantity, value, unit, where).
PAPER: dict[str, tuple[str, object, str, str]] = {
    "full_states": ("states of the MIDR(3) model (13)", 13, "1", "Sec. III"),
    "minimal_states": ("states of the minimal realisation (14)", 10, "1", "Sec. III"),
    "cancelled": ("cancelled stable pole-zero pairs", 3, "1", "Sec. III"),
    "zeros": ("zeros of the minimal model: count, values", 9, "1/s", "Sec. III"),
    "rhp_zero": ("right-half-plane zero", 0.1011, "1/s", "Sec. III"),
    "relative_degree": ("relative degree of the discrete model", 1, "1", "Sec. III"),
    "N": ("static feedforward gain N", 4.8575, "W/K", "Sec. V"),
    "closed_loop_states": ("order of the inner closed loop (21)", 21, "1", "Sec. V"),
    "pwy_at_cutoff": ("|P_wy| at the Q cutoff 0.02 Hz", 0.03, "1", "Sec. V ('approximately')"),
    "hinf_i": (
        "H-inf norm |Q(1-P L)| on the design grid, design (i)",
        0.093,
        "1",
        "Sec. V, Fig. 5",
    ),
    "hinf_ii": (
        "H-inf norm |Q(1-P L)| on the design grid, design (ii)",
        0.869,
        "1",
        "Sec. V, Fig. 6",
    ),
    "hinf_iii": (
        "H-inf norm |Q(1-P L)| on the design grid, design (iii)",
        0.931,
        "1",
        "Sec. V, Fig. 6",
    ),
    "max_L_ii": ("max |L|, design (ii)", 20.0, "1", "(39): the bound g = 20"),
    "max_L_iii": ("max |L|, design (iii)", 20.0, "1", "(38): the bound g = 20"),
    "trials_iii": (
        "trials until the measured RMS < 0.1 K, design (iii)",
        3,
        "1",
        "Sec. V, Fig. 8 (rig experiment, measured)",
    ),
}

#: The verdict rules, as the report states them: (what is compared, rule).
RULES: tuple[tuple[str, str], ...] = (
    ("counts (states, zeros, orders, trials)", "agree if equal"),
    (
        "numbers the paper states",
        "agree if within half a unit of the paper's last stated digit: 4.8575 +- 0.00005, "
        "0.1011 +- 0.00005, 0.869 +- 0.0005; 'approximately 0.03' +- 0.005. The value in the "
        "verdict is the value of its column, formatted alike",
    ),
    ("bounds the paper states (max |L| <= g)", "agree if the bound holds within 1e-6 relative"),
    (
        "H-inf norms",
        "on the paper's grid (1000 frequencies in [0, pi]); a norm below the paper's by more "
        "than its tolerance improves on it (faster monotonic convergence). Each design carries "
        "its certificate: the dual bound and this L bracket the grid optimum, and the exact "
        "norm over all frequencies (not a grid) of this L is given beside",
    ),
    (
        "trials to an RMS threshold",
        "the first trial whose measured RMS (true error plus sensor noise, what a rig sees) is "
        "below the threshold, against the paper's measured figure; the true RMS of a "
        "simulation has no counterpart in the paper and is shown without a verdict",
    ),
)


def format_value(value: object) -> str:
    """A value as the report's table shows it (floats to 5 significant digits)."""
    if value is None:
        return "-"
    if isinstance(value, Mapping):
        if "count" in value:
            zs = ", ".join(_fmt_complex(z) for z in value["values"])  # type: ignore[union-attr]
            return f"{value['count']}: {zs}"
        return "; ".join(f"{k}: {format_value(v)}" for k, v in value.items())
    if isinstance(value, list | tuple):
        return ", ".join(format_value(v) for v in value)
    if isinstance(value, complex):
        return _fmt_complex(value)
    if isinstance(value, float):
        return f"{value:.5g}"
    return str(value)


def cell(row: Mapping[str, object], key: str) -> str:
    """One cell of the comparison table as the report and the command line show it.

    A count of trials that is None is ``none`` (below the threshold in no trial).
    """
    value = row.get(key)
    if key == "this_run" and value is None and str(row.get("key", "")).startswith("trials"):
        return "none"
    return format_value(value)


def _fmt_complex(z: object) -> str:
    if isinstance(z, list | tuple):  # [re, im] as JSON keeps it
        z = complex(z[0], z[1])
    c = complex(z)  # type: ignore[call-overload]
    if abs(c.imag) < 1e-12:
        return f"{c.real:.4g}"
    return f"{c.real:.4g}{c.imag:+.4g}j"


def tolerance(paper: float) -> float:
    """Half a unit of the last digit the paper states: 4.8575 -> 5e-5, 0.03 -> 5e-3."""
    exponent = Decimal(repr(float(paper))).normalize().as_tuple().exponent
    return 0.5 * 10.0 ** min(int(exponent), 0)  # type: ignore[arg-type]


@dataclass(frozen=True)
class Row:
    """One line of the comparison table.

    Attributes
    ----------
    key : str
        Identifier (a key of :data:`PAPER`, or of a row the paper does not state).
    quantity : str
        What it is.
    paper : object
        The paper's value (None where the paper states none).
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


def _count(run: object, paper: int) -> str:
    count = run["count"] if isinstance(run, Mapping) else run
    return f"agrees: {count}" if count == paper else f"differs: {count} against {paper}"


def _number(key: str, run: object, paper: float) -> str:
    nums = run if isinstance(run, list) else [run]
    tol = tolerance(paper)
    shown = ", ".join(format_value(float(v)) for v in nums)  # type: ignore[arg-type]
    approx = "approximately" in PAPER[key][3]
    against = f"~{paper:g} (the paper's 'approximately')" if approx else f"{paper:g}"
    if len(nums) != 1:
        return f"differs: {len(nums)} values ({shown}) against one, {against}"
    off = abs(float(nums[0]) - paper)  # type: ignore[arg-type]
    if off <= tol:
        return f"agrees: {shown} against {against}, within +-{tol:g}"
    rel = f", {100 * off / abs(paper):.0f} %" if paper else ""
    return f"differs: {shown} against {against}, off by {off:.2g}{rel} (tolerance +-{tol:g})"


def _bound(run: object, paper: float) -> str:
    worst = float(max(run.values()) if isinstance(run, Mapping) else run)  # type: ignore[arg-type]
    if worst <= paper * (1 + 1e-6):
        return (
            f"agrees: the paper states the bound g = {paper:g}, not a value; it holds "
            f"(largest max |L| {format_value(worst)})"
        )
    return f"differs: max |L| {format_value(worst)} breaks the bound g = {paper:g}"


def _hinf(key: str, run: object, paper: float, cert: Mapping[str, Any], grid: int | None) -> str:
    per: dict[str, Any] = dict(run) if isinstance(run, Mapping) else {"run": run}
    best = min(per, key=lambda b: float(per[b]))
    value = float(per[best])
    tol = tolerance(paper)
    bound, exact = cert.get(best, (None, None))
    on = f"the {grid}-point design grid" if grid else "the design grid"
    extra = []
    if bound is not None:
        extra.append(
            f"certified ({best}): the optimum on {on} lies in [{format_value(float(bound))}, "
            f"{format_value(value)}] (dual bound, this L)"
        )
    if exact is not None:
        extra.append(
            f"this L over all frequencies (exact, not a grid): {format_value(float(exact))}"
        )
    detail = "; ".join(extra)
    detail = f"; {detail}" if detail else ""
    if all(abs(float(v) - paper) <= tol for v in per.values()):
        return f"agrees: {format_value(value)} against {paper:g}, within +-{tol:g}{detail}"
    if value < paper - tol:
        return f"improves on the paper: {format_value(value)} against the paper's {paper:g}{detail}"
    return f"differs: {format_value(value)} against {paper:g} (tolerance +-{tol:g}){detail}"


def _trials(run: object, paper: int, trials: Mapping[str, Any] | None) -> str:
    if not trials:
        return _count(run, paper) if run is not None else "differs: never below the threshold"
    measured = [float(v) for v in trials["measured"]]
    thr, noise = float(trials["threshold"]), float(trials["noise"])
    what = "simulated" if trials.get("simulated", True) else "measured"
    seen = f"this run's measured RMS ({what} plant {trials['plant']}, sensor noise {noise:g} K)"
    if run is None:
        low = min(range(len(measured)), key=measured.__getitem__)
        return (
            f"differs: {seen} stays above {thr:g} K in all {len(measured)} trials (lowest "
            f"{format_value(measured[low])} K, trial {low + 1}); the paper's rig reached it in "
            f"trial {paper}. The true RMS of this simulation is in the row below"
        )
    if run == paper:
        return f"agrees: {seen} is first below {thr:g} K in trial {run}, as on the paper's rig"
    return f"differs: {seen} is first below {thr:g} K in trial {run}, the paper's rig in {paper}"


def verdicts(
    values: Mapping[str, object],
    certificates: Mapping[str, Mapping[str, tuple[float | None, float | None]]],
    *,
    trials: Mapping[str, Any] | None = None,
    grid: int | None = None,
) -> dict[str, str]:
    """What each comparison of :data:`PAPER` with a run means, as a line of text.

    Parameters
    ----------
    values : mapping
        This run's values, by key of :data:`PAPER` (per backend a dict where the
        designs differ by backend).
    certificates : mapping
        Per design tag (``i``, ``ii``, ``iii``) and backend: ``(dual bound,
        H-infinity norm over all frequencies)`` of the design.
    trials : mapping, optional
        For ``trials_iii``: ``measured`` (RMS of the measured error per trial,
        K), ``threshold`` (K), ``noise`` (sensor noise std, K), ``plant`` and
        ``simulated``.
    grid : int, optional
        Frequencies of the design grid.

    Returns
    -------
    dict of str to str
        ``agrees ...``, ``improves on the paper ...`` or ``differs ...`` per key
        (the rules: :data:`RULES`).
    """
    out: dict[str, str] = {}
    for key, (_, paper, _, _) in PAPER.items():
        run = values.get(key)
        if key == "trials_iii":
            out[key] = _trials(run, int(paper), trials)  # type: ignore[call-overload]
        elif run is None:
            out[key] = "not computed in this run"
        elif key.startswith("max_L"):
            out[key] = _bound(run, float(paper))  # type: ignore[arg-type]
        elif key.startswith("hinf_"):
            cert = certificates.get(key.split("_")[1], {})
            out[key] = _hinf(key, run, float(paper), cert, grid)  # type: ignore[arg-type]
        elif isinstance(paper, int) and not isinstance(paper, bool):
            out[key] = _count(run, paper)
        else:
            out[key] = _number(key, run, float(paper))  # type: ignore[arg-type]
    return out


def below_from(rms: Iterable[float], threshold: float) -> str:
    """Where a series of RMS values is below ``threshold``, in words.

    ``"first below in trial 4; above again in trials 5-6; below from trial 7 on"``.
    """
    below = [float(v) < threshold for v in rms]
    if not any(below):
        return "never below"
    runs: list[tuple[bool, int, int]] = []
    for k, b in enumerate(below, start=1):
        if runs and runs[-1][0] == b:
            runs[-1] = (b, runs[-1][1], k)
        else:
            runs.append((b, k, k))
    first = next(r for r in runs if r[0])
    parts = [f"first below in trial {first[1]}"]
    for b, lo, hi in runs[runs.index(first) + 1 :]:
        span = f"trial {lo}" if lo == hi else f"trials {lo}-{hi}"
        if not b:
            parts.append(f"above again in {span}")
        elif hi == len(below):
            parts.append(f"below from trial {lo} on")
        else:
            parts.append(f"below in {span}")
    return "; ".join(parts)
