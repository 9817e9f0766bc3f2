"""
The engine: Dask ``distributed``, a local cluster or an existing scheduler.

:func:`dask_client` gives a :class:`distributed.Client`: with a scheduler address, one
connected to it (``dask scheduler`` and ``dask worker`` started on the machines of a
cluster); otherwise a :class:`~distributed.LocalCluster` of worker *processes* (the replay
holds the GIL), one thread each, ``workers`` of them (default: one per core), on loopback
with no dashboard, whose workers leave Ctrl-C to the batch (:mod:`npts_ros.fleet.workerinit`).
Every worker process runs with ``OMP_NUM_THREADS``, ``OPENBLAS_NUM_THREADS``
and ``MKL_NUM_THREADS`` at 1 (distributed's nanny sets them before the worker starts, and
the local cluster passes them explicitly): a task is one core's work, and BLAS threads on
top would oversubscribe the cores. For the same reason a task's replay starts no child
processes of its own (``replay_offline(..., helper_processes=False)``).

:func:`run_all` submits one task per item and yields the results as they complete, with a
progress bar (:class:`FleetProgress`: done / total, rate, failures). A task that raises, or
whose worker dies, yields the exception in place of the result: one bag never stops the
others.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from typing import Any, TextIO, TypeVar

from tqdm import tqdm

from npts_ros.errors import ParameterError
from npts_ros.fleet.task import THREAD_VARIABLES

T = TypeVar('T')
_LOG = logging.getLogger(__name__)
#: Seconds to wait for a scheduler to answer.
CONNECT_TIMEOUT_S = 20.0
#: Seconds to wait for a scheduler's first worker.
WORKER_WAIT_S = 60.0


def default_workers() -> int:
    """One worker per core this process may use."""
    try:
        return max(len(os.sched_getaffinity(0)), 1)
    except AttributeError:       # not Linux
        return max(os.cpu_count() or 1, 1)


#: Address schemes of a Dask scheduler reached over the network (``scheme://host:port``).
SCHEDULER_SCHEMES = ('tcp', 'tls', 'ws', 'wss', 'ucx')


def check_scheduler_address(address: str) -> None:
    """
    Refuse, at once and in one line, a scheduler address Dask cannot parse (a malformed
    one once left a half-built ``Client`` that hung 40 s on exit, with a traceback).

    :raises ParameterError: not ``[scheme://]host:port`` with a port in 1-65535.
    """
    from distributed.comm.addressing import parse_address, parse_host_port

    what = f'--scheduler {address!r}: expected [tcp://]HOST:PORT, e.g. tcp://10.0.0.5:8786'
    try:
        scheme, location = parse_address(address, strict=False)
    except (ValueError, TypeError) as err:
        raise ParameterError(f'{what} ({" ".join(str(err).split())})') from None
    if scheme not in SCHEDULER_SCHEMES:
        raise ParameterError(f'{what} (scheme {scheme!r} is not one of '
                             f'{", ".join(SCHEDULER_SCHEMES)})')
    try:
        host, port = parse_host_port(location)
    except (ValueError, TypeError) as err:
        raise ParameterError(f'{what} ({" ".join(str(err).split())})') from None
    if not host or not isinstance(port, int) or not 1 <= port <= 65535:
        raise ParameterError(f'{what} (port {port!r} is not in 1-65535)')


@contextmanager
def dask_client(*, workers: int | None = None, scheduler: str | None = None) -> Iterator[Any]:
    """
    A Dask client (module docstring), closed (and its local cluster stopped) on exit.

    :raises ParameterError: ``workers`` below 1, or the scheduler cannot be reached.
    """
    import dask
    from distributed import Client

    if workers is not None and workers < 1:
        raise ParameterError(f'--workers must be at least 1, got {workers}')
    single = dict.fromkeys(THREAD_VARIABLES, '1')
    with dask.config.set({'distributed.nanny.pre-spawn-environ': single,
                          'distributed.scheduler.work-stealing': True}):
        if scheduler:
            check_scheduler_address(scheduler)
            try:
                client = Client(scheduler, timeout=CONNECT_TIMEOUT_S, set_as_default=False)
            except (OSError, TimeoutError, ValueError) as err:
                raise ParameterError(f'cannot reach the dask scheduler at {scheduler}: '
                                     f'{" ".join(str(err).split()) or type(err).__name__}'
                                     ) from None
            try:
                _wait_for_a_worker(client, scheduler)
                yield client
            finally:
                client.close()
            return
        cluster = _local_cluster(workers or default_workers(), single)
        try:
            with Client(cluster, set_as_default=False) as client:
                yield client
        finally:
            cluster.close()


def _local_cluster(workers: int, environment: dict[str, str]) -> Any:
    """``workers`` worker processes and their scheduler on loopback, serving no HTTP."""
    from distributed import Nanny, SpecCluster
    from distributed.worker_memory import parse_memory_limit

    from npts_ros.fleet.nohttp import NoHttpScheduler, NoHttpWorker

    scheduler = {'cls': NoHttpScheduler,
                 'options': {'host': '127.0.0.1', 'port': 0, 'dashboard': False,
                             'dashboard_address': None}}
    worker = {'cls': Nanny,
              'options': {'host': '127.0.0.1', 'nthreads': 1, 'worker_class': NoHttpWorker,
                          'dashboard': False, 'dashboard_address': None, 'env': environment,
                          'memory_limit': parse_memory_limit('auto', 1, workers, logger=_LOG),
                          'silence_logs': logging.CRITICAL,
                          'preload': ['npts_ros.fleet.workerinit']}}
    return SpecCluster(scheduler=scheduler, workers=dict.fromkeys(range(workers), worker),
                       worker=worker, silence_logs=logging.CRITICAL)


def _wait_for_a_worker(client: Any, scheduler: str) -> None:
    """:raises ParameterError: the scheduler has had no worker for :data:`WORKER_WAIT_S`."""
    try:
        client.wait_for_workers(1, timeout=WORKER_WAIT_S)
    except TimeoutError:
        raise ParameterError(f'the dask scheduler at {scheduler} has no worker after '
                             f'{WORKER_WAIT_S:g} s: start one (dask worker {scheduler})'
                             ) from None


def worker_count(client: Any) -> int:
    """Workers the client's scheduler has now."""
    return len(client.scheduler_info(n_workers=-1).get('workers', {}))


def run_all(client: Any, function: Callable[[T], Any], items: Sequence[T], *,
            keys: Sequence[str], failed: Callable[[Any], bool] = lambda result: False,
            progress: TextIO | None = None, unit: str = 'bag') -> Iterator[tuple[int, Any]]:
    """
    ``function(item)`` for every item, one task each; yields ``(index, result)`` as they end.

    An exception (from the task, or a lost worker) is yielded as the result. ``failed(result)``
    says whether a result counts as a failure in the progress bar.
    """
    from distributed import as_completed

    if not items:
        return
    futures = [client.submit(function, item, key=key, pure=False, retries=0)
               for item, key in zip(items, keys)]
    index = {future.key: i for i, future in enumerate(futures)}
    bar = FleetProgress(progress, len(items), unit=unit)
    try:
        for future in as_completed(futures, loop=client.loop):
            try:
                result = future.result()
            except Exception as err:  # noqa: BLE001 - reported as that item's result
                result = err
            bar.update(isinstance(result, Exception) or failed(result))
            yield index[future.key], result
            future.release()
    finally:
        bar.close()
        for future in futures:
            if not future.done():
                future.cancel()


class FleetProgress:
    """Items done of total, rate and failures on a stream (nothing when ``stream`` is None)."""

    def __init__(self, stream: TextIO | None, total: int, *, unit: str = 'bag') -> None:
        """Start the bar."""
        self.failures = 0
        self._bar = None if stream is None else tqdm(
            total=total, unit=unit, desc='batch', file=stream, mininterval=0.5,
            dynamic_ncols=True, leave=True, postfix={'failed': 0})

    def update(self, failed: bool) -> None:
        """One more item done (``failed``: it failed)."""
        self.failures += bool(failed)
        if self._bar is not None:
            if failed:
                self._bar.set_postfix(failed=self.failures, refresh=False)
            self._bar.update(1)

    def close(self) -> None:
        """End the bar."""
        if self._bar is not None:
            self._bar.close()
