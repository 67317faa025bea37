"""MIMO ILC trials: m references, m heaters, m sensors, trial after trial.

Trial k drives the plant from the same initial state with the m-channel
inner loop (:class:`~workbench.control.innerloop.InnerLoop`) and the ILC
input ``w_k = y_ref + v_k`` with ``v_{k+1} = Q(v_k + L e_k)``: ``e_k`` the
*measured* error of every channel over the whole previous trial, ``L`` the
m x m matrix of FIR filters ``(L e)(p) = sum_k L_k e(p + k)`` (samples beyond
the trial count as zero), Q the zero-phase filter on every channel. Within a
trial the loop runs sample by sample through the
:class:`~workbench.plants.Plant` protocol: the control law clipped to the
actuator limits of every heater, the observer fed with the applied heat flows
and the measured temperatures.

Disturbances as in :mod:`workbench.signals.disturbances`: the ambient drift over the
run, noise on every sensor (sensor j of trial k from the generator of the SISO
run's trial k, sensor 1 taking exactly the SISO noise), and the heat flow of a
Peltier element from a given trial on; if that element is one of the
controlled heaters, its heat flow adds to what the controller commands there
(an unknown input disturbance). With one channel and the SISO settings this
is the SISO trial of :mod:`workbench.runner.trials` (tested to 1e-6).

A run folder is written with :class:`workbench.runfolder.RunStore`: signals
per channel (``y_1``, ``u_1``, ...) and numbers per channel (``rms_1``, ...),
with the SISO run's guarantees (one owner by its lock, a live status, a
complete run never overwritten); an interrupted run is continued with
``resume`` (the checks of :func:`workbench.runner.trials.take_over`), with the result
of an uninterrupted run.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..control.innerloop import InnerLoop
from ..control.learning import LearningFilter
from ..control.qfilter import QFilter
from ..core import defaults, interrupt
from ..core.errors import OptionError, check_int, check_positive, check_range
from ..core.protocols import Plant
from ..runner.trials import METRICS as SISO_METRICS
from ..runner.trials import SIGNALS as SISO_SIGNALS
from ..runner.trials import RunSettings
from ..signals.disturbances import Disturbances, DisturbanceSettings
from ..signals.reference import DEFAULT_PROFILE, profile, read_columns

if TYPE_CHECKING:
    from ..runfolder import RunStore

__all__ = [
    "MimoReference",
    "MimoTrialSettings",
    "MimoTrial",
    "MimoTrialRun",
    "default_mimo_reference",
    "load_mimo_reference",
    "run_mimo_trials",
    "rod_profiles",
    "check_plant_spec",
    "SIGNALS",
    "METRICS",
]

#: Per-channel signals (stored as ``<name>_<j>``): name -> (unit, meaning).
SIGNALS: dict[str, tuple[str, str]] = {
    "reference": ("K", "reference of midpoint j"),
    "w": ("K", "input w = y_ref + v of channel j of the inner loop"),
    "v": ("K", "ILC signal v of channel j"),
    "u": ("W", "applied heat flow of heater j"),
    "u_demand": ("W", "heat flow of heater j asked for by the control law, before the limits"),
    "y": ("K", "true temperature of midpoint j"),
    "y_measured": ("K", "measured temperature of midpoint j"),
    "e": ("K", "true tracking error of channel j"),
    "e_measured": ("K", "measured tracking error of channel j, used by the ILC law"),
    "noise": ("K", "measurement noise of sensor j"),
}
#: Signals common to all channels (as in a SISO trial).
COMMON: dict[str, tuple[str, str]] = {
    name: SISO_SIGNALS[name] for name in ("time", "theta_a", "disturbance_heat_flow")
}
#: Per-channel numbers (``<name>_<j>``), those of a SISO trial, and the whole-trial
#: ``rms_total``, ``rms_max``.
METRICS: dict[str, tuple[str, str]] = dict(SISO_METRICS)


@dataclass(frozen=True)
class MimoReference:
    """References of all channels.

    Attributes
    ----------
    values : ndarray, shape (P, m)
        Wanted midpoint temperatures, K (relative to the initial ambient temperature).
    sample_time : float
        T_s, s.
    source : str
        ``default`` or the CSV file.
    """

    values: np.ndarray
    sample_time: float
    source: str

    @property
    def samples(self) -> int:
        """Number of samples P."""
        return int(self.values.shape[0])

    @property
    def channels(self) -> int:
        """Number of channels m."""
        return int(self.values.shape[1])


def default_mimo_reference(
    samples: int = defaults.TRIAL_SAMPLES,
    sample_time: float = defaults.SAMPLE_TIME,
    channels: int = 4,
    height: float = 4.0,
) -> MimoReference:
    """The default profile: the first half of the segments heated, then the second half.

    In the first half of the trial the first ``ceil(m / 2)`` midpoints (1 and 2
    of four) follow the SISO default shape (raised-cosine rise to ``height``,
    plateau, fall) while the others stay at the ambient temperature; in the
    second half the roles reverse. All energy lies far below the Q cutoff,
    as in Fig. 7.

    Parameters
    ----------
    samples : int
        P (>= 40).
    sample_time : float
        T_s, s.
    channels : int
        m (>= 1).
    height : float
        Plateau, K.
    """
    p = check_int("samples", samples, 40)
    ts = check_positive("sample_time", sample_time, "s")
    m = check_int("channels", channels, 1)
    height = check_range("height", height, -50.0, 50.0, unit="K")
    values = np.zeros((p, m))
    half = p // 2
    peak = max(v for _, v in DEFAULT_PROFILE)
    first, second = (
        profile(np.linspace(0, 1, half)) * (height / peak),
        profile(np.linspace(0, 1, p - half)) * (height / peak),
    )
    lead = (m + 1) // 2
    values[:half, :lead] = first[:, None]
    values[half:, lead:] = second[:, None]
    if m == 1:  # one channel: heated in both halves
        values[half:, 0] = second
    return MimoReference(values, ts, "default")


def load_mimo_reference(
    path: str | os.PathLike[str], channels: int = 4, sample_time: float = defaults.SAMPLE_TIME
) -> MimoReference:
    """Read references from a CSV file: m columns (K), or a time column (s) and m columns.

    A first line that is not numeric is a header; lines starting with ``#`` are
    comments (the reader of :func:`workbench.signals.reference.load_reference`).

    Raises
    ------
    OptionError
        ``reference``, naming the file and what is wrong with it.
    """
    ts = check_positive("sample_time", sample_time, "s")
    m = check_int("channels", channels, 1)
    return MimoReference(read_columns(path, m, ts).copy(), ts, str(Path(path)))


@dataclass(frozen=True)
class MimoTrialSettings(RunSettings):
    """How a MIMO run goes (the checks of :class:`workbench.runner.trials.RunSettings`).

    Parameters
    ----------
    trials : int
        Number of trials (1 to 1000).
    threshold : float
        RMS (K) below which a channel counts as converged.
    u_min, u_max : float or None
        Actuator limits of every controlled heater, W (None: none).
    """

    u_min: float | None = None
    u_max: float | None = None


@dataclass(frozen=True)
class MimoTrial:
    """One trial: signals (P, m) per name, and numbers.

    Attributes
    ----------
    k : int
        Trial number, from 1.
    signals : dict of str to ndarray
        Each name of :data:`SIGNALS` as (P, m) and each of :data:`COMMON` as (P,).
    metrics : dict of str to ndarray or float
        Each name of :data:`METRICS` per channel (m,); ``rms_total`` over all channels.
    """

    k: int
    signals: dict[str, np.ndarray]
    metrics: dict[str, np.ndarray]

    def flat(self) -> tuple[dict[str, np.ndarray], dict[str, float]]:
        """Signals and numbers with one entry per channel (``y_1``, ``rms_1``, ...)."""
        sig: dict[str, np.ndarray] = {}
        for name, value in self.signals.items():
            if name in SIGNALS:
                for j in range(value.shape[1]):
                    sig[f"{name}_{j + 1}"] = value[:, j]
            else:
                sig[name] = value
        met: dict[str, float] = {}
        for name, value in self.metrics.items():
            arr = np.atleast_1d(value)
            if name in METRICS:
                for j, v in enumerate(arr):
                    met[f"{name}_{j + 1}"] = float(v)
            else:
                met[name] = float(arr[0])
        return sig, met


def _descriptions(m: int) -> dict[str, tuple[str, str]]:
    out = dict(COMMON)
    for table in (SIGNALS, METRICS):
        for name, (unit, text) in table.items():
            for j in range(1, m + 1):
                out[f"{name}_{j}"] = (
                    unit,
                    text.replace("channel j", f"channel {j}").replace(" j", f" {j}"),
                )
    out["rms_total"] = ("K", "RMS of the true tracking error over all channels")
    out["rms_max"] = ("K", "largest RMS of a channel's true tracking error")
    return out


@dataclass
class MimoTrialRun:
    """The trials of a MIMO run.

    Attributes
    ----------
    plant : str
        Plant name.
    settings : MimoTrialSettings
        How the run went.
    trials : list of MimoTrial
        The completed trials.
    run_dir : Path or None
        The run folder, if saved.
    """

    plant: str
    settings: MimoTrialSettings
    trials: list[MimoTrial] = field(default_factory=list)
    run_dir: Path | None = None

    def metric(self, name: str) -> np.ndarray:
        """A number per trial and channel, shape (K, m) (or (K,) for ``rms_total``)."""
        return np.array([np.asarray(t.metrics[name]) for t in self.trials])

    @property
    def trials_to_threshold(self) -> list[int | None]:
        """Per channel, the first trial with RMS below the threshold."""
        rms = self.metric("rms")
        out: list[int | None] = []
        for j in range(rms.shape[1]):
            below = np.flatnonzero(rms[:, j] < self.settings.threshold)
            out.append(int(self.trials[below[0]].k) if below.size else None)
        return out

    def summary(self) -> dict[str, object]:
        """Per-trial, per-channel numbers."""
        out: dict[str, object] = {name: self.metric(name).tolist() for name in METRICS}
        out["rms_total"] = self.metric("rms_total").tolist()
        out["trials_to_threshold"] = self.trials_to_threshold
        return out


class _Channels:
    """Where the controlled heaters, the ambient input and the sensors are in the plant."""

    def __init__(self, plant: Plant, loop: InnerLoop) -> None:
        info = plant.describe()
        names = [s.name for s in info.inputs]
        outs = [s.name for s in info.outputs]
        model = loop.model
        for name in (*model.input_names, "theta_a"):
            if name not in names:
                raise OptionError("plant", f"a plant with an input {name}", info.name)
        for name in model.output_names:
            if name not in outs:
                raise OptionError("plant", f"a plant with an output {name}", info.name)
        if abs(info.sample_time - model.sample_time) > 1e-9 * model.sample_time:
            raise OptionError(
                "plant", f"a plant with sample time {model.sample_time:g} s", info.sample_time
            )
        self.heat = {int(n.split("_")[1]): i for i, n in enumerate(names) if n.startswith("Qdot_")}
        self.n_inputs = len(names)
        self.u = np.array([names.index(n) for n in model.input_names])
        self.theta_a = names.index("theta_a")
        self.y = np.array([outs.index(n) for n in model.output_names])
        self.name = info.name


def check_plant_spec(spec: str) -> str:
    """Refuse, before any work, a plant that cannot have all four heaters and sensors.

    Raises
    ------
    OptionError
        ``plant``, unless ``spec`` is ``pde``, ``midr:M`` or ``fmu:PATH``.
    """
    kind = str(spec).partition(":")[0].strip().lower()
    if kind not in ("pde", "midr", "fmu"):
        raise OptionError(
            "plant",
            "pde, midr:M or fmu:PATH for MIMO trials (a plant with every heater and sensor)",
            spec,
        )
    return spec


def _noise(settings: DisturbanceSettings, k: int, p: int, m: int) -> np.ndarray:
    """Noise of every sensor in trial k, (P, m): sensor 1 is the SISO run's noise of trial k."""
    rng = np.random.default_rng(np.random.SeedSequence(settings.seed, spawn_key=(k,)))
    return settings.noise_std * rng.standard_normal((m, p)).T


def run_mimo_trials(
    plant: Plant,
    loop: InnerLoop,
    qfilter: QFilter,
    learning: LearningFilter,
    reference: MimoReference,
    disturbances: DisturbanceSettings | None = None,
    settings: MimoTrialSettings | None = None,
    *,
    out: str | os.PathLike[str] | RunStore | None = None,
    config: Mapping[str, object] | None = None,
    designs: Mapping[str, object] | None = None,
    progress: Callable[[MimoTrial, int], None] | None = None,
    resume: str | os.PathLike[str] | None = None,
) -> MimoTrialRun:
    """Run K MIMO ILC trials against ``plant``.

    Parameters
    ----------
    plant : Plant
        The plant (stopped at the end, also after an error or Ctrl-C).
    loop : InnerLoop
        Control law, observer, N.
    qfilter : QFilter
        The zero-phase Q-filter (every channel).
    learning : LearningFilter
        L (m x m).
    reference : MimoReference
        References, (P, m), K.
    disturbances : DisturbanceSettings, optional
        Ambient drift, noise (every sensor), disturbing heat flow.
    settings : MimoTrialSettings, optional
        Trials, threshold, actuator limits of every heater.
    out : path-like or RunStore, optional
        Run folder written as the run goes (:class:`workbench.runfolder.RunStore`),
        or a store the caller opened on it (before its design). Not with ``resume``.
    config, designs : mapping, optional
        Extra entries for ``config.json`` and ``designs.json``.
    progress : callable, optional
        ``progress(trial, K)`` after each trial.
    resume : path-like, optional
        The run folder of an interrupted MIMO run with the same settings: its
        complete trials are kept and the run goes on from the next one, with
        ``v`` restored from the last; the noise of trial k depends on the seed
        and k only, so the result is that of an uninterrupted run.

    Returns
    -------
    MimoTrialRun
        The trials (with those of a resumed folder); ``run_dir`` set if saved.

    Raises
    ------
    OptionError
        For a plant without the loop's channels, a reference of other channels
        or sample time, or a run folder that cannot be resumed as this run.
    """
    if out is not None and resume is not None:
        raise ValueError("give one of out and resume")
    disturbances = disturbances or DisturbanceSettings()
    settings = settings or MimoTrialSettings()
    store: RunStore | None = None
    result: MimoTrialRun | None = None
    try:
        ch = _Channels(plant, loop)
        m = loop.m
        if reference.channels != m or learning.m != m:
            raise OptionError(
                "reference", f"{m} channels, as the loop and L have", reference.channels
            )
        ts = loop.sample_time
        if abs(reference.sample_time - ts) > 1e-9 * ts:
            raise OptionError(
                "reference", f"a reference sampled at {ts:g} s", reference.sample_time
            )
        segments = len(ch.heat)
        if disturbances.segment > segments:
            raise OptionError(
                "disturbance_segment", f"a segment from 1 to {segments}", disturbances.segment
            )
        r = np.asarray(reference.values, float)
        p = r.shape[0]
        if settings.trials * p * m > defaults.MAX_RUN_SAMPLES:  # the run keeps every signal
            most = max(1, defaults.MAX_RUN_SAMPLES // (p * m))
            raise OptionError(
                "trials",
                f"at most {most} for a reference of {p} samples of {m} channels (trials x "
                f"samples x channels <= {defaults.MAX_RUN_SAMPLES})",
                settings.trials,
            )
        model = loop.model
        run_config = {
            **dict(config or {}),
            "kind": "mimo",
            "plant": plant.describe().name,
            "plant_details": plant.describe().details,
            "channels": {"inputs": list(model.input_names), "outputs": list(model.output_names)},
            "model": {
                "order": model.model.order,
                "input_segments": list(model.input_segments),
                "output_segments": list(model.output_segments),
            },
            "trials": settings.to_dict(),
            "disturbances": disturbances.to_dict(),
            "reference": {"source": reference.source, "samples": reference.samples},
            "sample_time": ts,
            "inner_loop": {"N": loop.N, "Ks": loop.Ks, "KL": loop.KL},
            "qfilter": {"order": qfilter.order, "cutoff_hz": qfilter.cutoff_hz},
            "learning_filter": {"powers": learning.powers, "taps": learning.coefficients},
        }
        done: list[MimoTrial] = []
        if resume is not None:
            store, done = _reopen(resume, run_config, r)
        elif out is not None:
            from ..runfolder import RunStore

            store = out if isinstance(out, RunStore) else RunStore(out)
            store.write_config(run_config)
            store.write_designs(dict(designs or {}))
        other = next(s for s in range(1, segments + 2) if s != disturbances.segment)
        dist = Disturbances(disturbances, settings.trials, p, ts, segments, other)
        lo, hi = settings.limits
        Aa, Ba, KL, Ca, N, G = loop.Aa, loop.Ba, loop.KL, loop.Ca, loop.N, loop.gain
        A_obs = Aa - KL @ Ca
        result = MimoTrialRun(ch.name, settings, list(done))
        v = np.zeros((p, m))
        if done:
            last = done[-1].signals
            v = qfilter.apply(last["v"] + learning.apply(last["e_measured"]))
        desc = _descriptions(m)
        for k in range(len(done) + 1, settings.trials + 1):
            interrupt.check()
            d = dist.trial(k)
            noise = _noise(disturbances, k, p, m)
            exo = np.zeros((p, ch.n_inputs))
            for seg, col in ch.heat.items():
                exo[:, col] = d.heat_flows[:, seg - 1]
            exo[:, ch.theta_a] = d.theta_a
            w = r + v
            Nw = w @ N.T
            y_true = np.empty((p, m))
            u_app = np.empty((p, m))
            u_dem = np.empty((p, m))
            zhat = np.zeros(loop.n + m)
            out_y = np.asarray(plant.reset(), float)
            for i in range(p):
                interrupt.check()
                y = out_y[ch.y]
                y_true[i] = y
                demand = Nw[i] - G @ zhat
                u = np.clip(demand, lo, hi)
                zhat = A_obs @ zhat + Ba @ u + KL @ (y + noise[i])
                inputs = exo[i].copy()
                inputs[ch.u] += u
                u_dem[i], u_app[i] = demand, u
                out_y = np.asarray(plant.step(inputs), float)
            y_meas = y_true + noise
            e, e_meas = r - y_true, r - y_meas
            sat = np.count_nonzero((u_dem < lo) | (u_dem > hi), axis=0)
            signals = {
                "time": np.arange(p) * ts,
                "theta_a": d.theta_a,
                "disturbance_heat_flow": d.heat_flows[:, disturbances.segment - 1],
                "reference": r,
                "w": w,
                "v": v,
                "u": u_app,
                "u_demand": u_dem,
                "y": y_true,
                "y_measured": y_meas,
                "e": e,
                "e_measured": e_meas,
                "noise": noise,
            }
            trial = MimoTrial(k, signals, _metrics(e, e_meas, u_app, sat))
            result.trials.append(trial)
            if store is not None:
                sig, met = trial.flat()
                store.write_trial(k, sig, met, desc)
            if progress is not None:
                progress(trial, settings.trials)
            v = qfilter.apply(v + learning.apply(e_meas))
    except KeyboardInterrupt:
        interrupt.clear()  # acted on here: the next run of a library user starts clean
        if store is not None:
            done_k = len(result.trials) if result is not None else 0
            store.close("interrupted", f"after {done_k} complete trials")
        raise
    except BaseException as exc:
        if store is not None:
            store.close("failed", f"{type(exc).__name__}: {exc}")
        raise
    finally:
        plant.stop()
    if store is not None:
        store.close("complete")
        result.run_dir = Path(store.path)
    return result


def _metrics(e: np.ndarray, e_meas: np.ndarray, u: np.ndarray, sat: np.ndarray) -> dict:
    """The numbers of :data:`METRICS` per channel, and ``rms_total``, ``rms_max``."""
    rms = np.sqrt(np.mean(e**2, axis=0))
    return {
        "rms": rms,
        "rms_measured": np.sqrt(np.mean(e_meas**2, axis=0)),
        "max_abs_e": np.abs(e).max(axis=0),
        "max_abs_u": np.abs(u).max(axis=0),
        "saturated": np.asarray(sat, float),
        "rms_total": np.array(float(np.sqrt(np.mean(e**2)))),
        "rms_max": np.array(float(rms.max())),
    }


def _reopen(
    path: str | os.PathLike[str], run_config: Mapping[str, object], r: np.ndarray
) -> tuple[RunStore, list[MimoTrial]]:
    """Take an interrupted MIMO run folder over; return its store and its complete trials.

    Raises
    ------
    OptionError
        ``resume``: not a MIMO run folder, or one that cannot be resumed as this
        run (:func:`workbench.runner.trials.take_over`).
    """
    import json

    from ..runner.trials import take_over

    m = r.shape[1]
    try:
        kind = json.loads((Path(path) / "config.json").read_text()).get("kind")
    except (OSError, ValueError, AttributeError):
        kind = None
    if kind != "mimo":
        raise OptionError("resume", "a run folder of MIMO trials", str(path))

    def same(first: Mapping[str, np.ndarray]) -> bool:
        return all(
            f"reference_{j + 1}" in first and np.array_equal(first[f"reference_{j + 1}"], r[:, j])
            for j in range(m)
        )

    store, stored = take_over(path, run_config, same)
    trials = [
        _unflatten(k, sig, stored.metrics[k], m)
        for k, sig in zip(stored.trial_numbers, stored.trials, strict=True)
    ]
    return store, trials


def _unflatten(
    k: int, sig: Mapping[str, np.ndarray], met: Mapping[str, float], m: int
) -> MimoTrial:
    """A :class:`MimoTrial` from the per-channel entries of a run folder (inverse of ``flat``)."""
    signals = {name: np.asarray(sig[name], float) for name in COMMON}
    for name in SIGNALS:
        signals[name] = np.column_stack([np.asarray(sig[f"{name}_{j}"]) for j in range(1, m + 1)])
    metrics = {name: np.array([met[f"{name}_{j}"] for j in range(1, m + 1)]) for name in METRICS}
    for name in ("rms_total", "rms_max"):
        metrics[name] = np.array(float(met[name]))
    return MimoTrial(k, signals, metrics)


def rod_profiles(
    rod: object,
    trial: MimoTrial,
    instants: Sequence[float],
    input_segments: Sequence[int],
    disturbance_segment: int | None = None,
    cells_per_segment: int = defaults.PDE_CELLS_PER_SEGMENT,
) -> tuple[np.ndarray, np.ndarray]:
    """The temperature along the rod at ``instants`` (s) of a trial, from the applied inputs.

    The trial's applied heat flows and ambient temperature are replayed on the
    finite-volume model of the PDE (:class:`workbench.plants.pde.FiniteVolume`,
    with the ``pde`` plant's cells by default, so that on that plant the profile
    passes through the true sensor readings), which gives the temperature of
    every cell, not only at the sensors.

    Returns
    -------
    z : ndarray, shape (n,)
        Cell centres, m.
    theta : ndarray, shape (len(instants), n)
        Temperatures, K.
    """
    from ..plants.model import zoh
    from ..plants.pde import FiniteVolume

    fv = FiniteVolume(cells_per_segment)
    a, b, _ = fv.matrices(rod)  # type: ignore[arg-type]
    sig = trial.signals
    t = sig["time"]
    ts = float(t[1] - t[0]) if t.size > 1 else 1.0
    ad, bd = zoh(a, b, ts)
    segs = b.shape[1] - 1
    inputs = np.zeros((t.size, segs + 1))
    for j, seg in enumerate(input_segments):
        inputs[:, seg - 1] += sig["u"][:, j]
    if disturbance_segment is not None:
        inputs[:, disturbance_segment - 1] += sig["disturbance_heat_flow"]
    inputs[:, segs] = sig["theta_a"]
    want = sorted({int(round(s / ts)) for s in instants if 0 <= s / ts < t.size})
    x = np.zeros(a.shape[0])
    out = []
    for i in range(t.size):
        if i in want:
            out.append(x.copy())
        x = ad @ x + bd @ inputs[i]
    n = a.shape[0]
    z = (np.arange(n) + 0.5) * rod.length / n  # type: ignore[attr-defined]
    return z, np.array(out)
