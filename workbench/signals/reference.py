"""The reference of a trial: the wanted temperature at the measured midpoint.

The paper gives its reference (Fig. 7) only as a plot: a smooth temperature
profile for the midpoint of the second segment whose spectrum lies mostly at
low frequencies, starting and ending at the initial temperature (zero
boundary conditions). :func:`default_reference` is such a profile: a plateau of
4 K reached and left by raised-cosine transitions of about 7 minutes each, so
that 99.7 % of its energy lies below 0.002 Hz, a tenth of the Q-filter's
cutoff of 0.02 Hz. :func:`load_reference`
reads any profile from a CSV file; :class:`MimoReference` holds the references of m
channels (:func:`default_mimo_reference`, :func:`load_mimo_reference`).
"""

from __future__ import annotations

import csv
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..core import defaults
from ..core.errors import OptionError, check_int, check_positive, check_range

__all__ = [
    "Reference",
    "MimoReference",
    "default_reference",
    "default_mimo_reference",
    "load_mimo_reference",
    "load_reference",
    "read_columns",
    "profile",
    "DEFAULT_PROFILE",
]

#: The default profile: (fraction of the trial, temperature in K) at the ends of the
#: transitions; between two points with different temperatures a raised cosine.
DEFAULT_PROFILE: tuple[tuple[float, float], ...] = (
    (0.0, 0.0),
    (0.03, 0.0),
    (0.4, 4.0),
    (0.6, 4.0),
    (0.97, 0.0),
    (1.0, 0.0),
)


@dataclass(frozen=True)
class Reference:
    """A reference trial.

    Attributes
    ----------
    values : ndarray, shape (P,)
        Wanted midpoint temperature at samples 0 .. P-1, K (relative to the
        initial ambient temperature).
    sample_time : float
        T_s, s.
    source : str
        ``default`` or the CSV file it was read from.
    """

    values: np.ndarray
    sample_time: float
    source: str

    @property
    def samples(self) -> int:
        """Number of samples P."""
        return int(self.values.size)

    @property
    def time(self) -> np.ndarray:
        """Sample times, s."""
        return np.arange(self.samples) * self.sample_time

    def spectrum(self) -> tuple[np.ndarray, np.ndarray]:
        """One-sided amplitude spectrum: frequencies (Hz) and amplitudes (K)."""
        n = self.samples
        amp = np.abs(np.fft.rfft(self.values)) / n
        amp[1:] *= 2.0
        return np.fft.rfftfreq(n, self.sample_time), amp


def default_reference(
    samples: int = defaults.TRIAL_SAMPLES, sample_time: float = defaults.SAMPLE_TIME
) -> Reference:
    """The default reference: a 4 K plateau between smooth rise and fall (:data:`DEFAULT_PROFILE`).

    Parameters
    ----------
    samples : int
        Samples per trial (>= 20).
    sample_time : float
        T_s, s.
    """
    p = check_int("samples", samples, 20)
    ts = check_positive("sample_time", sample_time, "s")
    return Reference(profile(np.arange(p) / (p - 1)), ts, "default")


def profile(x: np.ndarray) -> np.ndarray:
    """:data:`DEFAULT_PROFILE` at the fractions ``x`` of a trial (in [0, 1]), K.

    Also the shape of every heated channel of the MIMO default reference
    (:func:`workbench.mimo.default_mimo_reference`).
    """
    x = np.asarray(x, float)
    values = np.zeros(x.shape)
    for (x0, y0), (x1, y1) in zip(DEFAULT_PROFILE[:-1], DEFAULT_PROFILE[1:], strict=True):
        inside = (x >= x0) & (x <= x1)
        frac = (x[inside] - x0) / (x1 - x0)
        values[inside] = y0 + (y1 - y0) * (0.5 - 0.5 * np.cos(np.pi * frac))
    return values


def load_reference(
    path: str | os.PathLike[str], sample_time: float = defaults.SAMPLE_TIME
) -> Reference:
    """Read a reference from a CSV file.

    The file has one value per line (K, one line per sample), or two columns
    ``time`` (s) and ``temperature`` (K) with times 0, T_s, 2 T_s, ...; a first
    line that is not numeric is taken as a header; lines starting with ``#``
    are comments.

    Parameters
    ----------
    path : path-like
        The CSV file.
    sample_time : float
        T_s, s: the time step the file must have if it has a time column.

    Raises
    ------
    OptionError
        ``reference``, for a missing file, a file that is not UTF-8 text, a
        value that is not a number, a wrong number of columns, fewer than 2
        samples or a time column that is not 0, T_s, 2 T_s, ...
    """
    ts = check_positive("sample_time", sample_time, "s")
    return Reference(read_columns(path, 1, ts)[:, 0].copy(), ts, str(Path(path)))


def read_columns(
    path: str | os.PathLike[str], columns: int = 1, sample_time: float = defaults.SAMPLE_TIME
) -> np.ndarray:
    """The references of a CSV file, shape (P, ``columns``), K.

    The file has ``columns`` values per line, or a time column (s, 0, T_s,
    2 T_s, ...) and then ``columns`` values; a first line that is not numeric
    is a header; lines starting with ``#`` are comments. The reader of
    :func:`load_reference` (one column) and of the MIMO references.

    Raises
    ------
    OptionError
        ``reference``, naming the file and what is wrong with it (as
        :func:`load_reference`).
    """
    ts = check_positive("sample_time", sample_time, "s")
    m = check_int("columns", columns, 1)
    p = Path(path)
    if not p.is_file():
        raise OptionError("reference", "an existing CSV file", str(path))
    try:
        with p.open(newline="", encoding="utf-8") as fh:
            rows = []
            for r in csv.reader(fh):
                if r and not r[0].lstrip().startswith("#"):
                    rows.append(r)
                    if len(rows) > defaults.MAX_REFERENCE_SAMPLES + 1:  # + a header
                        raise OptionError(
                            "reference",
                            f"a CSV file of at most {defaults.MAX_REFERENCE_SAMPLES} samples",
                            f"{p.name} (more lines)",
                        )
    except UnicodeDecodeError as exc:
        raise OptionError(
            "reference", "a UTF-8 text CSV file", f"{p.name} (byte {exc.start} is not UTF-8)"
        ) from None
    except (OSError, csv.Error) as exc:
        raise OptionError("reference", "a readable CSV file", f"{p.name} ({exc})") from None
    rows = [[c.strip() for c in r] for r in rows if any(c.strip() for c in r)]
    if rows and not _numeric(rows[0]):
        rows = rows[1:]  # header
    if len(rows) < 2:
        raise OptionError("reference", "a CSV file with at least 2 samples", f"{p.name}")
    width = len(rows[0])
    if width not in (m, m + 1):
        allowed = (
            "a CSV file of 1 column (K) or 2 columns (s, K)"
            if m == 1
            else f"a CSV file of {m} columns (K) or {m + 1} columns (s, then {m} K)"
        )
        raise OptionError("reference", allowed, f"{p.name}: {width}")
    data = np.empty((len(rows), width))
    for i, row in enumerate(rows):
        if len(row) != width or not _numeric(row):
            raise OptionError(
                "reference", f"{width} numeric column(s) on every line", f"{p.name}: {row}"
            )
        data[i] = [float(c) for c in row]
    if not np.all(np.isfinite(data)):
        raise OptionError("reference", "finite numbers only", f"{p.name}")
    if width == m + 1:
        expected = np.arange(len(rows)) * ts
        if not np.allclose(data[:, 0], expected, rtol=0, atol=1e-6 * ts):
            raise OptionError(
                "reference",
                f"a time column 0, {ts:g}, {2 * ts:g}, ... s (the sample time)",
                f"{p.name}: {data[:3, 0].tolist()}...",
            )
    return data[:, width - m :]


def _numeric(row: list[str]) -> bool:
    try:
        [float(c) for c in row]
    except ValueError:
        return False
    return True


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
