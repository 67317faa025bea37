"""The numbers beside the figures: interlock margins, late samples, cool-down, time left.

Everything here is computed from what the run folder holds: the limits from
``config.json`` (``trials.interlocks``, ``trials.cooldown``, the actuator limits
``u_min``/``u_max``) and the samples of the current trial, with the same rules
as :mod:`workbench.interlocks` (the rate of rise over ``rate_window`` as the
difference of two samples ``round(rate_window / T_s)`` apart; missed deadlines
counted in a row). A margin is ``limit - worst value so far`` in the limit's
unit: zero or less is where the interlock trips.

The cool-down between two trials of a rig is not recorded sample by sample in
the run folder; its progress is the time since the last trial's group reached
``trials.h5`` (the file's modification time), in plant seconds, against the
settings (the pause, or the shortest settle ``average + hold`` and the
``timeout``), with how far each sensor was from the ambient when the trial ended.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..progress import format_duration
from .channels import Layout
from .reader import RunReader, TrialData, config_value

__all__ = ["margins", "late_samples", "cooldown", "time_left", "rms_table", "panels"]


def _finite(x: Any) -> float | None:
    try:
        v = float(x)
    except (TypeError, ValueError):
        return None
    return v if math.isfinite(v) else None


def _row(
    check: str, unit: str, limit: float | None, worst: float, now: float, where: str, used: float
) -> dict[str, Any]:
    margin = None if limit is None else limit - worst
    return {
        "check": check,
        "unit": unit,
        "limit": limit,
        "worst": worst,
        "now": now,
        "margin": margin,
        "used": used,
        "where": where,
    }


def _longest_run(flags: np.ndarray) -> tuple[int, int]:
    """(longest run of true values, the run at the end)."""
    longest = run = 0
    for f in np.asarray(flags) > 0.5:
        run = run + 1 if f else 0
        longest = max(longest, run)
    return longest, run


def _outputs(trial: TrialData, lay: Layout) -> dict[str, np.ndarray]:
    return {
        y.name: trial.signals[y.name]
        for y, _ in lay.outputs
        if y.name in trial.signals and len(trial.signals[y.name])
    }


def _heat(trial: TrialData, lay: Layout) -> dict[str, np.ndarray]:
    return {
        s.name: trial.signals[s.name]
        for s in lay.heat
        if s.name in trial.signals and len(trial.signals[s.name])
    }


def _extreme(series: dict[str, np.ndarray], fn: Any) -> tuple[float, float, str]:
    """(worst of fn over every series, fn at the last sample, where the worst is)."""
    worst, now, where = -math.inf, -math.inf, ""
    for name, values in series.items():
        v = np.asarray(fn(values), float)
        v = v[np.isfinite(v)]
        if not v.size:
            continue
        if v.max() > worst:
            worst, where = float(v.max()), name
        now = max(now, float(v[-1]))
    return worst, now, where


def margins(
    config: dict[str, Any], trial: TrialData | None, lay: Layout, ts: float
) -> list[dict[str, Any]]:
    """How close the current trial came to each limit.

    Parameters
    ----------
    config : dict
        The run's ``config.json``.
    trial : TrialData or None
        The current trial (its signals so far).
    lay : Layout
        What its signals are.
    ts : float
        Sample time T_s, s.

    Returns
    -------
    list of dict
        One row per limit that is set: ``check``, ``unit``, ``limit``,
        ``worst`` (so far in the trial), ``now`` (at the last sample),
        ``margin`` (``limit - worst``), ``used`` (worst as a fraction of the
        limit) and ``where`` (the signal of the worst value).
    """
    if trial is None:
        return []
    il = config_value(config, "trials", "interlocks", default={}) or {}
    rows: list[dict[str, Any]] = []
    ys, heat = _outputs(trial, lay), _heat(trial, lay)
    limit = _finite(il.get("max_temperature"))
    if ys and limit is not None and limit > 0:
        worst, now, where = _extreme(ys, lambda v: v)
        rows.append(_row("maximum temperature", "K", limit, worst, now, where, worst / limit))
    lo, hi = _finite(il.get("temperature_min")), _finite(il.get("temperature_max"))
    if ys and lo is not None and hi is not None and lo < 0 < hi:
        # the plausible range as a distance to its nearer end: the worst is the largest
        # fraction of the way from the initial ambient (0 K) to an end
        def frac(v: np.ndarray) -> np.ndarray:
            return np.maximum(v / hi, v / lo)

        used, _, where = _extreme(ys, frac)
        values = np.concatenate(list(ys.values()))
        values = values[np.isfinite(values)]
        margin = float(min(hi - values.max(), values.min() - lo)) if values.size else math.nan
        row = _row(
            f"plausible reading ({lo:g} .. {hi:g} K)", "K", None, math.nan, math.nan, "", used
        )
        row.update(margin=margin, worst=float(values.max()) if values.size else math.nan)
        row["now"] = max(float(v[-1]) for v in ys.values())
        rows.append(row)
    rate, window = _finite(il.get("max_rate")), _finite(il.get("rate_window"))
    if ys and rate is not None and rate > 0 and window is not None:
        n = max(1, int(round(window / ts)))

        def rise(v: np.ndarray) -> np.ndarray:
            return (v[n:] - v[:-n]) / (n * ts) if v.size > n else np.empty(0)

        worst, now, where = _extreme(ys, rise)
        if math.isfinite(worst):
            rows.append(
                _row(
                    f"rate of rise over {n * ts:g} s", "K/s", rate, worst, now, where, worst / rate
                )
            )
    cap = _finite(il.get("max_heat_flow"))
    if heat and cap is not None and cap > 0:
        worst, now, where = _extreme(heat, np.abs)
        rows.append(_row("|heat flow| (--max-heat-flow)", "W", cap, worst, now, where, worst / cap))
    u_min = _finite(config_value(config, "trials", "u_min"))
    u_max = _finite(config_value(config, "trials", "u_max"))
    if heat and (u_min is not None or u_max is not None):
        top, now_top, where_top = _extreme(heat, lambda v: v)
        bottom, now_bottom, where_bottom = _extreme(heat, lambda v: -v)
        parts = []
        if u_max is not None and u_max > 0:
            parts.append((top / u_max, u_max - top, top, now_top, where_top, u_max))
        if u_min is not None and u_min < 0:
            parts.append(
                (-bottom / u_min, bottom + u_min, -bottom, -now_bottom, where_bottom, u_min)
            )
        if parts:
            used, margin, worst, now, where, lim = max(parts)
            row = _row("actuator limit (saturation)", "W", lim, worst, now, where, used)
            row["margin"] = margin
            rows.append(row)
    missed = il.get("max_missed")
    if lay.late is not None and lay.late.name in trial.signals and isinstance(missed, int):
        longest, now_run = _longest_run(trial.signals[lay.late.name])
        rows.append(
            _row(
                "missed deadlines in a row",
                "samples",
                missed,
                longest,
                now_run,
                "late",
                longest / missed,
            )  # fmt: skip
        )
    frozen = il.get("frozen_samples")
    if ys and isinstance(frozen, int) and frozen > 0:
        same = {n: np.concatenate([[0.0], (np.diff(v) == 0).astype(float)]) for n, v in ys.items()}
        runs = {n: _longest_run(f) for n, f in same.items()}
        where = max(runs, key=lambda n: runs[n][0])
        longest, now_run = runs[where][0] + 1, runs[where][1] + 1
        rows.append(
            _row("frozen sensor", "samples", frozen, longest, now_run, where, longest / frozen)
        )
    return rows


def late_samples(reader: RunReader) -> dict[str, Any] | None:
    """Late samples of the current trial and of each complete one; None if not recorded."""
    cur = reader.current
    lay = reader.current_layout
    if cur is None or lay.late is None or lay.late.name not in cur.signals:
        return None
    flags = cur.signals[lay.late.name]
    longest, _ = _longest_run(flags)
    out: dict[str, Any] = {
        "trial": cur.k,
        "late": int(np.count_nonzero(flags > 0.5)),
        "samples": int(len(flags)),
        "longest_run": longest,
        "per_trial": {
            str(k): int(t.metrics["late"])
            for k, t in sorted(reader.trials.items())
            if "late" in t.metrics and math.isfinite(t.metrics["late"])
        },  # fmt: skip
    }
    if lay.time is not None and lay.time.name in cur.signals and len(flags):
        t = cur.signals[lay.time.name]
        delay = t - np.arange(len(t)) * reader.sample_time
        delay = delay[np.isfinite(delay)]
        if delay.size:
            out["largest_delay_plant_s"] = float(delay.max())
            out["largest_delay_wall_s"] = float(delay.max()) / reader.time_scale
    return out


def _cooldown_settings(config: dict[str, Any]) -> dict[str, Any] | None:
    cd = config_value(config, "trials", "cooldown")
    measured = config.get("plant_simulated") is False and config.get("plant_realtime") is True
    if not isinstance(cd, dict) or not measured or cd.get("mode") in (None, "none"):
        return None
    return cd


def _observed_cooldowns(reader: RunReader) -> list[float]:
    """Cool-downs seen, plant s: from a trial's end on disk to the next one's start."""
    out = []
    for k, end in reader.completed_at.items():
        start = reader.started_at.get(k + 1)
        if start is not None and start > end:
            out.append((start - end) * reader.time_scale)
    return out


def cooldown(reader: RunReader, now: float) -> dict[str, Any] | None:
    """The cool-down under way (``active``) or the settings of those to come; None if the
    run has none (a simulated plant, ``--cooldown none``)."""
    cd = _cooldown_settings(reader.config)
    if cd is None:
        return None
    mode = str(cd.get("mode"))
    average, hold = _finite(cd.get("average")) or 0.0, _finite(cd.get("hold")) or 0.0
    out: dict[str, Any] = {
        "mode": mode,
        "tolerance": _finite(cd.get("tolerance")),
        "hold": hold,
        "average": average,
        "pause": _finite(cd.get("pause")),
        "timeout": _finite(cd.get("timeout")),
        "shortest": (_finite(cd.get("pause")) or 0.0) if mode == "pause" else average + hold,
        "limit": _finite(cd.get("pause")) if mode == "pause" else _finite(cd.get("timeout")),
        "observed": _observed_cooldowns(reader),
        "active": False,
    }
    total = _finite(config_value(reader.config, "trials", "trials"))
    done = max(reader.trials, default=0)
    if (
        reader.state != "running"
        or reader.live is not None
        or not reader.trials
        or (total is not None and done >= total)
    ):
        return out
    last = reader.trials[done]
    end = reader.completed_at.get(done, now)
    out.update(active=True, after_trial=done, elapsed=max(0.0, (now - end) * reader.time_scale))
    amb = reader.layout.ambient
    deviations = {}
    for y, _ in reader.layout.outputs:
        v = last.signals.get(y.name)
        if v is None or not len(v):
            continue
        a = last.signals.get(amb.name) if amb is not None else None
        base = float(a[-1]) if a is not None and len(a) else 0.0
        deviations[y.name] = abs(float(v[-1]) - base)
    out["deviation_at_end"] = deviations
    return out


def time_left(reader: RunReader, now: float) -> dict[str, Any]:
    """Wall time left of the run, s (``seconds`` None if unknown), ``at_least`` if it is a
    lower bound (a settle cool-down not seen yet), and its ``text``."""
    total = _finite(config_value(reader.config, "trials", "trials"))
    samples = _finite(config_value(reader.config, "reference", "samples"))
    if reader.state != "running":
        return {"seconds": 0.0, "at_least": False, "text": "-"}
    if total is None or samples is None:
        return {"seconds": None, "at_least": False, "text": "?"}
    done = len(reader.trials)
    ts, scale = reader.sample_time, reader.time_scale
    live = reader.live
    realtime = config_value(reader.config, "plant_realtime") is True
    if not realtime:  # trials whole, as fast as they compute: the pace seen so far
        ends = sorted(reader.completed_at.values())
        if len(ends) < 2:
            return {"seconds": None, "at_least": False, "text": "?"}
        per = (ends[-1] - ends[0]) / (len(ends) - 1)
        left = max(0.0, (total - done) * per - (now - ends[-1]))
        return {"seconds": left, "at_least": False, "text": format_duration(left)}
    n = live.samples if live is not None else 0
    to_begin = max(0, int(total) - done - (1 if live is not None else 0))
    plant = (max(0.0, samples - n) if live is not None else 0.0) * ts + to_begin * samples * ts
    cd = cooldown(reader, now)
    at_least = False
    if cd is not None and to_begin:
        seen = cd["observed"]
        each = float(np.mean(seen)) if seen and cd["mode"] != "pause" else float(cd["shortest"])
        at_least = cd["mode"] != "pause" and not seen
        if cd["active"]:
            plant += max(0.0, each - cd["elapsed"]) + (to_begin - 1) * each
            at_least = at_least or (cd["mode"] != "pause" and cd["elapsed"] > each)
        else:  # after each trial still to begin but the first of the run
            plant += (to_begin - (1 if done == 0 and live is None else 0)) * each
    seconds = plant / scale
    return {
        "seconds": seconds,
        "at_least": at_least,
        "text": ("at least " if at_least else "") + format_duration(seconds),
    }


def rms_table(reader: RunReader) -> dict[str, Any]:
    """The per-trial RMS numbers (every number named ``rms*``) and late samples, with units.

    Returns
    -------
    dict
        ``columns``: list of {``name``, ``unit``}; ``rows``: one per complete
        trial, {``trial``, ``values``: name -> number or None}.
    """
    names: list[str] = []
    units: dict[str, str] = {}
    for t in reader.trials.values():
        for name in t.metrics:
            if (name.startswith("rms") or name == "late") and name not in names:
                names.append(name)
                units[name] = t.units.get(name, "")
    names.sort(key=lambda n: (n == "late", n.startswith("rms_measured"), len(n), n))
    rows = []
    for k, t in sorted(reader.trials.items()):
        values = {n: _finite(t.metrics.get(n)) for n in names}
        rows.append({"trial": k, "values": values})
    return {"columns": [{"name": n, "unit": units[n]} for n in names], "rows": rows}


def panels(reader: RunReader, now: float) -> dict[str, Any]:
    """Every panel of the run page, as plain JSON values."""
    cur = reader.current
    lay = reader.current_layout
    total = config_value(reader.config, "trials", "trials")
    return {
        "state": reader.state,
        "message": str(reader.status.get("message", "") or ""),
        "trials_done": len(reader.trials),
        "trials_total": total,
        "current_trial": None if cur is None else cur.k,
        "current_samples": None if cur is None else cur.samples,
        "samples_per_trial": config_value(reader.config, "reference", "samples"),
        "margins": margins(reader.config, cur, lay, reader.sample_time),
        "late": late_samples(reader),
        "cooldown": cooldown(reader, now),
        "time_left": time_left(reader, now),
        "error": reader.error,
    }
