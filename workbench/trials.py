"""Trial-to-trial ILC against a plant: the control scheme of Fig. 2, trial after trial.

Trial k (numbered from 1) drives the plant from the same initial state with
the inner loop of :mod:`workbench.innerloop` and the ILC input (23)::

    w_k = y_ref + v_k,      v_1 = 0,
    v_{k+1} = Q(v_k + L e_k)                                            (25)

where ``e_k = y_ref - y_meas,k`` is the *measured* error of the whole
previous trial, ``L`` the non-causal learning filter and ``Q`` the zero-phase
Q-filter applied to the whole finite trial. Within a trial the inner loop runs
sample by sample: the control law (16) ``u = N w - K_s xhat - deltahat``,
clipped to the actuator limits if any, and the observer (20) fed with the
applied u and the measured y.

The runner talks to the plant only through the :class:`~workbench.plants.Plant`
protocol (``describe``, ``reset``, ``step``, ``stop``). A plant that also says
which discrete linear model it is (:class:`~workbench.plants.LinearModelSource`)
takes a faster path with the same result: the closed loop of plant, observer
and control law is linear apart from the saturation, so a trial is a
convolution of its impulse responses with the inputs, corrected exactly at the
samples where a limit is hit (:class:`_LiftedLoop`; see
``benchmarks/bench_trials.py``). Both paths compute the
same trial (tested).
"""

from __future__ import annotations

import os
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from . import defaults, interrupt
from .disturbances import Disturbances, DisturbanceSettings, TrialDisturbance
from .errors import OptionError, check_int, check_range
from .plants.model import LinearModelSource
from .plants.protocol import Plant
from .reference import Reference

if TYPE_CHECKING:
    from .innerloop import InnerLoop
    from .learning import LearningFilter
    from .qfilter import QFilter
    from .runstore import RunStore

__all__ = [
    "TrialSettings",
    "Trial",
    "TrialRun",
    "SIGNALS",
    "METRICS",
    "run_trials",
    "run_to_folder",
    "simulate_trial",
    "markov",
]

#: Signals of a trial: name -> (unit, meaning).
SIGNALS: dict[str, tuple[str, str]] = {
    "time": ("s", "time since the start of the trial"),
    "reference": ("K", "reference y_ref of the measured midpoint"),
    "w": ("K", "input w = y_ref + v of the inner loop (23)"),
    "v": ("K", "ILC signal v (25)"),
    "u": ("W", "applied heat flow of the controlled Peltier element"),
    "u_demand": ("W", "heat flow asked for by the control law (16), before the limits"),
    "y": ("K", "true temperature of the measured midpoint"),
    "y_measured": ("K", "measured temperature (true plus noise)"),
    "e": ("K", "true tracking error y_ref - y (24)"),
    "e_measured": ("K", "measured tracking error y_ref - y_measured, used by the ILC law"),
    "disturbance_heat_flow": ("W", "heat flow of the disturbing Peltier element"),
    "theta_a": ("K", "ambient temperature relative to its initial value"),
    "noise": ("K", "measurement noise"),
}

#: Per-trial numbers: name -> (unit, meaning).
METRICS: dict[str, tuple[str, str]] = {
    "rms": ("K", "RMS of the true tracking error"),
    "rms_measured": ("K", "RMS of the measured tracking error"),
    "max_abs_e": ("K", "largest |true tracking error|"),
    "max_abs_u": ("W", "largest |applied heat flow|"),
    "saturated": ("1", "samples at which the control law hit an actuator limit"),
}


@dataclass(frozen=True)
class TrialSettings:
    """How a run of trials goes.

    Parameters
    ----------
    trials : int
        Number of trials K (>= 1).
    threshold : float
        RMS of the true error below which a trial counts as converged, K (> 0).
    u_min, u_max : float or None
        Actuator limits of the controlled heat flow, W (None: no limit);
        ``u_min < u_max`` when both are given.
    fast : bool
        Use the lifted whole-trial path when the plant offers its linear model.
    """

    trials: int = defaults.TRIALS
    threshold: float = defaults.RMS_THRESHOLD
    u_min: float | None = defaults.HEAT_FLOW_MIN
    u_max: float | None = defaults.HEAT_FLOW_MAX
    fast: bool = True

    def __post_init__(self) -> None:
        object.__setattr__(self, "trials", check_int("trials", self.trials, 1, 1000))
        inf = float("inf")
        object.__setattr__(
            self,
            "threshold",
            check_range("threshold", self.threshold, 0, inf, low_open=True, high_open=True),
        )
        for name in ("u_min", "u_max"):
            val = getattr(self, name)
            if val is not None:
                object.__setattr__(self, name, check_range(name, val, -1e4, 1e4, unit="W"))
        if self.u_min is not None and self.u_max is not None and not self.u_min < self.u_max:
            raise OptionError("u_max", f"greater than u_min = {self.u_min:g} W", self.u_max)

    @property
    def limits(self) -> tuple[float, float]:
        """(lower, upper) limit of the heat flow, W (infinite where there is none)."""
        lo = -np.inf if self.u_min is None else self.u_min
        hi = np.inf if self.u_max is None else self.u_max
        return float(lo), float(hi)

    def to_dict(self) -> dict[str, object]:
        """The settings as plain values."""
        return asdict(self)


@dataclass(frozen=True)
class Trial:
    """One trial: its signals (see :data:`SIGNALS`) and numbers (see :data:`METRICS`).

    Attributes
    ----------
    k : int
        Trial number, from 1.
    signals : dict of str to ndarray
        Each signal of :data:`SIGNALS`, shape (P,).
    metrics : dict of str to float
        Each number of :data:`METRICS`.
    """

    k: int
    signals: dict[str, np.ndarray]
    metrics: dict[str, float]

    def __getattr__(self, name: str) -> object:
        signals = self.__dict__.get("signals", {})
        metrics = self.__dict__.get("metrics", {})
        if name in signals:
            return signals[name]
        if name in metrics:
            return metrics[name]
        raise AttributeError(name)


@dataclass
class TrialRun:
    """The trials of a run, in order.

    Attributes
    ----------
    plant : str
        Name of the plant.
    settings : TrialSettings
        How the run went.
    trials : list of Trial
        The completed trials.
    run_dir : Path or None
        The run folder, if the run was saved (:func:`run_to_folder`).
    """

    plant: str
    settings: TrialSettings
    trials: list[Trial] = field(default_factory=list)
    run_dir: Path | None = None

    def metric(self, name: str) -> np.ndarray:
        """One number of :data:`METRICS` for every trial."""
        return np.array([t.metrics[name] for t in self.trials])

    @property
    def trials_to_threshold(self) -> int | None:
        """The first trial whose true RMS error is below the threshold (None if none)."""
        for t in self.trials:
            if t.metrics["rms"] < self.settings.threshold:
                return t.k
        return None

    def summary(self) -> dict[str, object]:
        """Per-trial lists of every metric, and the trial that met the threshold."""
        out: dict[str, object] = {name: self.metric(name).tolist() for name in METRICS}
        out["saturated"] = [int(s) for s in self.metric("saturated")]
        out["trials_to_threshold"] = self.trials_to_threshold
        return out


class _Channels:
    """Where the controlled input, the ambient input, the disturbing input and y are."""

    def __init__(self, plant: Plant, loop: InnerLoop, disturbance_segment: int) -> None:
        info = plant.describe()
        names = [s.name for s in info.inputs]
        outs = [s.name for s in info.outputs]
        model = loop.model
        self.heat = {int(n.split("_")[1]): i for i, n in enumerate(names) if n.startswith("Qdot_")}
        # the disturbance first: a segment the plant does not have is a bad setting of it
        if disturbance_segment not in self.heat or disturbance_segment == model.input_segment:
            raise OptionError(
                "disturbance_segment",
                f"a segment from 1 to {len(self.heat)} other than the controlled "
                f"{model.input_segment}",
                disturbance_segment,
            )
        for name in (model.input_name, "theta_a"):
            if name not in names:
                raise OptionError("plant", f"a plant with an input {name}", info.name)
        if model.output_name not in outs:
            raise OptionError("plant", f"a plant with an output {model.output_name}", info.name)
        if abs(info.sample_time - model.sample_time) > 1e-9 * model.sample_time:
            raise OptionError(
                "plant", f"a plant with sample time {model.sample_time:g} s", info.sample_time
            )
        self.n_inputs = len(names)
        self.u = names.index(model.input_name)
        self.theta_a = names.index("theta_a")
        self.y = outs.index(model.output_name)
        self.name = info.name

    def exogenous(self, d: TrialDisturbance) -> np.ndarray:
        """Plant inputs of every sample without the control input, shape (P, m)."""
        out = np.zeros((d.theta_a.size, self.n_inputs))
        for seg, col in self.heat.items():
            if col != self.u and seg - 1 < d.heat_flows.shape[1]:
                out[:, col] = d.heat_flows[:, seg - 1]
        out[:, self.theta_a] = d.theta_a
        return out


def _loop_step(plant: Plant, loop: InnerLoop, ch: _Channels, limits: tuple[float, float]):
    """The plain per-sample trial: every sample through the plant protocol."""

    def run(w: np.ndarray, exo: np.ndarray, noise: np.ndarray) -> tuple[np.ndarray, ...]:
        p = w.size
        y_true = np.empty(p)
        u_app = np.empty(p)
        u_dem = np.empty(p)
        zhat = np.zeros(loop.n + 1)
        y = float(plant.reset()[ch.y])
        lo, hi = limits
        for i in range(p):
            interrupt.check()  # an interrupt a plant's library swallowed ends the trial here
            y_true[i] = y
            demand = loop.control(zhat, w[i])
            u = min(max(demand, lo), hi)
            zhat = loop.observe(zhat, u, y + noise[i])
            inputs = exo[i].copy()
            inputs[ch.u] = u
            u_dem[i], u_app[i] = demand, u
            y = float(plant.step(inputs)[ch.y])
        return y_true, u_app, u_dem

    return run


#: Natural log of the size below which a power of a mode counts as zero (1e-200).
_LOG_FLOOR = float(np.log(1e-200))


def markov(a: np.ndarray, b: np.ndarray, c: np.ndarray, p: int) -> np.ndarray:
    """Markov parameters ``h(0) = 0``, ``h(k) = c a^(k-1) b`` of a strictly proper model.

    Parameters
    ----------
    a : ndarray, shape (n, n) or (n,)
        State matrix, or its diagonal.
    b : ndarray, shape (n, nb)
        Input matrix.
    c : ndarray, shape (nc, n)
        Output matrix.
    p : int
        Number of samples.

    Returns
    -------
    ndarray, shape (p, nc, nb)
        The impulse responses: for a diagonal ``a`` from the powers of its
        entries, else by doubling (``a^m`` squared ``log2 p`` times).
    """
    b = np.asarray(b, float).reshape(np.shape(b)[0], -1)
    c = np.atleast_2d(np.asarray(c, float))
    a = np.asarray(a, float)
    h = np.zeros((p, c.shape[0], b.shape[1]))
    if p < 2:
        return h
    if a.ndim == 1:  # diagonal: a sum of geometric sequences, one per mode
        # Mode i matters only while |a_i|^k > 1e-200, far below the resolution of a
        # double in any sum: fast modes need few powers, and no subnormal number (whose
        # arithmetic is slow) is ever formed. Modes are taken in groups of like length.
        with np.errstate(divide="ignore", invalid="ignore"):
            log_abs = np.log(np.abs(a))
            need = np.where(log_abs < 0, np.ceil(_LOG_FLOOR / log_abs), p - 1)
        need = np.clip(np.nan_to_num(need, nan=1.0), 1, p - 1).astype(int)
        weights = c[:, :, None] * b[None, :, :]  # (nc, n, nb)
        order = np.argsort(-need, kind="stable")
        for start in range(0, a.size, 16):
            idx = order[start : start + 16]
            length = int(need[idx].max())
            k = np.arange(length, dtype=float)
            with np.errstate(invalid="ignore"):
                log_pow = np.multiply.outer(k, log_abs[idx])
            log_pow[~(log_pow > _LOG_FLOOR)] = -np.inf
            powers = np.exp(log_pow)
            powers[0] = 1.0
            negative = a[idx] < 0
            if np.any(negative):
                powers[:, negative] *= np.where(k % 2 == 1, -1.0, 1.0)[:, None]
            h[1 : length + 1] += np.einsum("ki,rij->krj", powers, weights[:, idx, :])
        return h
    blocks = b[None, :, :]  # a^j b for j = 0 .. len - 1
    power = a
    while blocks.shape[0] < p - 1:
        blocks = np.concatenate([blocks, np.matmul(power[None], blocks)])
        power = power @ power
    h[1:] = np.matmul(c[None], blocks[: p - 1])
    return h


def _series_inverse(f: np.ndarray, p: int) -> np.ndarray:
    """The first ``p`` coefficients of ``1 / f(z)`` for a power series with ``f(0) != 0``.

    Newton's iteration ``g <- g (2 - f g)`` doubles the number of correct
    coefficients at each step; the products are FFT convolutions.
    """
    g = np.array([1.0 / f[0]])
    m = 1
    while m < p:
        m = min(2 * m, p)
        fg = _product(f[:m], g, m)
        fg = -fg
        fg[0] += 2.0
        g = _product(g, fg, m)
    return g


def _product(x: np.ndarray, y: np.ndarray, m: int) -> np.ndarray:
    """The first ``m`` coefficients of the product of two power series."""
    n = 1 << int(np.ceil(np.log2(max(x.size + y.size - 1, 1))))
    return np.fft.irfft(np.fft.rfft(x, n) * np.fft.rfft(y, n), n)[:m]


def _saturate(demand: np.ndarray, h_s: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """Resolve the limits in place: the excess ``s = u - demand`` of every sample.

    ``demand`` holds the demand without limits on entry and the demand with the
    limited history on return; ``h_s`` is the response of the demand to a unit
    excess (``h_s(0) = 0``). Blocks of :data:`_BLOCK` samples from the first one
    outside the limits are resolved one sample after another on Python floats;
    their effect on the later samples is one convolution per block.
    """
    p = demand.size
    excess = np.zeros(p)
    head = h_s[:_BLOCK].tolist()
    q = 0
    while q < p:
        out = np.flatnonzero((demand[q:] < lo) | (demand[q:] > hi))
        if out.size == 0:
            break
        b0 = q + int(out[0])
        b1 = min(b0 + _BLOCK, p)
        n = b1 - b0
        d = demand[b0:b1].tolist()
        ex = [0.0] * n
        for i in range(n):
            di = d[i]
            if di < lo:
                e = lo - di
            elif di > hi:
                e = hi - di
            else:
                continue
            ex[i] = e
            for j in range(i + 1, n):
                d[j] += head[j - i] * e
        demand[b0:b1] = d
        block = np.asarray(ex)
        excess[b0:b1] = block
        if b1 < p:
            demand[b1:] += np.convolve(block, h_s[1 : p - b0])[n - 1 : p - b0 - 1]
        q = b1
    return excess


#: Samples resolved together by :func:`_saturate`.
_BLOCK = 32


class _LiftedLoop:
    """The whole trial of a linear plant in closed loop, by superposition.

    Plant, observer (20) and control law (16) form one linear system with
    inputs w, the plant's exogenous inputs, the noise and the saturation
    excess ``s = u - u_demand`` (zero unless a limit is hit), and outputs y and
    ``u_demand``. Its impulse responses over P samples are computed once, from
    the Markov parameters of the plant and of the controller and the inverse
    series of the loop's return difference (Newton iteration on power series); a
    trial is then their convolution with the inputs (FFT), followed by a pass
    over the samples at which the demand leaves the limits (:func:`_saturate`):
    each such sample fixes its excess ``s(q)``, which adds ``h_s(. - q) s(q)``
    to the later demand; this is exact because the demand does not depend on
    ``s`` of the same sample. No per-sample Python loop is left when no limit
    is hit.
    """

    def __init__(
        self,
        model: LinearModelSource,
        loop: InnerLoop,
        ch: _Channels,
        limits: tuple[float, float],
        p: int,
    ) -> None:
        dm = model.discrete_model()
        if np.any(dm.x0 != 0):
            raise ValueError("the lifted trial needs a plant that starts from the zero state")
        self.p, self.limits, self.u_col = p, limits, ch.u
        m = ch.n_inputs
        c_y = dm.c[[ch.y]]
        # plant: y = g_u * u + g_e * exogenous (Markov parameters, y(0) = 0)
        g = markov(dm.a, dm.b, c_y, p)[:, 0, :]
        # controller: demand = N w + k_y * y_measured + k_u * u (observer (20), law (16))
        a_obs = loop.Aa - loop.KL @ loop.Ca
        k_full = -np.r_[loop.Ks.ravel(), 1.0][None, :]
        k = markov(a_obs, np.column_stack([loop.KL[:, 0], loop.Ba[:, 0]]), k_full, p)[:, 0, :]
        k_y, k_u = k[:, 0], k[:, 1]
        # u = demand + s  =>  u = t * (N w + k_y * (g_e * exo + noise) + s),
        # t the inverse series of 1 - k_y * g_u - k_u (strictly causal loop, t(0) = 1).
        # Products of up to four sequences of length p: exact linear convolutions
        # with an FFT of length 4 p, cut to p samples at the end.
        nf = 4 * p
        fg = np.fft.rfft(g, nf, axis=0)
        fky = np.fft.rfft(k_y, nf)
        loop_gain = np.fft.irfft(fky * fg[:, ch.u], nf)[:p] + k_u
        t = _series_inverse(np.r_[1.0, -loop_gain[1:]], p)
        ft = np.fft.rfft(t, nf)
        # impulse responses of u and y to the channels [w, exogenous inputs, noise, s]
        fu = np.column_stack([loop.N * ft, (ft * fky)[:, None] * fg, ft * fky, ft])
        fy = fg[:, [ch.u]] * fu
        fy[:, 1 : m + 1] += fg
        h_u = np.fft.irfft(fu, nf, axis=0)[:p]
        h_y = np.fft.irfft(fy, nf, axis=0)[:p]
        h_d = h_u.copy()
        h_d[0, m + 2] -= 1.0  # demand = u - s
        self.n_fft = 2 * p
        self.h_s_demand = h_d[:, m + 2].copy()
        self.fft_y = np.fft.rfft(h_y[:, : m + 2], self.n_fft, axis=0)
        self.fft_d = np.fft.rfft(h_d[:, : m + 2], self.n_fft, axis=0)
        self.fft_s_y = np.fft.rfft(h_y[:, m + 2], self.n_fft)

    def __call__(self, w: np.ndarray, exo: np.ndarray, noise: np.ndarray) -> tuple[np.ndarray, ...]:
        p = self.p
        inputs = np.column_stack([w, exo, noise])
        inputs[:, 1 + self.u_col] = 0.0
        spec = np.fft.rfft(inputs, self.n_fft, axis=0)
        y = np.fft.irfft(np.sum(self.fft_y * spec, axis=1), self.n_fft)[:p]
        demand = np.fft.irfft(np.sum(self.fft_d * spec, axis=1), self.n_fft)[:p]
        lo, hi = self.limits
        excess = _saturate(demand, self.h_s_demand, lo, hi) if np.isfinite([lo, hi]).any() else None
        if excess is None or not excess.any():
            return y, demand.copy(), demand
        y = y + np.fft.irfft(self.fft_s_y * np.fft.rfft(excess, self.n_fft), self.n_fft)[:p]
        return y, demand + excess, demand


def simulate_trial(
    plant: Plant,
    loop: InnerLoop,
    w: np.ndarray,
    disturbance: TrialDisturbance,
    settings: TrialSettings | None = None,
    disturbance_segment: int = defaults.DISTURBANCE_SEGMENT,
) -> dict[str, np.ndarray]:
    """One trial of the inner loop with input ``w`` (K): true y (K), applied and asked u (W).

    Parameters
    ----------
    plant : Plant
        The plant; the lifted path is used if ``settings.fast`` and it offers one.
    loop : InnerLoop
        Control law and observer.
    w : ndarray, shape (P,)
        Input of the inner loop, K.
    disturbance : TrialDisturbance
        Heat flows, ambient temperature and noise of the trial.
    settings : TrialSettings, optional
        Actuator limits and the choice of path.
    disturbance_segment : int
        The disturbing Peltier element (must be an input of the plant).

    Returns
    -------
    dict
        ``y``, ``u``, ``u_demand``, each shape (P,).
    """
    settings = settings or TrialSettings()
    ch = _Channels(plant, loop, disturbance_segment)
    run = _runner(plant, loop, ch, settings, np.asarray(w).size)
    y, u, demand = run(np.asarray(w, float), ch.exogenous(disturbance), disturbance.noise)
    return {"y": y, "u": u, "u_demand": demand}


def _runner(plant: Plant, loop: InnerLoop, ch: _Channels, settings: TrialSettings, p: int):
    if settings.fast and isinstance(plant, LinearModelSource):
        if not np.any(plant.discrete_model().x0):  # superposition needs the zero start
            return _LiftedLoop(plant, loop, ch, settings.limits, p)
    return _loop_step(plant, loop, ch, settings.limits)


def _metrics(e: np.ndarray, e_meas: np.ndarray, u: np.ndarray, saturated: int) -> dict:
    return {
        "rms": float(np.sqrt(np.mean(e**2))),
        "rms_measured": float(np.sqrt(np.mean(e_meas**2))),
        "max_abs_e": float(np.max(np.abs(e))),
        "max_abs_u": float(np.max(np.abs(u))),
        "saturated": int(saturated),
    }


def run_trials(
    plant: Plant,
    loop: InnerLoop,
    qfilter: QFilter,
    learning: LearningFilter,
    reference: Reference,
    disturbances: DisturbanceSettings | None = None,
    settings: TrialSettings | None = None,
    *,
    out: str | os.PathLike[str] | None = None,
    config: Mapping[str, object] | None = None,
    designs: Mapping[str, object] | None = None,
    store: RunStore | None = None,
    progress: Callable[[Trial, int], None] | None = None,
) -> TrialRun:
    """Run K trials of the ILC law (23)-(25) against ``plant``.

    Parameters
    ----------
    plant : Plant
        The plant (its ``stop`` is called at the end, also after an error).
    loop : InnerLoop
        The inner loop (control law (16), observer (20), N).
    qfilter : QFilter
        The zero-phase Q-filter.
    learning : LearningFilter
        The learning filter L.
    reference : Reference
        The reference of every trial, K.
    disturbances : DisturbanceSettings, optional
        The disturbances of Section V (defaults: as in the paper).
    settings : TrialSettings, optional
        Number of trials, threshold, actuator limits.
    out : path-like, optional
        A run folder (made; must not hold a run already) in which everything is
        saved as it goes: ``config.json``, ``designs.json`` and every trial
        (:class:`~workbench.runstore.RunStore`). Not with ``store``.
    config : mapping, optional
        Extra entries for ``config.json`` (plant, design, backend, ...).
    designs : mapping, optional
        The designs, for ``designs.json``.
    store : RunStore, optional
        Each trial is written to it as soon as it is complete.
    progress : callable, optional
        Called as ``progress(trial, K)`` after each trial.

    Returns
    -------
    TrialRun
        The trials and their numbers, with ``run_dir`` set if ``out`` was
        given. If a trial raises (or Ctrl-C), the exception propagates and the
        store keeps every completed trial.
    """
    disturbances = disturbances or DisturbanceSettings()
    settings = settings or TrialSettings()
    if out is not None and store is not None:
        raise ValueError("give out or store, not both")
    result: TrialRun | None = None
    try:  # from the start: the plant is stopped whatever goes wrong
        if out is not None:
            from .runstore import RunStore

            store = RunStore(out)
            store.write_config(
                {
                    **dict(config or {}),
                    "plant": plant.describe().name,
                    "plant_details": plant.describe().details,
                    "trials": settings.to_dict(),
                    "disturbances": disturbances.to_dict(),
                    "reference": {"source": reference.source, "samples": reference.samples},
                    "sample_time": loop.model.sample_time,
                    "inner_loop": {"N": loop.N, "Ks": loop.Ks, "KL": loop.KL},
                    "qfilter": {"order": qfilter.order, "cutoff_hz": qfilter.cutoff_hz},
                    "learning_filter": learning.coefficients,
                }
            )
            store.write_designs(dict(designs or {}))
        ch = _Channels(plant, loop, disturbances.segment)
        ts = loop.model.sample_time
        if abs(reference.sample_time - ts) > 1e-9 * ts:
            raise OptionError(
                "reference", f"a reference sampled at {ts:g} s", reference.sample_time
            )
        r = np.asarray(reference.values, float)
        p = r.size
        dist = Disturbances(
            disturbances, settings.trials, p, ts, len(ch.heat), loop.model.input_segment
        )
        result = TrialRun(ch.name, settings)
        lo, hi = settings.limits
        run = _runner(plant, loop, ch, settings, p)
        v = np.zeros(p)
        for k in range(1, settings.trials + 1):
            interrupt.check()
            d = dist.trial(k)
            w = r + v
            y, u, demand = run(w, ch.exogenous(d), d.noise)
            y_meas = y + d.noise
            e, e_meas = r - y, r - y_meas
            saturated = int(np.count_nonzero((demand < lo) | (demand > hi)))
            signals = {
                "time": np.arange(p) * ts,
                "reference": r,
                "w": w,
                "v": v,
                "u": u,
                "u_demand": demand,
                "y": y,
                "y_measured": y_meas,
                "e": e,
                "e_measured": e_meas,
                "disturbance_heat_flow": d.heat_flows[:, disturbances.segment - 1],
                "theta_a": d.theta_a,
                "noise": d.noise,
            }
            trial = Trial(k, signals, _metrics(e, e_meas, u, saturated))
            result.trials.append(trial)
            if store is not None:
                store.write_trial(k, trial.signals, trial.metrics, {**SIGNALS, **METRICS})
            if progress is not None:
                progress(trial, settings.trials)
            v = qfilter.apply(v + learning.apply(e_meas))
    except KeyboardInterrupt:
        if store is not None:
            done = len(result.trials) if result is not None else 0
            store.close("interrupted", f"after {done} complete trials")
        raise
    except Exception as exc:
        if store is not None:
            store.close("failed", f"{type(exc).__name__}: {exc}")
        raise
    finally:
        plant.stop()
    if out is not None and store is not None:
        store.close("complete")
        result.run_dir = store.path
    return result


def run_to_folder(out: str | os.PathLike[str], *args: Any, **kwargs: Any) -> TrialRun:
    """:func:`run_trials` with everything saved as it goes in the run folder ``out``.

    ``run_to_folder(out, plant, loop, ...)`` is ``run_trials(plant, loop, ..., out=out)``:
    the other arguments (and ``config``, ``designs``, ``progress``) are those of
    :func:`run_trials`.

    Returns
    -------
    TrialRun
        With ``run_dir`` set to the folder.
    """
    return run_trials(*args, out=out, **kwargs)
