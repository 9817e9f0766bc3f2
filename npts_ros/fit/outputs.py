"""
What ``fit`` writes: the params file, the JSON report and one PSD plot per target.

``PARAMS.yaml`` is a ROS 2 params file (:func:`npts_ros.physics.params.dump_parameters`)
that ``--params-file``, ``replay --params`` and ``modes --params`` read unchanged, with a
header saying how it was fitted; ``<stem>.report.json`` holds the bag's topics, time sources
and mounting with :meth:`npts_ros.fit.result.FitResult.as_json_dict`; ``<stem>.psd_<target>
.png`` shows measured, start and fitted PSDs (:func:`npts_ros.report.plot_psd`).
"""

from __future__ import annotations

import datetime
from pathlib import Path

from npts_ros import __version__
from npts_ros.fit.bagdata import FitData
from npts_ros.fit.result import FitResult
from npts_ros.fit.spectra import TARGET_INFO
from npts_ros.report import PsdCurve, plot_psd


def write_plots(result: FitResult, folder: Path, *, stem: str) -> list[Path]:
    """One PSD plot per target: measured, start and fitted, RMSE in dB in the legend."""
    paths = []
    band = result.band_hz
    for i, target in enumerate(result.targets):
        info = TARGET_INFO[target]
        f = result.plot_f_hz
        curves = [
            PsdCurve(f, result.measured[:, i], 'measured', {'color': 'k', 'lw': 1.2}),
            PsdCurve(f, result.predicted_start[:, i],
                     f'start model (RMSE {result.rmse_db_start[target]:.2f} dB)',
                     {'color': 'tab:blue', 'ls': '--', 'lw': 1.0}),
            PsdCurve(f, result.predicted_fitted[:, i],
                     f'fitted model (RMSE {result.rmse_db_fitted[target]:.2f} dB)',
                     {'color': 'tab:red', 'lw': 1.2}),
        ]
        note = (f'{result.spectrum} PSD; RMSE over {result.bins_used[target]} bins in '
                f'{band[0]:g}-{band[1]:g} Hz; Welch {result.spectra.nperseg} points, '
                f'{result.spectra.noverlap} overlap, fs {result.spectra.fs:g} Hz')
        paths.append(plot_psd(folder / f'{stem}.psd_{target}.png', curves,
                              title=f'{info.quantity}: measured vs model',
                              ylabel=f'PSD {info.psd_unit}', f_max_hz=float(f[-1]),
                              note=note))
    return paths


def report_document(result: FitResult, data: FitData, *, bag: str, output: Path, start: str,
                    plots: list[Path]) -> dict[str, object]:
    """The JSON report: the bag's topics, time sources and mounting, then the fit's report."""
    document: dict[str, object] = {
        'tool': 'npts_ros fit', 'version': __version__, 'bag': bag,
        'output': str(output), 'start_params': start,
        'topics': data.topics, 'time_sources': data.time_sources,
        'mounting': data.mounting, 'span_s': data.span_s,
        **result.as_json_dict(),
        'plots': [str(p) for p in plots],
    }
    document['warnings'] = list(data.warnings) + list(result.warnings)
    return document


def params_header(result: FitResult, data: FitData, *, bag: str, start: str,
                  report_path: Path) -> str:
    """The comment block at the top of the fitted params file: how it was fitted."""
    now = datetime.datetime.now(datetime.timezone.utc).strftime('%Y-%m-%d %H:%M UTC')
    rmse = ', '.join(f'{t} {result.rmse_db_start[t]:.2f} -> {result.rmse_db_fitted[t]:.2f}'
                     for t in result.targets)
    how = 'from the data' if result.band_source == 'default' else 'given'
    lines = [
        f'Fitted by `python -m npts_ros fit` (npts_ros {__version__}) on {now}.',
        f'bag: {bag} ({data.span_s[1] - data.span_s[0]:.1f} s at {data.fs:.1f} Hz); '
        f'targets: {", ".join(result.targets)}; free: {", ".join(result.free)}',
        f'log-PSD least squares ({result.spectrum} PSD) over {result.band_hz[0]:g}-'
        f'{result.band_hz[1]:g} Hz ({how}), Welch {result.spectra.nperseg} points '
        f'{result.spectra.noverlap} overlap; start: {start}',
        f'RMSE dB (start -> fitted): {rmse}',
    ]
    if result.held:
        lines.append('held at start (not identifiable from these targets): '
                     + ', '.join(e.name for e in result.held))
    lines += [f'warning: {w}' for w in result.warnings if 'identifiable' not in w]
    lines.append(f'report: {report_path}')
    return '\n'.join(lines)
