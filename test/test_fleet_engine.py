"""The engine (npts_ros.fleet.engine): tasks on a local cluster, failures as results, progress;
and the fleet modules import without Dask or pyarrow (they load them only to run)."""

from __future__ import annotations

import io
import os
import subprocess
import sys

import pytest

from npts_ros.errors import ParameterError
from npts_ros.fleet.engine import FleetProgress, dask_client, run_all


def square_or_fail(x: int) -> int:
    if x == 3:
        raise ValueError('three is refused')
    return x * x


def blas_threads(_: int) -> str:
    return os.environ.get('OPENBLAS_NUM_THREADS', '')


@pytest.mark.slow
def test_local_cluster_runs_every_item_and_returns_failures_as_results():
    stream = io.StringIO()
    with dask_client(workers=2) as client:
        info = client.scheduler_info(n_workers=-1)
        assert len(info['workers']) == 2
        assert all(address.startswith('tcp://127.0.0.1:') for address in info['workers'])
        assert info['address'].startswith('tcp://127.0.0.1:')
        done = dict(run_all(client, square_or_fail, list(range(6)),
                            keys=[f'sq-{i}' for i in range(6)], progress=stream))
        threads = dict(run_all(client, blas_threads, [0, 1], keys=['t0', 't1']))
    assert sorted(done) == list(range(6))
    assert [done[i] for i in (0, 1, 2, 4, 5)] == [0, 1, 4, 16, 25]
    assert isinstance(done[3], ValueError) and 'three is refused' in str(done[3])
    assert set(threads.values()) == {'1'}               # one BLAS thread per worker process
    assert '6/6' in stream.getvalue() and 'failed=1' in stream.getvalue()


def test_progress_counts_failures_and_is_silent_without_a_stream():
    stream = io.StringIO()
    bar = FleetProgress(stream, 3)
    for failed in (False, True, True):
        bar.update(failed)
    bar.close()
    assert bar.failures == 2 and '3/3' in stream.getvalue() and 'failed=2' in stream.getvalue()
    quiet = FleetProgress(None, 2)
    quiet.update(True)
    quiet.close()
    assert quiet.failures == 1


def test_zero_workers_is_refused():
    with pytest.raises(ParameterError, match='--workers must be at least 1'):
        with dask_client(workers=0):
            pass


def test_fleet_modules_import_without_dask_or_pyarrow():
    modules = ['npts_ros.fleet.' + m for m in ('batch', 'digests', 'discovery', 'engine',
                                               'jointfit', 'metadata', 'report', 'row',
                                               'table', 'task')] + ['npts_ros.tools.batch']
    code = ('import importlib, sys\n'
            "for name in ('dask', 'distributed', 'pyarrow'):\n"
            '    sys.modules[name] = None\n'
            f'for name in {modules!r}:\n'
            '    importlib.import_module(name)\n')
    result = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True)
    assert result.returncode == 0, result.stderr


def _listening_ports(process: 'psutil.Process') -> set[int]:
    ports = set()
    for p in [process, *process.children(recursive=True)]:
        try:
            ports |= {c.laddr.port for c in p.net_connections('tcp')
                      if c.status == psutil.CONN_LISTEN}
        except psutil.NoSuchProcess:
            pass
    return ports


def _answers_http(port: int) -> bool:
    import socket
    with socket.create_connection(('127.0.0.1', port), timeout=5) as sock:
        sock.sendall(b'GET /health HTTP/1.0\r\nHost: 127.0.0.1\r\n\r\n')
        try:
            return sock.recv(5) == b'HTTP/'
        except (TimeoutError, ConnectionError):
            return False


psutil = pytest.importorskip('psutil')


@pytest.mark.slow
def test_two_local_clusters_at_once_serve_no_http_and_warn_nothing():
    # distributed's own LocalCluster(dashboard_address=None) still binds 8787 (and each
    # worker a port of its own); the second of two then warns on stderr
    code = ('import sys, psutil\n'
            'from npts_ros.fleet.engine import dask_client, _listening_ports, _answers_http\n'
            'with dask_client(workers=1) as a, dask_client(workers=1) as b:\n'
            '    ports = _listening_ports(psutil.Process())\n'
            '    print(sorted(ports), [p for p in ports if _answers_http(p)])\n'
            '    print(sum(1 for c in (a, b) if "dashboard" in c.scheduler_info()["services"]))\n')
    code = code.replace('npts_ros.fleet.engine import dask_client, ',
                        'npts_ros.fleet.engine import dask_client\nfrom test_fleet_engine import ')
    env = {**os.environ, 'PYTHONPATH': os.pathsep.join(
        [os.path.dirname(__file__), os.environ.get('PYTHONPATH', '')])}
    done = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                          timeout=240, env=env)
    assert done.returncode == 0, done.stderr
    ports, answering = done.stdout.splitlines()[0].split('] [')
    assert ports.count(',') >= 3                       # two schedulers, two nannies/workers
    assert answering == ']', done.stdout               # none speaks HTTP
    assert done.stdout.splitlines()[1] == '0'
    assert done.stderr.strip() == '', done.stderr
