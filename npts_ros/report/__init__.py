"""
The offline report of a replay, ROS-free: ``predicted.csv``, ``metrics.json``, PSD plots.

Its files are written from arrays, so the replay tool (and anyone else, e.g. ``fit``)
produces the same files. One idea per module:

* :mod:`~npts_ros.report.csv`: ``predicted.csv`` written chunk by chunk and read back;
* :mod:`~npts_ros.report.spectra`: whole-record Welch PSDs over contiguous runs, PSD peaks,
  the dB distance of two PSDs, pitch acceleration from a gyro's rate PSD;
* :mod:`~npts_ros.report.plots`: the paper-style PSD figure (matplotlib, imported only when
  a figure is drawn);
* :mod:`~npts_ros.report.metrics`: ``metrics.json``.
"""

from npts_ros.report.csv import (
    CSV_COLUMNS,
    CSV_UNITS,
    PARTIAL_PREFIX,
    PredictedCsvWriter,
    partial_reason,
    prediction_table,
    read_predicted_csv,
)
from npts_ros.report.metrics import json_ready, write_json
from npts_ros.report.plots import PsdCurve, plot_psd
from npts_ros.report.spectra import (
    COMPARISON_BAND_HZ,
    MIN_NPERSEG,
    PAPER_NPERSEG,
    PEAK_MIN_HZ,
    PsdChoice,
    PsdSettings,
    RecordPsd,
    choose_nperseg,
    contiguous_runs,
    log_psd_rmse_db,
    pitch_acc_psd_from_rate,
    psd_peak_hz,
    record_psd,
)

__all__ = [
    'COMPARISON_BAND_HZ',
    'CSV_COLUMNS',
    'CSV_UNITS',
    'MIN_NPERSEG',
    'PAPER_NPERSEG',
    'PARTIAL_PREFIX',
    'PEAK_MIN_HZ',
    'PredictedCsvWriter',
    'PsdChoice',
    'PsdCurve',
    'PsdSettings',
    'RecordPsd',
    'choose_nperseg',
    'contiguous_runs',
    'json_ready',
    'log_psd_rmse_db',
    'partial_reason',
    'pitch_acc_psd_from_rate',
    'plot_psd',
    'prediction_table',
    'psd_peak_hz',
    'read_predicted_csv',
    'record_psd',
    'write_json',
]
