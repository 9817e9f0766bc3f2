"""
Live model validation, ROS-free: measured NPTS (and neonate) IMU against the open-loop model.

Whenever an IMU on the NPTS (``estimation.npts_topic``) or on the neonate / manikin
(``validation.neonate_topic``) is present, in either ``estimation.mode``, each is compared
with the model's *open-loop* prediction of what it measures (the estimator's outputs, never
the Kalman-corrected ones, which follow the measurement by construction):

* ``npts_vertical``: the NPTS IMU's vertical acceleration at ``estimation.npts_x_m`` ahead of
  the NPTS centre of mass against ``npts_z_acc - x_p npts_pitch_acc`` (m/s^2);
* ``npts_pitch``: its gyro's pitch rate against ``npts_pitch_acc``; the measured PSD is
  compared as ``(2 pi f)^2 S_rate`` (rad/s^2)^2/Hz, the conversion the offline analysis and
  the paper's Fig. 7 use (coherence is unchanged by it);
* ``neonate_vertical``: the neonate IMU's vertical acceleration against ``neonate_z_acc``.

The measured IMUs go through the same stage as the Kalman's NPTS IMU
(:class:`~npts_ros.estimation.npts_imu.NptsImuStream`: the floor IMU's mounting, lever arm,
the same gravity tracker) and are aligned to the floor predictions by stamp
(:class:`~npts_ros.estimation.aligned.StampAligner`: measured values interpolated at each
prediction's sample time, bounded wait). Each pair enters one rolling Welch estimator
(:class:`~npts_ros.vibration.psd.RollingWelch`, the node's PSD settings, with cross spectra).

At every completed segment, once the ring is full, each band ``[lo, hi]`` of
``validation.bands_hz`` gets:

* ``error_db = 10 log10(sum S_measured / sum S_predicted)`` over the band's bins (dB,
  positive: the vehicle moves more than the model says);
* ``coherence``: the mean over the band's bins of ``|S_mp|^2 / (S_mm S_pp)``.

A band is *judged* when its coherence is at least ``validation.coherence_min`` (below it the
measured motion is mostly sensor noise or input the model does not have, and its level says
nothing about the model); a judged band whose ``|error_db|`` exceeds ``validation.db_threshold``
*mismatches*. A mismatch lasting ``validation.warn_after_s`` of sample time without a matched
or unjudged evaluation in between is a warning, worded as ``model does not fit this vehicle:
NPTS vertical 6.1 dB above prediction 6-10 Hz for 60 s``. Everything depends on the stamps
only, so the node and ``replay`` (fed the whole record) give the same figures.

What it can detect (docs/kalman_and_options.md): the NPTS IMU sees the stretcher interface
(K1, K2, C1, C2) and the masses and geometry of the NPTS; a wrong mattress (k, c) moves the
NPTS motion by well under a dB, so only a neonate / manikin IMU shows it.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from npts_ros.config.schema import parse_bands
from npts_ros.errors import ParameterError
from npts_ros.estimation.aligned import StampAligner
from npts_ros.estimation.npts_imu import NptsImuStream
from npts_ros.imu.gravity import GRAVITY_CUTOFF_HZ
from npts_ros.imu.samples import NS_PER_S
from npts_ros.imu.stamps import DEFAULT_GAP_FACTOR
from npts_ros.vibration.psd import RollingWelch

#: Channels compared, in order, and their words in messages.
CHANNELS = ('npts_vertical', 'npts_pitch', 'neonate_vertical')
LABELS = {'npts_vertical': 'NPTS vertical', 'npts_pitch': 'NPTS pitch',
          'neonate_vertical': 'neonate vertical'}
#: Units of the compared quantities (the PSDs are in these squared per Hz).
UNITS = {'npts_vertical': 'm/s^2', 'npts_pitch': 'rad/s^2', 'neonate_vertical': 'm/s^2'}
#: Measured IMUs: ``npts`` (the NPTS IMU) and ``neonate`` (the neonate / manikin IMU).
SOURCES = {'npts': ('npts_vertical', 'npts_pitch'), 'neonate': ('neonate_vertical',)}
_IDENTITY = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))


@dataclasses.dataclass(frozen=True)
class ValidationConfig:
    """
    Settings of the validation (``validation.*``, and the node's ``psd.*`` for the spectra).

    :param bands_hz: frequency bands ``(lo, hi)``, Hz.
    :param db_threshold: a judged band off by more than this mismatches, dB.
    :param coherence_min: bands with less mean coherence are not judged.
    :param warn_after_s: a mismatch this long (sample time) is a warning, s.
    :param nperseg: Welch segment length, samples. :param noverlap: overlap (None: half).
    :param segments: segments averaged. :param window: window name. :param detrend: detrend.
    :param rotation: vehicle_from_sensor of the measured IMUs (the floor IMU's mounting).
    :param npts_x_m: NPTS IMU position ahead of the NPTS centre of mass, m.
    :param gravity_cutoff_hz: gravity tracker cutoff, Hz. :param max_wait_s: alignment
        wait, s. :param max_gap_s: measured samples further apart bracket nothing, s.
    :param gap_factor: predictions further apart than this many periods break the series.
    :param offsets_s: per measured IMU (``npts``, ``neonate``) the clock offset applied, s:
        its stamps run this far ahead of the floor's (:mod:`npts_ros.estimation.clock`).
    :param offset_warn_s: an uncompensated clock offset beyond this is a warning, s.
    """

    bands_hz: tuple[tuple[float, float], ...] = ((2.0, 6.0), (6.0, 10.0), (10.0, 16.0))
    db_threshold: float = 3.0
    coherence_min: float = 0.5
    warn_after_s: float = 60.0
    nperseg: int = 1000
    noverlap: int | None = None
    segments: int = 8
    window: str = 'hann'
    detrend: str | bool = 'constant'
    rotation: tuple[tuple[float, float, float], ...] = _IDENTITY
    npts_x_m: float = 0.0
    gravity_cutoff_hz: float = GRAVITY_CUTOFF_HZ
    max_wait_s: float = 0.25
    max_gap_s: float = 0.1
    gap_factor: float = DEFAULT_GAP_FACTOR
    offsets_s: Mapping[str, float] = dataclasses.field(default_factory=dict)
    offset_warn_s: float = 0.002

    def __post_init__(self) -> None:
        """Bands and thresholds that mean something."""
        if not self.bands_hz:
            raise ParameterError('validation.bands_hz: at least one band is needed')
        for lo, hi in self.bands_hz:
            if not (0.0 <= lo < hi):
                raise ParameterError(f'validation.bands_hz: band {lo}-{hi} Hz needs 0 <= LO < HI')
        if not self.db_threshold > 0.0:
            raise ParameterError(f'validation.db_threshold must be > 0 dB, got {self.db_threshold}')
        if not 0.0 <= self.coherence_min <= 1.0:
            raise ParameterError('validation.coherence_min must be in [0, 1], got '
                                 f'{self.coherence_min}')
        if not self.warn_after_s >= 0.0:
            raise ParameterError(f'validation.warn_after_s must be >= 0 s, got {self.warn_after_s}')


@dataclasses.dataclass(frozen=True)
class BandFigure:
    """
    One channel in one band, at the latest evaluation: ``error_db`` measured over predicted
    (dB), ``coherence`` (1), whether it is ``judged`` and a ``mismatch``, and for how long
    it has mismatched (``mismatch_s``, s of sample time; 0 when it matches).
    """

    channel: str
    band_hz: tuple[float, float]
    error_db: float
    coherence: float
    judged: bool
    mismatch: bool
    mismatch_s: float

    @property
    def key(self) -> str:
        """``npts_vertical 6-10 Hz``."""
        return f'{self.channel} {_band_text(self.band_hz)} Hz'


@dataclasses.dataclass(frozen=True)
class ValidationSnapshot:
    """
    The validation now: ``figures`` of the latest evaluation per channel and band,
    ``warning`` (None when the model fits or nothing is judged long enough), ``time_ns`` the
    newest evaluated sample time, ``evaluations`` so far, ``sources`` the measured IMUs seen
    (``npts``, ``neonate``) with their samples aligned.
    """

    figures: tuple[BandFigure, ...]
    warning: str | None
    time_ns: int | None
    evaluations: int
    sources: dict[str, int]


class _Check:
    """One measured IMU against the prediction of what it measures."""

    def __init__(self, source: str, config: ValidationConfig, *, history: bool) -> None:
        self.source = source
        self._keep_history = history
        self.channels = SOURCES[source]
        self._config = config
        position = (config.npts_x_m if source == 'npts' else 0.0, 0.0, 0.0)
        self._x_p = position[0]
        self._stream = NptsImuStream(rotation=config.rotation, position_m=position,
                                     gravity_cutoff_hz=config.gravity_cutoff_hz)
        self._aligner = StampAligner(max_wait_s=config.max_wait_s, max_gap_s=config.max_gap_s,
                                     startup_wait_s=5.0)
        self._offset_ns = int(round(config.offsets_s.get(source, 0.0) * NS_PER_S))
        self._welch: RollingWelch | None = None
        self._last_t: int | None = None
        self._period = math.nan
        self.aligned = 0
        # per channel: welch rows (predicted, measured); pitch measured is a rate
        n = len(self.channels)
        self._cross = tuple((2 * c, 2 * c + 1) for c in range(n))
        self._since: dict[tuple[str, int], int | None] = {
            (ch, b): None for ch in self.channels for b in range(len(config.bands_hz))}
        self.figures: dict[tuple[str, int], BandFigure] = {}
        self.history: list[tuple[int, NDArray[np.float64], NDArray[np.float64]]] = []
        self.evaluations = 0

    def push_measured(self, stamp_ns: ArrayLike, specific_force: ArrayLike,
                      angular_velocity: ArrayLike) -> tuple[NDArray[np.int64],
                                                            NDArray[np.float64]]:
        stamps, u = self._stream.push_inputs(stamp_ns, specific_force, angular_velocity)
        self._aligner.push_measured(stamps - self._offset_ns, u[:, :2])
        return stamps, u[:, 2]

    def set_offset(self, offset_s: float) -> None:
        new = int(round(offset_s * NS_PER_S))
        self._aligner.shift_measured(self._offset_ns - new)
        self._offset_ns = new

    def push_predictions(self, stamp_ns: NDArray[np.int64], outputs: NDArray[np.float64],
                         period_s: float, *, flushing: bool = False) -> list[tuple[int, bool]]:
        if len(stamp_ns):
            if self.source == 'npts':
                predicted = np.column_stack([outputs[:, 0] - self._x_p * outputs[:, 1],
                                             outputs[:, 1]])
            else:
                predicted = outputs[:, 2:3]
            self._aligner.push_floor(stamp_ns, [(row, float(period_s)) for row in predicted])
        starting = self._stream.holding and self._stream.newest_stamp_ns is not None
        released = self._aligner.release(flushing=flushing, starting=starting)
        return self._take(released)

    def _take(self, released: Sequence[tuple[int, object, NDArray[np.float64] | None, bool]]
              ) -> list[tuple[int, bool]]:
        """Contiguous aligned pairs into the Welch estimator, evaluated at each segment."""
        evaluated: list[tuple[int, bool]] = []
        rows: list[NDArray[np.float64]] = []
        stamps: list[int] = []
        for t, payload, z, _ in released:
            predicted, period = payload  # type: ignore[misc]
            if z is None or not self._contiguous(t, period):
                evaluated += self._push(rows, stamps)
                rows, stamps = [], []
                self._reset_series()
                if z is None:
                    continue
            self._last_t, self._period = t, period
            if self.source == 'npts':      # predicted v, measured v, predicted pitch acc, rate
                rows.append(np.array([predicted[0], z[0], predicted[1], z[1]]))
            else:
                rows.append(np.array([predicted[0], z[0]]))
            stamps.append(t)
        evaluated += self._push(rows, stamps)
        return evaluated

    def _contiguous(self, t: int, period: float) -> bool:
        if self._last_t is None:
            return True
        elapsed = (t - self._last_t) / NS_PER_S
        return 0.0 < elapsed <= self._config.gap_factor * period and \
            (not math.isfinite(self._period) or abs(period / self._period - 1.0) < 1e-3)

    def _reset_series(self) -> None:
        self._last_t = None
        if self._welch is not None:
            self._welch.reset()

    def _push(self, rows: list[NDArray[np.float64]], stamps: list[int]) -> list[tuple[int, bool]]:
        if not rows:
            return []
        cfg = self._config
        if self._welch is None or abs(self._welch.fs * self._period - 1.0) > 1e-3:
            self._welch = RollingWelch(1.0 / self._period, n_channels=2 * len(self.channels),
                                       nperseg=cfg.nperseg, noverlap=cfg.noverlap,
                                       n_segments=cfg.segments, window=cfg.window,
                                       detrend=cfg.detrend,  # type: ignore[arg-type]
                                       cross=self._cross)
        block = np.vstack(rows)
        self.aligned += len(block)
        out: list[tuple[int, bool]] = []
        pos = 0
        while pos < len(block):
            take = min(len(block) - pos, self._welch.to_next_segment)
            done = self._welch.push(block[pos:pos + take])
            pos += take
            if done and self._welch.ready:
                out.append((stamps[pos - 1], self._evaluate(stamps[pos - 1])))
        return out

    def _evaluate(self, t: int) -> bool:
        """Band figures now; returns whether any band mismatches."""
        assert self._welch is not None
        cfg = self._config
        f, psd = self._welch.psd()
        _, csd = self._welch.csd()
        errors = np.full((len(self.channels), len(cfg.bands_hz)), np.nan)
        coherences = np.full_like(errors, np.nan)
        any_mismatch = False
        for c, channel in enumerate(self.channels):
            predicted, measured = psd[2 * c], psd[2 * c + 1]
            coherence = np.abs(csd[c]) ** 2 / np.maximum(predicted * measured, 1e-300)
            if channel == 'npts_pitch':        # measured pitch rate -> pitch acceleration
                measured = (2.0 * np.pi * f) ** 2 * measured
            for b, (lo, hi) in enumerate(cfg.bands_hz):
                sel = (f >= lo) & (f <= hi)
                if not np.any(sel) or not np.sum(predicted[sel]) > 0.0:
                    continue
                error = 10.0 * math.log10(max(float(np.sum(measured[sel])), 1e-300)
                                          / float(np.sum(predicted[sel])))
                coh = float(np.mean(coherence[sel]))
                errors[c, b], coherences[c, b] = error, coh
                judged = coh >= cfg.coherence_min
                mismatch = judged and abs(error) > cfg.db_threshold
                key = (channel, b)
                if mismatch:
                    since = self._since[key]
                    if since is None:
                        since = self._since[key] = t
                    duration = (t - since) / NS_PER_S
                else:
                    self._since[key], duration = None, 0.0
                any_mismatch |= mismatch
                self.figures[key] = BandFigure(channel, (lo, hi), error, coh, judged, mismatch,
                                               duration)
        if self._keep_history:
            self.history.append((t, errors, coherences))
        self.evaluations += 1
        return any_mismatch


class ModelValidation:
    """
    The validation of the module docstring over the IMUs present (created on their first
    samples); the node and ``replay`` feed it the same way.

    :param config: settings.
    :param history: keep every evaluation for :meth:`summary` (the node, which runs for
        days, keeps only the latest figures and the mismatch timers).
    """

    def __init__(self, config: ValidationConfig | None = None, *, history: bool = True) -> None:
        """No IMU seen yet."""
        self._config = config or ValidationConfig()
        self._history = history
        self._checks: dict[str, _Check] = {}
        self._newest: int | None = None

    @property
    def config(self) -> ValidationConfig:
        """The settings."""
        return self._config

    def push_measured(self, source: str, stamp_ns: ArrayLike, specific_force: ArrayLike,
                      angular_velocity: ArrayLike
                      ) -> tuple[NDArray[np.int64], NDArray[np.float64]] | None:
        """
        Raw rows of the ``'npts'`` or ``'neonate'`` IMU (sensor frame, with gravity); returns
        the rows its input stage has ready, ``(own stamps, surge x'' m/s^2)`` (the clock
        offset's series, :mod:`npts_ros.estimation.clock`), None for no rows.
        """
        if source not in SOURCES:
            raise ParameterError(f'validation source must be one of {", ".join(SOURCES)}, '
                                 f'got {source!r}')
        if not len(np.atleast_1d(np.asarray(stamp_ns))):
            return None
        check = self._checks.get(source)
        if check is None:
            check = self._checks[source] = _Check(source, self._config,
                                                  history=self._history)
        return check.push_measured(stamp_ns, specific_force, angular_velocity)

    def set_offset(self, source: str, offset_s: float) -> None:
        """A new clock offset (s) of the ``source`` IMU, applied from now on."""
        self._config = dataclasses.replace(self._config,
                                           offsets_s={**self._config.offsets_s,
                                                      source: offset_s})
        check = self._checks.get(source)
        if check is not None:
            check.set_offset(offset_s)

    def push_predictions(self, stamp_ns: ArrayLike, outputs: ArrayLike, period_s: float) -> None:
        """The estimator's open-loop predictions (stamps, outputs (k, 3)) at ``period_s``."""
        self._push(stamp_ns, outputs, period_s, flushing=False)

    def flush(self) -> None:
        """Evaluate what still waits for the measured streams (the end of a record)."""
        self._push(np.empty(0, dtype=np.int64), np.empty((0, 3)), math.nan, flushing=True)

    def _push(self, stamp_ns: ArrayLike, outputs: ArrayLike, period_s: float, *,
              flushing: bool) -> None:
        stamps = np.atleast_1d(np.asarray(stamp_ns)).astype(np.int64)
        out = np.asarray(outputs, dtype=float).reshape(-1, 3)
        for check in self._checks.values():
            for t, _ in check.push_predictions(stamps, out, period_s, flushing=flushing):
                self._newest = t if self._newest is None else max(self._newest, t)

    def snapshot(self) -> ValidationSnapshot:
        """The latest figures and the warning, if any (module docstring)."""
        figures = tuple(check.figures[key] for check in self._checks.values()
                        for key in sorted(check.figures, key=lambda k: (CHANNELS.index(k[0]),
                                                                        k[1])))
        return ValidationSnapshot(
            figures=figures, warning=warning_text(figures, self._config.warn_after_s),
            time_ns=self._newest,
            evaluations=sum(c.evaluations for c in self._checks.values()),
            sources={s: c.aligned for s, c in self._checks.items()})

    def summary(self) -> dict[str, object]:
        """
        The figures for ``metrics.json``: settings, the latest figures, and per channel and
        band over the record the median error and coherence, the time mismatched and the
        longest mismatch; the warning texts with their sample times.
        """
        cfg = self._config
        snap = self.snapshot()
        channels: dict[str, object] = {}
        warnings: list[dict[str, object]] = []
        for source, check in self._checks.items():
            if not check.history:
                continue
            times = np.array([h[0] for h in check.history], dtype=np.int64)
            errors = np.stack([h[1] for h in check.history])
            coherences = np.stack([h[2] for h in check.history])
            hop_s = float(np.median(np.diff(times))) / NS_PER_S if len(times) > 1 else 0.0
            for c, channel in enumerate(check.channels):
                bands = []
                for b, band in enumerate(cfg.bands_hz):
                    err, coh = errors[:, c, b], coherences[:, c, b]
                    judged = coh >= cfg.coherence_min
                    mismatch = judged & (np.abs(err) > cfg.db_threshold)
                    longest, first_warn = _longest_run(times, mismatch, cfg.warn_after_s)
                    latest = check.figures.get((channel, b))
                    bands.append({
                        'band_hz': list(band),
                        'error_db': latest.error_db if latest else None,
                        'coherence': latest.coherence if latest else None,
                        'median_error_db': _finite(np.nanmedian(err)) if np.any(
                            np.isfinite(err)) else None,
                        'median_coherence': _finite(np.nanmedian(coh)) if np.any(
                            np.isfinite(coh)) else None,
                        'judged_fraction': float(np.mean(judged)),
                        'mismatch_fraction': float(np.mean(mismatch)),
                        'mismatch_s': float(np.count_nonzero(mismatch)) * hop_s,
                        'longest_mismatch_s': longest,
                        'warned': first_warn is not None,
                    })
                    if first_warn is not None:
                        k = int(first_warn)
                        figure = BandFigure(channel, band, float(err[k]), float(coh[k]), True,
                                            True, cfg.warn_after_s)
                        warnings.append({'time_s': int(times[k]) / NS_PER_S,
                                         'text': warning_text((figure,), cfg.warn_after_s)})
                channels[channel] = {'source': source, 'unit': UNITS[channel], 'bands': bands}
        return {
            'note': ('measured IMU against the open-loop model at its position: error_db = 10 '
                     'log10(measured / predicted band power), coherence the band mean; a band '
                     'is judged when coherence >= coherence_min and mismatches when '
                     '|error_db| > db_threshold; warned: a mismatch lasted warn_after_s'),
            'bands_hz': [list(b) for b in cfg.bands_hz], 'db_threshold': cfg.db_threshold,
            'coherence_min': cfg.coherence_min, 'warn_after_s': cfg.warn_after_s,
            'nperseg': cfg.nperseg, 'segments': cfg.segments,
            'evaluations': snap.evaluations, 'aligned_samples': snap.sources,
            'channels': channels, 'warning_now': snap.warning,
            'warnings': sorted(warnings, key=lambda w: w['time_s']),  # type: ignore[arg-type, return-value]
        }


def warning_text(figures: Sequence[BandFigure], warn_after_s: float) -> str | None:
    """
    ``model does not fit this vehicle: NPTS vertical 6.1 dB above prediction 6-10 Hz for
    60 s`` for the longest-lasting mismatch of at least ``warn_after_s``, None if none.
    """
    long = [f for f in figures if f.mismatch and f.mismatch_s >= warn_after_s]
    if not long:
        return None
    worst = max(long, key=lambda f: (f.mismatch_s, abs(f.error_db)))
    side = 'above' if worst.error_db > 0 else 'below'
    text = (f'model does not fit this vehicle: {LABELS[worst.channel]} '
            f'{abs(worst.error_db):.1f} dB {side} prediction {_band_text(worst.band_hz)} Hz '
            f'for {worst.mismatch_s:.0f} s')
    if len(long) > 1:
        text += f' (and {len(long) - 1} more band{"s" if len(long) > 2 else ""})'
    return text


def _band_text(band: tuple[float, float]) -> str:
    return f'{band[0]:g}-{band[1]:g}'


def _finite(value: float) -> float | None:
    return float(value) if math.isfinite(value) else None


def _longest_run(times: NDArray[np.int64], flags: NDArray[np.bool_],
                 warn_after_s: float) -> tuple[float, int | None]:
    """Longest run of True (s, from its first to its last evaluation) and where a run first
    reached ``warn_after_s`` (index), as the live timer counts."""
    longest, first, since = 0.0, None, None
    for k, flag in enumerate(flags.tolist()):
        if not flag:
            since = None
            continue
        if since is None:
            since = int(times[k])
        duration = (int(times[k]) - since) / NS_PER_S
        longest = max(longest, duration)
        if first is None and duration >= warn_after_s:
            first = k
    return longest, first


def validation_config(settings: object) -> ValidationConfig:
    """The :class:`ValidationConfig` of a :class:`~npts_ros.config.Settings` (``validation.*``,
    ``psd.*``, the floor mounting, ``estimation.npts_x_m``, ``estimation.max_wait_s``)."""
    v = settings.values()  # type: ignore[attr-defined]
    e = settings.estimator  # type: ignore[attr-defined]
    return ValidationConfig(
        bands_hz=parse_bands(str(v['validation.bands_hz'])),
        db_threshold=float(v['validation.db_threshold']),
        coherence_min=float(v['validation.coherence_min']),
        warn_after_s=float(v['validation.warn_after_s']),
        nperseg=e.psd_nperseg, noverlap=e.psd_noverlap, segments=e.psd_segments,
        window=e.psd_window, detrend=e.psd_detrend, rotation=e.mounting,
        npts_x_m=float(v['estimation.npts_x_m']), gravity_cutoff_hz=e.gravity_cutoff_hz,
        max_wait_s=float(v['estimation.max_wait_s']), gap_factor=e.gap_factor,
        offset_warn_s=float(v['validation.offset_warn_s']))
