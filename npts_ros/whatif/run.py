"""
The what-if run: every variant on every bag, in parallel, resumable, then the optimisation.

:func:`run_whatif` finds the bags (:func:`npts_ros.fleet.discovery.find_bags`, as ``batch``),
prepares each bag's floor motion once per group of variants sharing the input settings
(:func:`~npts_ros.whatif.floor.prepare_floor`) and evaluates the variants on it
(:func:`~npts_ros.whatif.evaluation.evaluate_variant`): on the fleet engine
(:func:`npts_ros.fleet.engine.dask_client`: a local Dask cluster by default, ``scheduler``
for an existing one), one task per bag preparing it and one per variant and bag depending on
it (Dask sends the prepared floor to each worker once), or in this process with
``workers=1``. Each result is kept in ``OUT/cache/`` under a digest of the bag
(:func:`~npts_ros.fleet.digests.file_digest`) and of the variant's settings
(:func:`~npts_ros.fleet.digests.settings_digest`): a re-run (after Ctrl-C, with more
variants) evaluates only what is missing, and reads no bag whose variants are all done.
A bag that cannot be read, or a variant its rate cannot drive, gives failed rows (with the
reason); the others go on.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import tempfile
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, TextIO

from npts_ros.config import Settings
from npts_ros.config.schema import NODE_NAME
from npts_ros.errors import NptsError, OutputError, ParameterError
from npts_ros.fleet.digests import file_digest, settings_digest
from npts_ros.fleet.discovery import FoundBag, find_bags
from npts_ros.whatif.evaluation import evaluate_variant
from npts_ros.whatif.floor import PreparedFloor, floor_key, prepare_floor
from npts_ros.whatif.optimisation import Optimum, OptimiseSpec, minimise
from npts_ros.whatif.table import figures_record, table_row, write_tables
from npts_ros.whatif.variants import BASELINE, DEFLECTION_WARN_MM, Variant, deflection_warning

CACHE = 'cache'
#: The optimum's whole params file (every setting), for ``replay --params``.
OPTIMUM_YAML = 'optimum.yaml'
_OPTIONS_VERSION = 1


@dataclasses.dataclass(frozen=True)
class WhatifResult:
    """Rows of the table, records by (bag, variant), the optimum, the files written."""

    rows: list[dict[str, Any]]
    records: dict[tuple[str, str], dict[str, Any]]
    variants: list[Variant]
    optimum: Optimum | None
    warnings: list[str]
    paths: list[Path]
    evaluated: int
    reused: int
    workers: int


def _cache_path(out: Path, bag_digest: str, variant: Variant, options: dict[str, Any]) -> Path:
    key = f'{bag_digest}\0{settings_digest(variant.settings, options)}'
    return out / CACHE / (hashlib.sha256(key.encode()).hexdigest()[:32] + '.json')


def write_params_file(path: Path, settings: Settings, *, header: str) -> Path:
    """Every setting of ``settings`` as a ROS 2 params file (the node's section)."""
    import yaml

    tree: dict[str, Any] = {}
    for name, value in settings.values().items():
        *parents, leaf = name.split('.')
        node = tree
        for parent in parents:
            node = node.setdefault(parent, {})
        node[leaf] = value
    text = yaml.safe_dump({NODE_NAME: {'ros__parameters': tree}}, sort_keys=False)
    path.write_text(''.join(f'# {line}\n' for line in header.splitlines()) + text)
    return path


def _write_json(path: Path, document: dict[str, Any]) -> None:
    fd, temporary = tempfile.mkstemp(prefix=f'.{path.name}.', dir=path.parent)
    with os.fdopen(fd, 'w') as stream:
        json.dump(document, stream, allow_nan=False)
    os.replace(temporary, path)


def _read_json(path: Path) -> dict[str, Any] | None:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def evaluate_group(prepared: PreparedFloor | BaseException, variant: Variant
                   ) -> dict[str, Any] | str:
    """One variant on a prepared bag: its record, or the reason it failed (one line)."""
    if isinstance(prepared, BaseException):
        return str(prepared)
    try:
        figures = evaluate_variant(prepared, variant)
    except NptsError as err:
        return str(err)
    record = figures_record(figures, duration_s=prepared.duration_s, fs_hz=prepared.fs_hz,
                            floor_a_w=prepared.floor_metrics.a_w)
    record['partial'] = prepared.partial
    return record


def prepare_or_error(path: str, settings: Settings, imu_topic: str | None,
                     chunk_size: int) -> PreparedFloor | NptsError:
    """:func:`prepare_floor`, its error returned (a bag that cannot be read is a row)."""
    try:
        return prepare_floor(path, settings, imu_topic=imu_topic, chunk_size=chunk_size)
    except NptsError as err:
        return err


def run_whatif(inputs: Sequence[str | os.PathLike[str]], out: str | os.PathLike[str], *,
               baseline: Settings, variants: Sequence[Variant], imu_topic: str | None = None,
               chunk_size: int = 10_000, workers: int | None = None,
               scheduler: str | None = None, optimise: OptimiseSpec | None = None,
               deflection_limit_mm: float = DEFLECTION_WARN_MM, html: bool = True,
               progress: TextIO | None = None) -> WhatifResult:
    """
    Run the what-if (module docstring) and write ``whatif.csv`` (``.parquet``) and
    ``whatif.html`` in ``out``.

    :param variants: the variants, the baseline (:data:`~npts_ros.whatif.variants.BASELINE`)
        first.
    :param workers: local Dask workers (default: one per core); 1: in this process.
    :raises ParameterError: no bag found, bad options.
    """
    out = Path(out)
    bags = find_bags(inputs, exclude=out)
    if not bags:
        raise ParameterError(f'no bag found in {", ".join(map(str, inputs))}')
    if not variants or variants[0].name != BASELINE:
        raise ParameterError('the variants must start with the baseline')
    try:
        (out / CACHE).mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise OutputError(f'cannot use {out} as the output folder: {err.strerror}') from None
    options = {'whatif': _OPTIONS_VERSION, 'imu_topic': imu_topic}
    warnings = [w for w in (deflection_warning(v, deflection_limit_mm) for v in variants) if w]
    records: dict[tuple[str, str], dict[str, Any]] = {}
    failures: dict[tuple[str, str], str] = {}
    jobs: dict[tuple[str, tuple], list[tuple[Variant, Path]]] = {}
    digests = {bag.name: file_digest(bag.path) for bag in bags}
    for bag in bags:
        for variant in variants:
            digest = digests[bag.name]
            cached = None if digest is None else _read_json(
                _cache_path(out, digest, variant, options))
            if cached is not None:
                records[bag.name, variant.name] = cached
            else:
                path = out / CACHE / 'unused' if digest is None else _cache_path(
                    out, digest, variant, options)
                jobs.setdefault((bag.name, floor_key(variant.settings)), []).append(
                    (variant, path))
    reused = len(records)
    by_name = {bag.name: bag for bag in bags}
    floors: dict[str, PreparedFloor] = {}

    def done(bag: str, variant: Variant, path: Path, result: Any) -> None:
        if isinstance(result, dict):
            records[bag, variant.name] = result
            if digests[bag] is not None:
                _write_json(path, result)
        else:
            failures[bag, variant.name] = (str(result) if not isinstance(result, BaseException)
                                           else f'{type(result).__name__}: {result}')

    n_workers = 1
    if workers == 1 and scheduler is None:
        for (name, _key), group in jobs.items():
            prepared = prepare_or_error(str(by_name[name].path), group[0][0].settings,
                                        imu_topic, chunk_size)
            if isinstance(prepared, PreparedFloor) and floor_key(group[0][0].settings) \
                    == floor_key(baseline):
                floors[name] = prepared
            for variant, path in group:
                done(name, variant, path, evaluate_group(prepared, variant))
    elif jobs:
        n_workers = _on_dask(jobs, by_name, done, floors, baseline, need=optimise is not None,
                             imu_topic=imu_topic, chunk_size=chunk_size, workers=workers,
                             scheduler=scheduler, progress=progress)
    optimum = None
    if optimise is not None:
        for bag in bags:
            if bag.name not in floors:
                prepared = prepare_or_error(str(bag.path), baseline, imu_topic, chunk_size)
                if isinstance(prepared, PreparedFloor):
                    floors[bag.name] = prepared
        if not floors:
            raise ParameterError('--minimise: no bag could be read; nothing to optimise on')
        optimum = minimise(optimise, baseline, [floors[b.name] for b in bags
                                                if b.name in floors])
        variants = [*variants, optimum.variant]
        for bag in bags:
            if bag.name in floors:
                done(bag.name, optimum.variant, out / CACHE / 'unused',
                     evaluate_group(floors[bag.name], optimum.variant))
        warning = deflection_warning(optimum.variant, deflection_limit_mm)
        if warning:
            warnings.append(warning)
    paths_first = [] if optimum is None else [write_params_file(
        out / OPTIMUM_YAML, optimum.variant.settings,
        header=f'The optimum of whatif ({optimum.spec.objective} over '
               f'{", ".join(optimum.spec.over)}): replay --params this file gives its figures.')]
    rows = _rows(bags, variants, records, failures, deflection_limit_mm)
    provenance = {'baseline': dict(baseline.values()), 'source': baseline.source,
                  'deflection_limit_mm': deflection_limit_mm}
    paths = paths_first + write_tables(out, rows, provenance=provenance)
    if html:
        from npts_ros.whatif.html import write_whatif_html
        paths.append(write_whatif_html(out, rows, records, variants, optimum=optimum,
                                       warnings=warnings,
                                       deflection_limit_mm=deflection_limit_mm))
    return WhatifResult(rows=rows, records=records, variants=list(variants), optimum=optimum,
                        warnings=warnings, paths=paths,
                        evaluated=len(records) - reused, reused=reused, workers=n_workers)


def _rows(bags: Sequence[FoundBag], variants: Sequence[Variant],
          records: dict[tuple[str, str], dict[str, Any]], failures: dict[tuple[str, str], str],
          limit_mm: float) -> list[dict[str, Any]]:
    rows = []
    for bag in bags:
        base = records.get((bag.name, BASELINE))
        for variant in variants:
            record = records.get((bag.name, variant.name))
            reason = failures.get((bag.name, variant.name), '' if record else 'not evaluated')
            rows.append(table_row(bag.name, variant, record, base, reason=reason,
                                  deflection_limit_mm=limit_mm))
    return rows


def _on_dask(jobs: dict[tuple[str, tuple], list[tuple[Variant, Path]]],
             bags: dict[str, FoundBag],
             done: Callable[[str, Variant, Path, Any], None],
             floors: dict[str, PreparedFloor], baseline: Settings, *, need: bool,
             imu_topic: str | None, chunk_size: int, workers: int | None,
             scheduler: str | None, progress: TextIO | None) -> int:
    """The jobs on the fleet engine; the baseline's prepared floors kept when ``need``."""
    from distributed import as_completed

    from npts_ros.fleet.engine import FleetProgress, dask_client, worker_count

    with dask_client(workers=workers, scheduler=scheduler) as client:
        futures, meta, kept = [], {}, {}
        for i, ((name, key), group) in enumerate(jobs.items()):
            prepared = client.submit(prepare_or_error, str(bags[name].path),
                                     group[0][0].settings, imu_topic, chunk_size,
                                     key=f'whatif-floor-{i}', pure=False)
            if need and key == floor_key(baseline):
                kept[name] = prepared
            for j, (variant, path) in enumerate(group):
                future = client.submit(evaluate_group, prepared, variant,
                                       key=f'whatif-{i}-{j}', pure=False)
                futures.append(future)
                meta[future.key] = (name, variant, path)
        bar = FleetProgress(progress, len(futures), unit='variant')
        try:
            for future in as_completed(futures, loop=client.loop):
                try:
                    result = future.result()
                except Exception as err:  # noqa: BLE001 - a lost worker: that row fails
                    result = err
                bar.update(not isinstance(result, dict))
                done(*meta[future.key], result)
                future.release()
        finally:
            bar.close()
        for name, future in kept.items():
            result = future.result()
            if isinstance(result, PreparedFloor):
                floors[name] = result
        return worker_count(client)
