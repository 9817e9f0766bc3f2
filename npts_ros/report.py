"""
The offline report of a replay, ROS-free: ``predicted.csv``, ``metrics.json``, PSD plots.

ARCHITECTURE.md fixes the output folder; this module writes its files from arrays, so the
replay tool (and anyone else, e.g. ``fit``) produces the same files:

* :class:`PredictedCsvWriter` streams ``predicted.csv`` chunk by chunk (:data:`CSV_COLUMNS`;
  the time column is written exactly from integer nanoseconds), :func:`read_predicted_csv`
  reads it back;
* :func:`record_psd` is the whole-record Welch PSD of the paper's Section IV (Hann,
  1000-point segments, 50 % overlap, through :func:`npts_ros.vibration.psd.welch_psd`, the one PSD of
  the package), averaged over the contiguous runs of a record so that a gap or a restart is
  never bridged; :func:`choose_nperseg` is the documented fallback for short records;
* :func:`psd_peak_hz`, :func:`log_psd_rmse_db` (the paper's "root-mean-square error between
  the curves", in dB of the log PSD) and :func:`pitch_acc_psd_from_rate` (a gyro's pitch-rate
  PSD as pitch angular acceleration, ``(2 pi f)^2 S``) compare predicted with measured;
* :func:`plot_psd` draws one figure in the style of the paper's Figs. 6-8 (matplotlib, Agg);
* :func:`write_json` writes ``metrics.json`` with NaN/inf as ``null``.
"""

from __future__ import annotations

import dataclasses
import io
import json
import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from types import TracebackType
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from npts_ros.errors import InputError, ParameterError
from npts_ros.imu.samples import NS_PER_S
from npts_ros.vibration.psd import welch_psd

#: ``predicted.csv`` header (ARCHITECTURE.md), in this order.
CSV_COLUMNS = ('time_s', 'floor_z_acc', 'floor_x_acc', 'floor_pitch_rate', 'npts_z_acc',
               'npts_pitch_acc', 'neonate_z_acc')
#: SI unit of each CSV column.
CSV_UNITS = ('s', 'm/s^2', 'm/s^2', 'rad/s', 'm/s^2', 'rad/s^2', 'm/s^2')
#: Paper's Welch segment length, samples (Section IV).
PAPER_NPERSEG = 1000
#: Shortest segment :func:`choose_nperseg` accepts, samples.
MIN_NPERSEG = 32
#: Band of the predicted-vs-measured PSD error, Hz (0.5 Hz: ISO 2631-1's lower limit).
COMPARISON_BAND_HZ = (0.5, 30.0)
#: Lowest frequency considered for a PSD peak, Hz (below it: gravity tracking and drift).
PEAK_MIN_HZ = 0.5

# Columns of Predictions.floor, outputs -> CSV order (floor: z, pitch rate, x).
_FLOOR_TO_CSV = (0, 2, 1)
_VALUE_FORMAT = '%.10g'


# --- predicted.csv ----------------------------------------------------------------------

def prediction_table(floor: ArrayLike, outputs: ArrayLike) -> NDArray[np.float64]:
    """
    The six value columns of ``predicted.csv`` from the estimator's arrays.

    :param floor: (n, 3) ``[floor_z_acc, floor_pitch_rate, floor_x_acc]`` (estimator order).
    :param outputs: (n, 3) ``[npts_z_acc, npts_pitch_acc, neonate_z_acc]``.
    :returns: (n, 6) in :data:`CSV_COLUMNS` order without ``time_s``.
    """
    floor = np.asarray(floor, dtype=float).reshape(-1, 3)
    outputs = np.asarray(outputs, dtype=float).reshape(-1, 3)
    if len(floor) != len(outputs):
        raise InputError(f'floor has {len(floor)} rows, outputs {len(outputs)}')
    return np.column_stack([floor[:, _FLOOR_TO_CSV], outputs])


class PredictedCsvWriter:
    """
    Write ``predicted.csv`` incrementally: header once, then one row per prediction.

    ``time_s`` is printed from the integer stamp as ``sec.nanosec`` (exact, 9 decimals);
    values with 10 significant digits (relative rounding 5e-11, far below any IMU's noise).
    Rows are flushed to disk with every :meth:`write`, so an interrupted run leaves a
    readable file.

    :param path: file to create (overwritten).
    """

    def __init__(self, path: str | os.PathLike[str]) -> None:
        """Create the file and write the header row."""
        self.path = Path(path)
        self.rows = 0
        self._file: io.TextIOWrapper | None = self.path.open('w', encoding='ascii')
        self._file.write(','.join(CSV_COLUMNS) + '\n')
        self._file.flush()

    def __enter__(self) -> PredictedCsvWriter:
        """Return self."""
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 traceback: TracebackType | None) -> None:
        """Close the file however the block ends."""
        self.close()

    def write(self, stamp_ns: ArrayLike, floor: ArrayLike, outputs: ArrayLike) -> int:
        """
        Append rows; returns how many.

        :param stamp_ns: (n,) sample times, integer ns (>= 0).
        :param floor: (n, 3) estimator floor inputs (see :func:`prediction_table`).
        :param outputs: (n, 3) estimator outputs.
        """
        if self._file is None:
            raise InputError(f'{self.path} is closed')
        stamps = np.asarray(stamp_ns, dtype=np.int64).reshape(-1)
        values = prediction_table(floor, outputs)
        if len(stamps) != len(values):
            raise InputError(f'{len(stamps)} stamps for {len(values)} prediction rows')
        if not len(stamps):
            return 0
        if np.any(stamps < 0):
            raise InputError('predicted.csv needs stamps >= 0 ns')
        sec, nsec = np.divmod(stamps, NS_PER_S)
        table = np.column_stack([sec.astype(float), nsec.astype(float), values])
        fmt = '%d.%09d,' + ','.join([_VALUE_FORMAT] * values.shape[1])
        np.savetxt(self._file, table, fmt=fmt)
        self._file.flush()
        self.rows += len(stamps)
        return len(stamps)

    def close(self) -> None:
        """Close the file (idempotent)."""
        if self._file is not None:
            self._file.close()
            self._file = None


def read_predicted_csv(path: str | os.PathLike[str]) -> dict[str, NDArray[np.float64]]:
    """
    Read ``predicted.csv`` back: column name -> (n,) float array (``time_s`` in s).

    :raises InputError: the header is not :data:`CSV_COLUMNS`.
    """
    path = Path(path)
    with path.open(encoding='ascii') as stream:
        header = tuple(stream.readline().strip().split(','))
        if header != CSV_COLUMNS:
            raise InputError(f'{path}: header is {",".join(header)}, expected '
                             f'{",".join(CSV_COLUMNS)}')
        data = np.loadtxt(stream, delimiter=',', ndmin=2)
    data = data.reshape(-1, len(CSV_COLUMNS))
    return {name: data[:, i] for i, name in enumerate(CSV_COLUMNS)}


# --- whole-record PSD -------------------------------------------------------------------

@dataclasses.dataclass(frozen=True)
class PsdChoice:
    """
    Welch segmenting for a record (:func:`choose_nperseg`).

    ``nperseg`` None means no PSD can be estimated; ``note`` says why the paper's 1000 was
    not used (None when it was).
    """

    nperseg: int | None
    note: str | None


def choose_nperseg(samples: int, *, nperseg: int = PAPER_NPERSEG) -> PsdChoice:
    """
    Segment length for a record of ``samples`` contiguous samples.

    The paper's 1000 points whenever the record holds at least four segments' worth
    (``samples >= 4 nperseg``: seven 50 %-overlapping segments); otherwise the documented
    fallback ``nperseg = samples // 4`` (seven segments again, coarser resolution
    ``fs / nperseg``), and no PSD below :data:`MIN_NPERSEG` points.
    """
    if int(nperseg) != nperseg or nperseg < MIN_NPERSEG:
        raise ParameterError(f'nperseg must be an integer >= {MIN_NPERSEG}, got {nperseg}')
    if samples >= 4 * nperseg:
        return PsdChoice(int(nperseg), None)
    fallback = samples // 4
    if fallback < MIN_NPERSEG:
        return PsdChoice(None, f'record of {samples} contiguous samples is too short for a '
                               f'Welch PSD (needs >= {4 * MIN_NPERSEG})')
    return PsdChoice(fallback, f'record of {samples} contiguous samples < 4 x {nperseg}: '
                               f'nperseg = samples // 4 = {fallback} instead of the '
                               f"paper's {nperseg}")


@dataclasses.dataclass(frozen=True)
class RecordPsd:
    """
    Welch PSD of a whole record (:func:`record_psd`).

    ``f_hz`` (nfreq,); ``psd`` (channels, nfreq) one-sided density, (unit)^2/Hz; ``fs`` the
    rate used, Hz; ``nperseg``/``noverlap`` samples; ``segments`` averaged; ``runs_used`` and
    ``runs_skipped`` contiguous runs used and left out (too short or at another rate);
    ``samples_used`` the samples in the runs used.
    """

    f_hz: NDArray[np.float64]
    psd: NDArray[np.float64]
    fs: float
    nperseg: int
    noverlap: int
    segments: int
    runs_used: int
    runs_skipped: int
    samples_used: int

    @property
    def resolution_hz(self) -> float:
        """Bin spacing ``fs / nperseg``, Hz."""
        return self.fs / self.nperseg

    def info(self) -> dict[str, object]:
        """Settings for metrics.json (no arrays)."""
        return {'fs_hz': self.fs, 'nperseg': self.nperseg, 'noverlap': self.noverlap,
                'window': 'hann', 'detrend': 'constant', 'scaling': 'density',
                'resolution_hz': self.resolution_hz, 'segments': self.segments,
                'runs_used': self.runs_used, 'runs_skipped': self.runs_skipped,
                'samples_used': self.samples_used}


def contiguous_runs(stamp_ns: ArrayLike, *, fs: float,
                    gap_factor: float = 5.0) -> list[tuple[int, int]]:
    """
    ``[start, stop)`` index ranges of a record that contain no restart.

    A run ends where the stamp does not increase (a loop, a restart) or jumps by more than
    ``gap_factor`` periods ``1/fs`` (a gap: the estimator restarts there too).
    """
    stamps = np.asarray(stamp_ns, dtype=np.int64).reshape(-1)
    if not len(stamps):
        return []
    dt = np.diff(stamps)
    breaks = np.flatnonzero((dt <= 0) | (dt > gap_factor * NS_PER_S / fs)) + 1
    edges = np.concatenate([[0], breaks, [len(stamps)]])
    return [(int(a), int(b)) for a, b in zip(edges[:-1], edges[1:])]


def record_psd(stamp_ns: ArrayLike, x: ArrayLike, *, fs: float, nperseg: int,
               rate_tolerance: float = 0.01) -> RecordPsd | None:
    """
    Welch PSD of a record, channels along the last axis, averaged over its contiguous runs.

    Each run (:func:`contiguous_runs`) at least ``nperseg`` long whose own median period is
    within ``rate_tolerance`` of ``1/fs`` is estimated with :func:`npts_ros.vibration.psd.welch_psd`
    (Hann, 50 % overlap, constant detrend); the run PSDs are averaged weighted by their
    segment counts, which for one run is exactly ``welch_psd`` of the record.

    :param stamp_ns: (n,) sample times, ns.
    :param x: (n,) or (n, channels), SI units.
    :param fs: sample rate, Hz.
    :param nperseg: segment length (see :func:`choose_nperseg`).
    :returns: the PSD, or None when no run is long enough.
    """
    data = np.asarray(x, dtype=float)
    data = data.reshape(len(data), -1)
    stamps = np.asarray(stamp_ns, dtype=np.int64).reshape(-1)
    if len(stamps) != len(data):
        raise InputError(f'{len(stamps)} stamps for {len(data)} samples')
    noverlap = nperseg // 2
    hop = nperseg - noverlap
    total: NDArray[np.float64] | None = None
    f_hz: NDArray[np.float64] | None = None
    segments = used = skipped = samples = 0
    for start, stop in contiguous_runs(stamps, fs=fs):
        length = stop - start
        period_ns = float(np.median(np.diff(stamps[start:stop]))) if length > 1 else math.nan
        if length < nperseg or not abs(period_ns * fs / NS_PER_S - 1.0) <= rate_tolerance:
            skipped += 1
            continue
        f_hz, psd = welch_psd(data[start:stop].T, fs, nperseg=nperseg, noverlap=noverlap)
        count = 1 + (length - nperseg) // hop
        total = psd * count if total is None else total + psd * count
        segments += count
        used += 1
        samples += length
    if total is None or f_hz is None:
        return None
    return RecordPsd(f_hz=f_hz, psd=total / segments, fs=float(fs), nperseg=int(nperseg),
                     noverlap=noverlap, segments=segments, runs_used=used,
                     runs_skipped=skipped, samples_used=samples)


def psd_peak_hz(f_hz: ArrayLike, psd: ArrayLike, *, f_min: float = PEAK_MIN_HZ) -> float:
    """Frequency (Hz) of the PSD maximum above ``f_min`` (NaN if no bin lies above it)."""
    f = np.asarray(f_hz, dtype=float)
    p = np.asarray(psd, dtype=float)
    above = f > f_min
    if not np.any(above) or not np.any(np.isfinite(p[above])):
        return math.nan
    return float(f[above][int(np.nanargmax(p[above]))])


def pitch_acc_psd_from_rate(f_hz: ArrayLike, rate_psd: ArrayLike) -> NDArray[np.float64]:
    """
    Pitch angular-acceleration PSD from a pitch-rate PSD: ``(2 pi f)^2 S_rate(f)``.

    Differentiation multiplies a spectrum by ``j 2 pi f``, so the density by ``(2 pi f)^2``:
    (rad/s)^2/Hz in, (rad/s^2)^2/Hz out. This is how a measured gyro is compared with the
    predicted pitch acceleration (the paper's Fig. 7) without differentiating noisy samples.
    Window leakage of a strong narrow peak is then weighted by each bin's own frequency
    instead of the peak's, so within a few bins of such a peak the result differs from the
    PSD of the differentiated signal (one bin from a pure 1.5 Hz tone at 0.4 Hz resolution:
    about 5 dB); broadband content is unaffected.
    """
    f = np.asarray(f_hz, dtype=float)
    return (2.0 * np.pi * f) ** 2 * np.asarray(rate_psd, dtype=float)


def log_psd_rmse_db(f_a: ArrayLike, psd_a: ArrayLike, f_b: ArrayLike, psd_b: ArrayLike, *,
                    band_hz: tuple[float, float] = COMPARISON_BAND_HZ) -> float:
    """
    R.m.s. difference of two PSD curves in dB, ``10 log10`` of each, over a band.

    Curve ``b`` is interpolated (linearly in dB) onto ``a``'s bins inside ``band_hz`` and
    within both axes; NaN if no bin remains or a density is not positive there.

    :returns: ``sqrt(mean((10 log10 a - 10 log10 b)^2))``, dB.
    """
    fa, pa = np.asarray(f_a, dtype=float), np.asarray(psd_a, dtype=float)
    fb, pb = np.asarray(f_b, dtype=float), np.asarray(psd_b, dtype=float)
    lo = max(band_hz[0], fa[0], fb[0])
    hi = min(band_hz[1], fa[-1], fb[-1])
    inside = (fa >= lo) & (fa <= hi)
    if not np.any(inside) or np.any(pa[inside] <= 0) or np.any(pb[(fb >= lo) & (fb <= hi)] <= 0):
        return math.nan
    db_a = 10.0 * np.log10(pa[inside])
    db_b = np.interp(fa[inside], fb, 10.0 * np.log10(np.maximum(pb, np.finfo(float).tiny)))
    return float(np.sqrt(np.mean((db_a - db_b) ** 2)))


# --- plots ------------------------------------------------------------------------------

@dataclasses.dataclass(frozen=True)
class PsdCurve:
    """One curve of a PSD plot: axis (Hz), density, legend label, matplotlib style."""

    f_hz: NDArray[np.float64]
    psd: NDArray[np.float64]
    label: str
    style: Mapping[str, Any] = dataclasses.field(default_factory=dict)


def plot_psd(path: str | os.PathLike[str], curves: Sequence[PsdCurve], *, title: str,
             ylabel: str, f_max_hz: float, f_min_hz: float = 0.0,
             note: str | None = None) -> Path:
    """
    Draw PSD curves like the paper's Figs. 6-8: linear frequency, logarithmic density.

    :param path: PNG to write.
    :param curves: curves in legend order (zero or negative densities are not drawn).
    :param title: figure title.
    :param ylabel: density axis label with its unit.
    :param f_max_hz: right end of the frequency axis, Hz.
    :param f_min_hz: left end, Hz.
    :param note: small text under the axes (settings, caveats).
    """
    import matplotlib
    matplotlib.use('Agg')
    from matplotlib.figure import Figure

    fig = Figure(figsize=(7.0, 4.2), dpi=110)
    ax = fig.add_subplot()
    for curve in curves:
        keep = (curve.f_hz >= f_min_hz) & (curve.f_hz <= f_max_hz) & (curve.psd > 0)
        ax.semilogy(curve.f_hz[keep], curve.psd[keep], label=curve.label, **dict(curve.style))
    ax.set_xlim(f_min_hz, f_max_hz)
    ax.set_xlabel('frequency (Hz)')
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(True, which='both', alpha=0.3)
    if curves:
        ax.legend(fontsize='small')
    if note:
        fig.text(0.01, 0.01, note, fontsize=6.5, color='0.3')
    fig.tight_layout(rect=(0.0, 0.04 if note else 0.0, 1.0, 1.0))
    path = Path(path)
    fig.savefig(path)
    return path


# --- metrics.json -----------------------------------------------------------------------

def json_ready(value: object) -> object:
    """``value`` with numpy scalars/arrays as Python ones, tuples as lists, NaN/inf as None."""
    if isinstance(value, Mapping):
        return {str(k): json_ready(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_ready(v) for v in value]
    if isinstance(value, np.ndarray):
        return json_ready(value.tolist())
    if isinstance(value, np.generic):
        return json_ready(value.item())
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, Path):
        return str(value)
    return value


def write_json(path: str | os.PathLike[str], document: Mapping[str, object]) -> Path:
    """Write ``document`` as indented JSON (strict: no NaN), via a temporary file."""
    path = Path(path)
    text = json.dumps(json_ready(document), indent=2, allow_nan=False)
    temporary = path.with_name(path.name + '.tmp')
    temporary.write_text(text + '\n', encoding='utf-8')
    temporary.replace(path)
    return path
