"""
One bag, one task: the bag through the replay's own code path into ``OUT/bags/<name>/``,
returned as its table row.

:func:`run_job` calls :func:`npts_ros.offline.replay_offline`, the function ``replay -o``
calls, with the same :class:`~npts_ros.config.Settings` (``--params`` and the overrides, via
:func:`npts_ros.config.load_settings`), then reads back the ``metrics.json`` it wrote for the
row (:mod:`npts_ros.fleet.row`), so the table's figures are the replay's. It never raises: a
bag the replay refuses or that breaks it is a ``failed`` row with the one-line reason; a
damaged bag whose first part was reported is ``partial`` with the replay's reason.

Beside the replay's files it writes ``record.json`` (:data:`RECORD`), last: the digests
(:mod:`npts_ros.fleet.digests`), the status and the row. :func:`reusable_row` is the
resumption rule: an earlier record whose file and settings digests match, whose status is
``ok`` or ``partial``, whose outputs are all there at the sizes the record lists (a file
truncated or rewritten since is not), whose ``metrics.json`` is a whole JSON document that
says what the row says (``complete``), and whose row has the table's columns, each of its
column's type, gives its row again (``reused``); anything else (a record edited by hand, of
another version, with wrong types) is redone, never a traceback. A killed run leaves no record for the bag in hand, so it is redone.

Runs in a Dask worker process: BLAS threads are kept to one per task by the workers' own
environment, set before the worker process starts (:mod:`npts_ros.fleet.engine`; a worker
started by hand should be given the same variables, docs/fleet.md). The replay's numerics
are small matrix-vector steps, which BLAS threads would not speed up in any case.
"""

from __future__ import annotations

import dataclasses
import json
import shutil
import time
from pathlib import Path
from typing import Any

#: BLAS/OpenMP thread variables set to 1 in workers (one task per core).
THREAD_VARIABLES = ('OMP_NUM_THREADS', 'OPENBLAS_NUM_THREADS', 'MKL_NUM_THREADS')
#: The per-bag record, beside the replay's outputs.
RECORD = 'record.json'
RECORD_SCHEMA = 'npts_ros.fleet.record/1'
#: Statuses whose outputs are kept on a re-run.
KEPT = ('ok', 'partial')


@dataclasses.dataclass(frozen=True)
class BagJob:
    """
    What a worker needs to replay one bag (pickled to it).

    ``settings`` is the replay's :class:`~npts_ros.config.Settings`; ``out`` the bag's output
    folder; digests as :mod:`npts_ros.fleet.digests` gives them.
    """

    bag: str
    name: str
    out: str
    settings: Any
    imu_topic: str | None
    plots: bool
    chunk_size: int
    file_digest: str | None
    settings_digest: str
    model_digest: str

    def given(self) -> dict[str, Any]:
        """The row's columns the batch sets."""
        return {'name': self.name, 'bag': self.bag, 'model_digest': self.model_digest,
                'settings_digest': self.settings_digest, 'file_digest': self.file_digest}


def run_job(job: BagJob) -> dict[str, Any]:
    """Replay one bag (module docstring); always returns its row."""
    from npts_ros.errors import NptsError
    from npts_ros.fleet.row import failed_row, row_from_metrics
    from npts_ros.offline import replay_offline
    from npts_ros.offline.outputs import METRICS_JSON

    started = time.perf_counter()
    out = Path(job.out)
    _clear_earlier(out)
    try:
        # one core per bag: the batch's workers already use them all
        result = replay_offline(job.bag, out, imu_topic=job.imu_topic, settings=job.settings,
                                plots=job.plots, overwrite=True, chunk_size=job.chunk_size,
                                helper_processes=False)
    except NptsError as err:
        row = failed_row(**job.given(), status='failed', reason=_one_line(err), reused=False)
    except Exception as err:  # noqa: BLE001 - a bag that breaks the replay stops only itself
        from npts_ros.atomic import disk_error, is_disk_error
        reason = (str(disk_error(err, kept='no outputs of this bag kept'))  # type: ignore
                  if is_disk_error(err) else f'{type(err).__name__}: {err}')
        row = failed_row(**job.given(), status='failed', reused=False,
                         reason=_one_line(reason))
    else:
        doc = json.loads((out / METRICS_JSON).read_text())
        problem = result.error if result.error is not None else (
            None if doc.get('complete') else 'the report covers only part of the bag')
        row = row_from_metrics(doc, **job.given(), reused=False,
                               status='ok' if problem is None else 'partial',
                               reason=None if problem is None else _one_line(problem))
    row['wall_s'] = time.perf_counter() - started
    write_record(out, job, row)
    return row


def reusable_row(job: BagJob) -> dict[str, Any] | None:
    """The earlier row of this bag if its outputs can be kept (module docstring), else None."""
    from npts_ros.fleet.row import valid_row
    from npts_ros.offline.outputs import METRICS_JSON

    out = Path(job.out)
    try:
        record = json.loads((out / RECORD).read_text(encoding='utf-8'))
    except (OSError, ValueError):
        return None
    if not isinstance(record, dict) or record.get('schema') != RECORD_SCHEMA:
        return None
    if (job.file_digest is None or record.get('file_digest') != job.file_digest
            or record.get('settings_digest') != job.settings_digest
            or record.get('status') not in KEPT):
        return None
    sizes = record.get('sizes')
    if not (isinstance(sizes, dict) and METRICS_JSON in sizes
            and all(isinstance(n, str) and output_size(out / n) == size
                    for n, size in sizes.items())):
        return None
    row = record.get('row')
    if not isinstance(row, dict) or not valid_row(row) or row.get('status') != record['status']:
        return None
    try:
        metrics = json.loads((out / METRICS_JSON).read_text(encoding='utf-8'))
    except (OSError, ValueError):
        return None
    if not isinstance(metrics, dict) or metrics.get('complete') is not row.get('complete'):
        return None
    row = {**row, **job.given(), 'reused': True, 'wall_s': 0.0}
    return row


def output_size(path: Path) -> int | None:
    """Bytes of an output file, or of every file under an output folder; None if missing."""
    try:
        if path.is_dir():
            return sum(p.stat().st_size for p in sorted(path.rglob('*')) if p.is_file())
        return path.stat().st_size
    except OSError:
        return None


def write_record(out: Path, job: BagJob, row: dict[str, Any]) -> Path:
    """Write ``record.json`` (atomically) in ``out``."""
    from npts_ros.offline.outputs import BAG, METRICS_JSON, PREDICTED_CSV
    from npts_ros.report.html import REPORT_HTML
    from npts_ros.report.metrics import write_json

    outputs = [METRICS_JSON, PREDICTED_CSV, BAG] + ([REPORT_HTML] if job.plots else [])
    out.mkdir(parents=True, exist_ok=True)
    kept = row['status'] in KEPT
    document = {'schema': RECORD_SCHEMA, 'bag': job.bag, 'name': job.name,
                'file_digest': job.file_digest, 'settings_digest': job.settings_digest,
                'model_digest': job.model_digest, 'status': row['status'],
                'reason': row['reason'], 'outputs': outputs if kept else [],
                'sizes': {n: output_size(out / n) for n in outputs} if kept else {},
                'row': row}
    return write_json(out / RECORD, document)


def _clear_earlier(out: Path) -> None:
    """Remove an earlier run's folder for this bag (only one of ours: it holds a record)."""
    record = out / RECORD
    if record.is_file() and not out.is_symlink():
        record.unlink()
        shutil.rmtree(out)


def _one_line(reason: object) -> str:
    return ' '.join(str(reason).split())
