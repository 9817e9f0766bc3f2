"""
The whole ``batch`` run: discover, replay what is not current on Dask, gather the rows,
write the table and the fleet report, and optionally fit across bags.

:func:`run_batch` is what ``python -m npts_ros batch`` does (:mod:`npts_ros.tools.batch` is
its command line). Output folder::

    OUT/transports.parquet, OUT/transports.csv   one row per bag (npts_ros.fleet.table)
    OUT/fleet.html                               the fleet report (npts_ros.fleet.report)
    OUT/bags/<name>/                             each bag's replay folder + record.json
    OUT/fit/<group>.yaml, OUT/fit/fit.json       with --fit: the fitted params file(s)

Ctrl-C, SIGTERM or SIGHUP while the bags run (:func:`npts_ros.offline.stop.raise_on_stop`)
stops the run, writes the table and report of the bags finished so far and re-raises (exit
130 / 143 / 129); their records stay, so the next run goes on from there.
"""

from __future__ import annotations

import dataclasses
import os
import re
import uuid
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, TextIO

from npts_ros.config import Settings
from npts_ros.errors import InputError, Interrupted, NptsError, ParameterError
from npts_ros.fit import check_fit_options
from npts_ros.fleet.digests import (
    content_digest,
    file_digest,
    model_digest,
    settings_digest,
)
from npts_ros.fleet.discovery import BAGS_FOLDER, OUTPUT_MARKER, FoundBag, find_bags
from npts_ros.fleet.engine import dask_client, run_all, worker_count
from npts_ros.fleet.jointfit import JointFit, SpectraJob, bag_spectra_or_reason, joint_fit
from npts_ros.fleet.metadata import Metadata
from npts_ros.fleet.report import write_fleet_report
from npts_ros.fleet.row import failed_row
from npts_ros.fleet.table import write_tables
from npts_ros.fleet.task import BagJob, reusable_row, run_job
from npts_ros.offline.stop import raise_on_stop
from npts_ros.report.metrics import write_json

BAGS = BAGS_FOLDER
FIT = 'fit'
#: The status of a bag whose bytes are another bag's (counted once, under the first name).
DUPLICATE = 'duplicate'


@dataclasses.dataclass(frozen=True)
class FitOptions:
    """``--fit``: free parameters, targets, band (None: each bag's default), grouping."""

    free: tuple[str, ...]
    targets: tuple[str, ...]
    band_hz: tuple[float, float] | None = None
    by: str | None = None
    weight: str | None = None
    nperseg: int = 1000


@dataclasses.dataclass(frozen=True)
class BatchResult:
    """What a batch wrote: the rows (bag order), the fits, the paths, the counts."""

    rows: tuple[dict[str, Any], ...]
    fits: tuple[JointFit, ...]
    paths: tuple[Path, ...]
    replayed: int
    reused: int
    workers: int

    def count(self, status: str) -> int:
        """Bags with that status."""
        return sum(r['status'] == status for r in self.rows)


def run_batch(archives: Sequence[str | os.PathLike[str]], out: str | os.PathLike[str], *,
              settings: Settings, params_file: str | None = None,
              imu_topic: str | None = None, plots: bool = True, chunk_size: int = 10_000,
              workers: int | None = None, scheduler: str | None = None,
              metadata: Metadata | None = None, fit: FitOptions | None = None,
              progress: TextIO | None = None) -> BatchResult:
    """
    Run the batch (module docstring).

    :param settings: the replay's settings (``--params`` and the overrides).
    :raises ParameterError: bad archive, output, metadata column or engine option.
    """
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise ParameterError(f'output {out} exists and is not a folder')
    if fit is not None and metadata is None and (fit.by or fit.weight):
        raise ParameterError('--fit-by and --fit-weight need --metadata (their columns)')
    if fit is not None and metadata is not None:
        for column, option in ((fit.by, '--fit-by'), (fit.weight, '--fit-weight')):
            if column:
                metadata.check_column(column, option)
    if fit is not None:             # before any bag is replayed, not after all of them
        try:
            check_fit_options(band_hz=fit.band_hz, nperseg=fit.nperseg)
        except ParameterError as err:
            raise ParameterError(f'--fit: {err}') from None
    found = find_bags(archives, exclude=out)
    if fit is not None and metadata is not None and fit.weight:
        metadata.weights(fit.weight, [bag.name for bag in found])
    mark_output(out)
    options = {'imu_topic': imu_topic, 'plots': plots}
    sdigest, mdigest = settings_digest(settings, options), model_digest(settings.params)
    jobs = [BagJob(bag=str(bag.path), name=bag.name, out=str(out / BAGS / bag.name),
                   settings=settings, imu_topic=imu_topic, plots=plots, chunk_size=chunk_size,
                   file_digest=None if bag.problem else file_digest(bag.path),
                   settings_digest=sdigest, model_digest=mdigest) for bag in found]
    rows: list[dict[str, Any] | None] = [
        (failed_row(**job.given(), status='failed', reason=bag.problem, reused=False)
         if bag.problem else None) for bag, job in zip(found, jobs)]
    for i, original in _duplicates(found).items():
        rows[i] = failed_row(**jobs[i].given(), status=DUPLICATE, reused=False,
                             reason=f'the same bytes as {found[original].name} '
                                    f'(content digest): counted once, not replayed')
    rows = [row if row is not None else reusable_row(job) for row, job in zip(rows, jobs)]
    todo = [i for i, row in enumerate(rows) if row is None]
    run_info = {'archives': [str(a) for a in archives], 'params': params_file,
                'settings_digest': sdigest, 'model_digest': mdigest, 'plots': plots,
                'exposure_s': settings.values().get('metrics.exposure_s'),
                'engine': 'none (every bag current)'}
    engine = _Engine()
    try:
        if todo or fit is not None:          # else every bag is current: no engine needed
            with raise_on_stop(), dask_client(workers=workers, scheduler=scheduler) as client:
                engine.run(client, jobs, todo, rows, progress=progress)
                run_info['engine'] = (
                    f'dask scheduler {scheduler}, {engine.workers} workers' if scheduler
                    else f'local Dask cluster, {engine.workers} worker processes')
                if fit is not None:
                    try:
                        engine.fits = _fit(client, fit, jobs, rows, settings, imu_topic,
                                           metadata)
                    except NptsError as err:      # the table and report are still written
                        engine.fit_error = err
    except (KeyboardInterrupt, Interrupted):
        _write(out, [r for r in rows if r is not None], metadata, run_info)
        raise
    final = [r for r in rows if r is not None]
    paths = _write(out, final, metadata, run_info, engine.fits)
    if engine.fits:
        paths += _write_fits(out, engine.fits)
    if engine.fit_error is not None:
        raise type(engine.fit_error)(f'{engine.fit_error} (the table and fleet.html were '
                                     f'written to {out})')
    return BatchResult(rows=tuple(final), fits=tuple(engine.fits), paths=tuple(paths),
                       replayed=len(todo), reused=sum(bool(r['reused']) for r in final),
                       workers=engine.workers)


def mark_output(out: Path) -> None:
    """Create ``out`` and mark it as a batch output (never searched for bags again)."""
    from npts_ros.atomic import disk_error, is_disk_error

    try:
        out.mkdir(parents=True, exist_ok=True)
        marker = out / OUTPUT_MARKER
        if not marker.is_file():
            write_json(marker, {'schema': 'npts_ros.fleet.output/1', 'note': (
                'a python -m npts_ros batch output folder: never searched for bags')})
    except OSError as err:
        if is_disk_error(err):
            raise disk_error(err, path=out, kept='nothing was written') from None
        raise


def _duplicates(found: Sequence[FoundBag]) -> dict[int, int]:
    """Index of every bag whose content digest an earlier one (by name) has -> that one."""
    first: dict[str, int] = {}
    copies: dict[int, int] = {}
    by_size: dict[int, list[int]] = {}
    for i, bag in enumerate(found):         # only bags of equal size can be copies
        if bag.problem is None:
            by_size.setdefault(_size(bag.path), []).append(i)
    for group in by_size.values():
        if len(group) < 2:
            continue
        for i in group:
            digest = content_digest(found[i].path)
            if digest is None:
                continue
            if digest in first:
                copies[i] = first[digest]
            else:
                first[digest] = i
    return copies


def _size(path: Path) -> int:
    try:
        if path.is_dir():
            return sum(p.stat().st_size for p in path.rglob('*') if p.is_file())
        return path.stat().st_size
    except OSError:
        return -1


class _Engine:
    """The engine part of a run: the replays' rows (in place), the fits, what went wrong."""

    def __init__(self) -> None:
        self.workers = 0
        self.fits: list[JointFit] = []
        self.fit_error: NptsError | None = None

    def run(self, client: Any, jobs: Sequence[BagJob], todo: Sequence[int],
            rows: list[dict[str, Any] | None], *, progress: TextIO | None) -> None:
        """Replay ``jobs[i]`` for ``i`` in ``todo`` (one task each) into ``rows[i]``."""
        self.workers = worker_count(client)
        token = uuid.uuid4().hex[:8]
        for k, result in run_all(client, run_job, [jobs[i] for i in todo],
                                 keys=[f'replay-{token}-{i}' for i in todo],
                                 failed=lambda r: r.get('status') == 'failed',
                                 progress=progress):
            i = todo[k]
            if isinstance(result, BaseException):   # the worker itself failed
                result = failed_row(**jobs[i].given(), status='failed', reused=False,
                                    reason=_one_line(f'{type(result).__name__}: {result}'))
            rows[i] = result


def _write(out: Path, rows: list[dict[str, Any]], metadata: Metadata | None,
           run_info: Mapping[str, Any], fits: Sequence[JointFit] = ()) -> list[Path]:
    columns = metadata.columns if metadata else ()
    if metadata is not None:
        for row in rows:
            row.update(metadata.of(row['name']))
    parquet, csv = write_tables(out, rows, metadata_columns=[f'meta_{c}' for c in columns],
                                provenance=run_info)
    report = write_fleet_report(out, rows, metadata_columns=columns, fits=fits, run=run_info)
    return [parquet, csv, report]


def _fit(client: Any, fit: FitOptions, jobs: Sequence[BagJob],
         rows: Sequence[dict[str, Any] | None], settings: Settings, imu_topic: str | None,
         metadata: Metadata | None) -> list[JointFit]:
    """Spectra of every analysed bag (one task each), then one joint fit per group."""
    values = settings.values()
    mounting: Any = ('auto' if values['mounting.mode'] == 'auto' else
                     (values['mounting.roll_rad'], values['mounting.pitch_rad'],
                      values['mounting.yaw_rad']))
    source = {'receive': 'bag'}.get(str(values['input.stamp_source']),
                                    str(values['input.stamp_source']))
    chosen = [j for j, r in zip(jobs, rows) if r is not None and r['status'] in ('ok', 'partial')]
    spectra_jobs = [SpectraJob(name=j.name, bag=j.bag, targets=fit.targets, imu_topic=imu_topic,
                               mounting=mounting, time_source=source, nperseg=fit.nperseg,
                               tilt_warning_deg=float(values['mounting.tilt_warn_deg']))
                    for j in chosen]
    token = uuid.uuid4().hex[:8]
    spectra: dict[str, Any] = {}
    excluded: dict[str, str] = {}
    for k, result in run_all(client, bag_spectra_or_reason, spectra_jobs,
                             keys=[f'spectra-{token}-{k}' for k in range(len(spectra_jobs))]):
        name = spectra_jobs[k].name
        if isinstance(result, (BaseException, str)):
            excluded[name] = _one_line(result)
        else:
            spectra[name] = result
    groups: dict[str | None, list[str]] = {}
    for name in sorted(spectra):
        value = metadata.values.get(name, {}).get(fit.by) if (fit.by and metadata) else None
        key = f'{fit.by}={value or "-"}' if fit.by else None
        groups.setdefault(key, []).append(name)
    names = sorted(spectra)
    weights = metadata.weights(fit.weight, names) if (metadata and fit.weight) else None
    if not groups:
        reason = next(iter(excluded.values()), 'no bag was analysed')
        raise InputError(f'--fit: no bag has the measured IMUs the targets need ({reason})')
    futures = {key: client.submit(
        joint_fit, {n: spectra[n] for n in members}, start=settings.params, free=fit.free,
        targets=fit.targets, weights=weights, band_hz=fit.band_hz, group=key, pure=False,
        key=f'jointfit-{token}-{i}') for i, (key, members) in enumerate(groups.items())}
    fits = []
    for key, future in futures.items():
        try:
            result = future.result()
        except NptsError as err:
            raise InputError(f'--fit {key or "all bags"}: {err}') from None
        result = dataclasses.replace(result, excluded={**excluded, **result.excluded})
        fits.append(result)
    return fits


def _write_fits(out: Path, fits: Sequence[JointFit]) -> list[Path]:
    from npts_ros.config import dump_parameters

    folder = out / FIT
    folder.mkdir(exist_ok=True)
    paths = []
    for fit, stem in zip(fits, fit_file_stems(fits)):
        path = folder / f'{stem}.yaml'
        flagged = ', '.join(fit.flagged) or 'none'
        dump_parameters(fit.fitted, path, header=(
            f'Fitted jointly by `python -m npts_ros batch --fit` to '
            f'{sum(b.used for b in fit.bags)} bags ({fit.group or "all bags"}); flagged and '
            f'left out: {flagged}.\nPer-bag residuals: fit.json and fleet.html.'))
        paths.append(path)
    paths.append(write_json(folder / 'fit.json', {'schema': 'npts_ros.fleet.fit/1',
                                                  'fits': [f.as_dict() for f in fits]}))
    return paths


def fit_file_stems(fits: Sequence[JointFit]) -> list[str]:
    """A file name stem per fit, unique even where two groups clean to the same name
    (``vehicle=a/b`` and ``vehicle=a_b``: the second becomes ``vehicle=a_b-2``)."""
    stems: list[str] = []
    for fit in fits:
        base = 'all' if fit.group is None else re.sub(r'[^A-Za-z0-9_.=-]+', '_', fit.group)
        stem, n = base, 1
        while stem.lower() in (s.lower() for s in stems):  # case-insensitive file systems
            n += 1
            stem = f'{base}-{n}'
        stems.append(stem)
    return stems


def _one_line(reason: object) -> str:
    return ' '.join(str(reason).split())
