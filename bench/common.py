"""Shared helpers: machine description, ROS environment, child processes, statistics."""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

#: The repository root (bench/ lives in it).
ROOT = Path(__file__).resolve().parents[1]
#: Thread-count variables of the BLAS/OpenMP libraries numpy and scipy may use.
THREAD_VARIABLES = ('OPENBLAS_NUM_THREADS', 'OMP_NUM_THREADS', 'MKL_NUM_THREADS')


def log(message: str) -> None:
    """One progress line, flushed at once."""
    print(f'[bench {time.strftime("%H:%M:%S")}] {message}', flush=True)


def machine() -> dict[str, Any]:
    """CPU model, core count, load and library versions of this machine."""
    model = platform.processor() or 'unknown'
    try:
        for line in Path('/proc/cpuinfo').read_text().splitlines():
            if line.startswith('model name'):
                model = line.split(':', 1)[1].strip()
                break
    except OSError:
        pass
    import numpy
    import scipy
    info: dict[str, Any] = {
        'cpu_model': model,
        'cores': os.cpu_count(),
        'load_average_1_5_15': [round(x, 2) for x in os.getloadavg()],
        'python': platform.python_version(),
        'numpy': numpy.__version__,
        'scipy': scipy.__version__,
        'platform': platform.platform(),
        'blas_threads_env': {k: os.environ.get(k) for k in THREAD_VARIABLES},
    }
    try:
        import rclpy  # noqa: F401
        from importlib.metadata import version
        info['rclpy'] = version('ros-jazzy-rclpy')
    except Exception:  # noqa: BLE001 - informative only
        pass
    return info


def ros_env(domain_id: int, extra: Mapping[str, str] | None = None) -> dict[str, str]:
    """The environment for a ROS process of this run: loopback discovery, our domain."""
    env = dict(os.environ)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env['ROS_DOMAIN_ID'] = str(domain_id)
    env['PYTHONUNBUFFERED'] = '1'
    env.update(extra or {})
    return env


def die_with_parent() -> None:
    """``preexec_fn`` for child processes: SIGKILL them if the bench dies (Linux prctl).

    An rclpy EventsExecutor ignores SIGINT and SIGTERM; without this a killed bench would
    leave its children spinning.
    """
    try:
        import ctypes
        import signal
        ctypes.CDLL('libc.so.6', use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


def child_command(mode: str, *args: object) -> list[str]:
    """``python -m bench.child MODE ARGS``: one of the helper programs of :mod:`bench.child`."""
    return [sys.executable, '-m', 'bench.child', mode, *map(str, args)]


def measured_run(command: Sequence[str], *, timeout_s: float,
                 env: Mapping[str, str] | None = None) -> dict[str, Any]:
    """
    Run ``command`` to completion under :mod:`bench.child`'s ``measure`` wrapper.

    :returns: ``{'wall_s', 'peak_rss_mb', 'returncode', 'stdout', 'stderr'}`` of the command
        (peak RSS of that process alone: the wrapper's only child).
    """
    wrapper = child_command('measure', '--', *command)
    done = subprocess.run(wrapper, capture_output=True, text=True, timeout=timeout_s,
                          cwd=ROOT, env=dict(env) if env is not None else None)
    if done.returncode != 0:
        raise RuntimeError(f'{" ".join(command)} failed ({done.returncode}): '
                           f'{done.stderr.strip()[-2000:]}')
    return json.loads(done.stdout.strip().splitlines()[-1])


def percentiles_ms(values_ns: np.ndarray) -> tuple[float, float]:
    """p50 and p99 of nanosecond values, in ms (NaN for no values)."""
    if len(values_ns) == 0:
        return float('nan'), float('nan')
    p50, p99 = np.percentile(values_ns, [50, 99]) / 1e6
    return float(p50), float(p99)


def ratio(numerator: float | None, denominator: float | None) -> float | None:
    """``numerator / denominator``, None when either is missing or the denominator is 0."""
    if numerator is None or denominator is None or denominator == 0:
        return None
    if not (np.isfinite(numerator) and np.isfinite(denominator)):
        return None
    return float(numerator) / float(denominator)


def rounded(value: Any, digits: int = 4) -> Any:
    """Round floats (recursively in dicts and lists) to ``digits`` significant digits."""
    if isinstance(value, float):
        return float(f'{value:.{digits}g}') if np.isfinite(value) else None
    if isinstance(value, dict):
        return {k: rounded(v, digits) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [rounded(v, digits) for v in value]
    return value
