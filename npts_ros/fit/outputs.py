"""
What ``fit`` writes: the params file, the JSON report and one PSD plot per target.

``PARAMS.yaml`` is a ROS 2 params file (:func:`npts_ros.physics.params.dump_parameters`)
that ``--params-file``, ``replay --params`` and ``modes --params`` read unchanged, with a
header saying how it was fitted; ``<stem>.report.json`` holds the bag's topics, time sources
and mounting with :meth:`npts_ros.fit.result.FitResult.as_json_dict`; ``<stem>.psd_<target>
.png`` shows measured, start and fitted PSDs (:func:`npts_ros.report.plot_psd`).

Existing files are left alone unless asked (:func:`plan_outputs` refuses them before the bag
is read, as ``replay`` and ``synth`` refuse theirs), and no file is written through a
symbolic link: each is written to a new temporary file in its folder and renamed over the
destination, which replaces a link itself instead of the file it points to.
"""

from __future__ import annotations

import dataclasses
import datetime
import os
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

from npts_ros import __version__
from npts_ros.errors import ParameterError
from npts_ros.fit.bagdata import FitData
from npts_ros.fit.result import FitResult
from npts_ros.fit.spectra import TARGET_INFO
from npts_ros.physics.model import DEFAULT_SURGE_MOMENT
from npts_ros.config import dump_parameters
from npts_ros.config.provenance import FIT_HEADER
from npts_ros.report import PsdCurve, plot_psd, write_json


@dataclasses.dataclass(frozen=True)
class FitOutputs:
    """The files one ``fit`` run writes: ``params`` (YAML), ``report`` (JSON), ``plots``."""

    params: Path
    report: Path
    plots: Mapping[str, Path]

    @property
    def paths(self) -> tuple[Path, ...]:
        """Every file, params first."""
        return (self.params, self.report, *self.plots.values())


def plan_outputs(output: str | os.PathLike[str], *, targets: Sequence[str],
                 report_dir: str | os.PathLike[str] | None = None,
                 overwrite: bool = False) -> FitOutputs:
    """
    The files to write for ``-o output`` (report and plots in ``report_dir`` or beside it).

    :raises ParameterError: ``output`` is not a ``.yaml``/``.yml`` file, one of the files is
        a folder, or exists (or is a symbolic link) and ``overwrite`` is False.
    """
    params = Path(output)
    if params.suffix not in ('.yaml', '.yml'):
        msg = f'output {params} should be a .yaml params file'
        raise ParameterError(msg)
    folder = Path(report_dir) if report_dir is not None else params.parent
    outputs = FitOutputs(params=params, report=folder / f'{params.stem}.report.json',
                         plots={t: folder / f'{params.stem}.psd_{t}.png' for t in targets})
    present = [p for p in outputs.paths if os.path.lexists(p)]
    folders = [p for p in present if p.is_dir() and not p.is_symlink()]
    if folders:
        msg = f'output {folders[0]} is a folder; choose another -o or --report'
        raise ParameterError(msg)
    if present and not overwrite:
        names = ', '.join(str(p) for p in present)
        msg = (f'{names} already exist{"s" if len(present) == 1 else ""}: choose another -o '
               '(or --report) or pass --overwrite')
        raise ParameterError(msg)
    return outputs


def write_params(result: FitResult, outputs: FitOutputs, *, header: str,
                 surge_moment: str = DEFAULT_SURGE_MOMENT) -> Path:
    """The fitted params file (folders made as needed), with the surge moment fitted with."""
    return _replace(outputs.params,
                    lambda path: dump_parameters(result.fitted, path, header=header,
                                                 surge_moment=surge_moment))


def write_report(document: Mapping[str, object], outputs: FitOutputs) -> Path:
    """The JSON report (strict JSON, :func:`npts_ros.report.write_json`)."""
    return _replace(outputs.report, lambda path: write_json(path, document))


def write_plots(result: FitResult, outputs: FitOutputs) -> list[Path]:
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
        shown = 'coherent PSD (FRF fit)' if result.spectrum == 'frf' else f'{result.spectrum} PSD'
        note = (f'{shown}; RMSE over {result.bins_used[target]} bins in '
                f'{band[0]:g}-{band[1]:g} Hz; Welch {result.spectra.nperseg} points, '
                f'{result.spectra.noverlap} overlap, fs {result.spectra.fs:g} Hz')
        paths.append(_replace(outputs.plots[target], lambda path: plot_psd(
            path, curves, title=f'{info.quantity}: measured vs model',
            ylabel=f'PSD {info.psd_unit}', f_max_hz=float(f[-1]), note=note)))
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
        f'{FIT_HEADER} (npts_ros {__version__}) on {now}.',
        f'bag: {bag} ({data.span_s[1] - data.span_s[0]:.1f} s at {data.fs:.1f} Hz); '
        f'targets: {", ".join(result.targets)}; free: {", ".join(result.free)}',
        f'least squares ({result.criterion}, {result.status}) over {result.band_hz[0]:g}-'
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


def _replace(path: Path, write: Callable[[Path], object]) -> Path:
    """Write ``path`` through a new temporary file in its folder, then rename it into place."""
    from npts_ros.atomic import atomic_path

    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path, mode=0o666 & ~_umask()) as temporary:
        write(temporary)
    return path


def _umask() -> int:
    """The process's umask (mkstemp makes files 0600; the outputs get the usual mode)."""
    mask = os.umask(0)
    os.umask(mask)
    return mask
