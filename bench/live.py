"""
Live figures: the estimator node in its own process, fed by a publisher process.

For each target (the node, or the bare rclpy relay of :mod:`bench.child` as the baseline,
each with the SingleThreadedExecutor and the EventsExecutor) three processes run: the target,
a receiver of its output (``neonate/accel``, or ``relay/imu``) and a publisher of
``floor/imu`` that steps through rising rates (:data:`RATES_HZ`, :data:`STEP_S` each, a pause
between steps). The publisher stamps each message on a nominal grid with 20 us jitter (the
synth tool's default) and records when it really published it; the receiver records when
each output arrived and the input stamp it carries. From those:

* lost messages per step: published stamps that never came back;
* latency: receipt minus the real publish time, p50 and p99, the first messages of each
  step (warm-up, a new rate being adopted) left out;
* CPU share of the target process over each step (psutil, % of one core).

The highest zero-loss rate is the highest step that lost nothing, with every slower step
lossless too and the publisher within 5 % of the rate. Everything ends by itself: the
publisher after its ramp, the receiver and the target at deadlines.
"""

from __future__ import annotations

import json
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from bench.common import (ROOT, child_command, die_with_parent, log, percentiles_ms, ratio,
                          ros_env)
from npts_ros.msgs.topics import NEONATE_ACCEL_TOPIC

#: Publishing rates of the ramp, Hz.
RATES_HZ = (200, 500, 1000, 2000, 3000, 4000, 5000, 6500, 8000, 10000)
#: Seconds per rate step.
STEP_S = 2.0
#: Pause between steps (the target drains), s.
PAUSE_S = 0.7
#: Messages at the start of each step left out of the latency figures.
SETTLE_MESSAGES = 100
#: Warm-up before the ramp (the node holds its first samples until it knows the period).
WARMUP = (200, 1.5)
EXECUTORS = ('single', 'events')
#: Rate at which latencies and CPU are compared, Hz.
LATENCY_RATE_HZ = 1000.0


def _node_command(parameters: dict[str, Any] | None = None) -> list[str]:
    command = [sys.executable, '-m', 'npts_ros', 'estimator']
    if parameters:
        command.append('--ros-args')
        for name, value in parameters.items():
            command += ['-p', f'{name}:={value}']
    return command


def _node_env(domain: int) -> dict[str, str]:
    # The node has no executor switch: rclpy.spin, i.e. a SingleThreadedExecutor.
    return ros_env(domain)


def _terminate(process: subprocess.Popen, timeout_s: float = 5.0) -> None:
    """Ctrl-C, then SIGKILL after ``timeout_s`` (an EventsExecutor ignores SIGINT)."""
    if process.poll() is None:
        process.send_signal(signal.SIGINT)
        try:
            process.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait(timeout=timeout_s)


def _wait_for(path: Path, process: subprocess.Popen, timeout_s: float) -> bool:
    """Wait until ``path`` exists (the receiver sees the target's publisher)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline and process.poll() is None:
        if path.exists():
            return True
        time.sleep(0.05)
    return False


def _tail(path: Path) -> str:
    return path.read_text(errors='replace')[-2000:] if path.exists() else ''


def run_target(kind: str, executor: str, domain: int, *, rates: tuple[int, ...] = RATES_HZ,
               step_s: float = STEP_S,
               parameters: dict[str, Any] | None = None) -> dict[str, Any]:
    """
    Run one target (``'node'`` or ``'relay'``) through the ramp; per-step figures.

    :param parameters: ROS parameters for the node (``-p name:=value``).
    """
    import psutil

    steps = [WARMUP] + [(rate, step_s) for rate in rates]
    ramp_s = sum(s for _, s in steps) + PAUSE_S * len(steps)
    lifetime_s = ramp_s + 45.0
    work = Path(tempfile.mkdtemp(prefix='npts_live_'))
    env = _node_env(domain) if kind == 'node' else ros_env(domain)
    if kind == 'node':
        target_cmd = _node_command(parameters)
        out_topic, out_type = NEONATE_ACCEL_TOPIC, 'accel'
    else:
        target_cmd = child_command('relay', executor, lifetime_s)
        out_topic, out_type = 'relay/imu', 'imu'
    processes: list[subprocess.Popen] = []
    logs = {name: open(work / f'{name}.log', 'w')  # noqa: SIM115 - closed below
            for name in ('target', 'receiver', 'publisher')}
    try:
        target = subprocess.Popen(target_cmd, cwd=ROOT, env=env, stdout=logs['target'],
                                  stderr=subprocess.STDOUT, preexec_fn=die_with_parent)
        processes.append(target)
        received = work / 'received.npz'
        receiver = subprocess.Popen(
            child_command('receiver', out_topic, out_type, lifetime_s, received),
            cwd=ROOT, env=ros_env(domain), stdout=logs['receiver'], stderr=subprocess.STDOUT,
            preexec_fn=die_with_parent)
        processes.append(receiver)
        if not _wait_for(Path(str(received) + '.ready'), receiver, 30.0):
            raise RuntimeError(f'{kind}/{executor}: the receiver never saw {out_topic}: '
                               f'{_tail(work / "target.log")}')
        probe = psutil.Process(target.pid)
        idle_before, idle_t = sum(probe.cpu_times()[:2]), time.monotonic()
        time.sleep(1.0)                  # nothing published yet: the target's idle cost
        idle_percent = 100.0 * (sum(probe.cpu_times()[:2]) - idle_before) / (
            time.monotonic() - idle_t)
        publisher = subprocess.Popen(
            child_command('publisher', json.dumps({'steps': steps, 'pause_s': PAUSE_S}),
                          work / 'published.npz'),
            cwd=ROOT, env=ros_env(domain), stdout=logs['publisher'], stderr=subprocess.STDOUT,
            preexec_fn=die_with_parent)
        processes.append(publisher)
        cpu: list[tuple[float, float]] = []
        deadline = time.monotonic() + ramp_s + 40.0
        while publisher.poll() is None and time.monotonic() < deadline:
            times = probe.cpu_times()
            cpu.append((time.monotonic(), times.user + times.system))
            time.sleep(0.1)
        if publisher.poll() is None:
            raise RuntimeError(f'{kind}/{executor}: the publisher did not finish in time')
        if publisher.returncode != 0:
            raise RuntimeError(f'publisher failed: {_tail(work / "publisher.log")}')
        time.sleep(1.5)                            # last outputs in flight
        _terminate(receiver)
        target.send_signal(signal.SIGINT)
        try:
            target.wait(timeout=5.0)
        except subprocess.TimeoutExpired:
            pass
        stopped = target.poll() is not None
        _terminate(target)
        if not received.exists():
            raise RuntimeError(f'receiver wrote nothing: {_tail(work / "receiver.log")}')
        result = _analyse(np.load(work / 'published.npz'), np.load(received), np.array(cpu))
        result.update({'idle_cpu_percent': idle_percent, 'stopped_on_sigint': stopped})
        return result
    finally:
        for process in reversed(processes):
            _terminate(process)
        for handle in logs.values():
            handle.close()
        shutil.rmtree(work, ignore_errors=True)


def _analyse(published: Any, received: Any, cpu: np.ndarray) -> dict[str, Any]:
    """Per-step loss, latency and CPU from the publisher's and receiver's records."""
    stamps, sent_ns = published['stamp_ns'], published['published_ns']
    order = np.argsort(received['stamp_ns'], kind='stable')
    got_stamps = received['stamp_ns'][order]
    got_ns = received['received_ns'][order]
    steps = []
    start = 0
    for rate, seconds, count, first_s, elapsed_s in published['steps']:
        count = int(count)
        own = slice(start, start + count)
        start += count
        if len(got_stamps):
            at = np.minimum(np.searchsorted(got_stamps, stamps[own]), len(got_stamps) - 1)
            found = got_stamps[at] == stamps[own]
            latency = (got_ns[at] - sent_ns[own])[found]
        else:
            found, latency = np.zeros(count, dtype=bool), np.empty(0, dtype=np.int64)
        latency = latency[SETTLE_MESSAGES:] if len(latency) > 2 * SETTLE_MESSAGES else latency
        p50, p99 = percentiles_ms(latency)
        share = float('nan')
        if len(cpu) > 2:
            inside = (cpu[:, 0] >= first_s) & (cpu[:, 0] <= first_s + elapsed_s)
            if inside.sum() >= 2:
                t, c = cpu[inside, 0], cpu[inside, 1]
                share = 100.0 * (c[-1] - c[0]) / (t[-1] - t[0])
        steps.append({'rate_hz': float(rate), 'sent': count, 'lost': int(count - found.sum()),
                      'achieved_rate_hz': count / elapsed_s, 'latency_p50_ms': p50,
                      'latency_p99_ms': p99, 'cpu_percent': share})
    ramp = steps[1:]                                  # the warm-up step is not a figure
    best = None
    for step in ramp:
        if step['lost'] or step['achieved_rate_hz'] < 0.95 * step['rate_hz']:
            break
        best = step
    return {'steps': steps, 'max_zero_loss_rate_hz': best['rate_hz'] if best else 0.0,
            'at_max': best}


def _step_at(result: dict[str, Any], rate: float) -> dict[str, Any] | None:
    for step in result['steps'][1:]:
        if step['rate_hz'] == rate:
            return step
    return None


def run(domain: int, *, rates: tuple[int, ...] = RATES_HZ, step_s: float = STEP_S,
        executors: tuple[str, ...] = EXECUTORS) -> dict[str, Any]:
    """
    The ``live`` section of results.json.

    The relay runs with each executor; the node (which spins with ``rclpy.spin``, a
    SingleThreadedExecutor) with its defaults, then processing on arrival
    (``input.batch_period_s`` 0). The node is compared with the relay on the same executor.
    """
    runs: dict[str, dict[str, Any]] = {}

    def one(key: str, kind: str, executor: str, parameters: dict[str, Any] | None) -> None:
        log(f'live: {key}: ramp {rates[0]}..{rates[-1]} Hz, {step_s:g} s a step')
        try:
            result = run_target(kind, executor, domain, rates=rates, step_s=step_s,
                                parameters=parameters)
        except Exception as err:  # noqa: BLE001 - one failed target must not end the run
            log(f'live: {key} failed: {err}')
            runs[key] = {'error': str(err)}
            return
        result['parameters'] = parameters or {}
        runs[key] = result
        at = result['at_max'] or {}
        log(f'live: {key}: zero loss up to {result["max_zero_loss_rate_hz"]:g} Hz (p50 '
            f'{at.get("latency_p50_ms", float("nan")):.2f} ms, p99 '
            f'{at.get("latency_p99_ms", float("nan")):.2f} ms, CPU '
            f'{at.get("cpu_percent", float("nan")):.0f} % there); idle CPU '
            f'{result["idle_cpu_percent"]:.0f} %, stopped on Ctrl-C: '
            f'{result["stopped_on_sigint"]}')

    for executor in executors:
        one(f'relay_{executor}', 'relay', executor, None)
    one('node', 'node', 'single', None)
    one('node_on_arrival', 'node', 'single', {'input.batch_period_s': 0.0})
    relay_executor = max(executors, key=lambda e: (_rate(runs, f'relay_{e}'),
                                                   -_p99(runs, f'relay_{e}')))
    relay = runs.get('relay_single', {})
    summary: dict[str, Any] = {
        'executor': 'single',
        'node_executor': 'rclpy.spin (SingleThreadedExecutor)',
        'relay_best_executor': relay_executor,
        'relay_executors': {e: {'max_zero_loss_rate_hz': _rate(runs, f'relay_{e}'),
                                'idle_cpu_percent': runs.get(f'relay_{e}', {}).get(
                                    'idle_cpu_percent'),
                                'stopped_on_sigint': runs.get(f'relay_{e}', {}).get(
                                    'stopped_on_sigint')} for e in executors},
        **_compare(runs.get('node', {}), relay),
        'node_cpu_percent_at_max': (runs.get('node', {}).get('at_max') or {}).get(
            'cpu_percent'),
        'on_arrival': _compare(runs.get('node_on_arrival', {}), relay),
        'stamps': 'nominal grid + 20 us jitter; latency from the real publish time',
        'runs': runs,
    }
    # the figures: the node with its default settings at 1 kHz, and the relay there
    summary['default_latency_p99_ms'] = summary['latency_p99_ms']
    summary['default_added_latency_p99_ms'] = summary['added_latency_p99_ms']
    summary['default_cpu_percent'] = summary['node_cpu_percent']
    return summary


def _rate(runs: dict[str, dict[str, Any]], key: str) -> float:
    return float(runs.get(key, {}).get('max_zero_loss_rate_hz', 0.0))


def _compare(node: dict[str, Any], relay: dict[str, Any], *,
             at_hz: float = LATENCY_RATE_HZ) -> dict[str, Any]:
    """
    Node against relay: zero-loss rates, and latency and CPU at ``at_hz`` (1 kHz, the
    paper's IMU rate, where neither is near its limit) and at the highest rate both sustain.
    """
    node_rate = float(node.get('max_zero_loss_rate_hz', 0.0))
    relay_rate = float(relay.get('max_zero_loss_rate_hz', 0.0))
    node_at = _step_at(node, at_hz) if 'steps' in node else None
    relay_at = _step_at(relay, at_hz) if 'steps' in relay else None
    if node_at and node_at['lost'] or relay_at and relay_at['lost']:
        node_at = relay_at = None
    common = min(node_rate, relay_rate)
    node_common = _step_at(node, common) if common and 'steps' in node else None
    relay_common = _step_at(relay, common) if common and 'steps' in relay else None

    def get(step: dict[str, Any] | None, key: str) -> float | None:
        return None if step is None else step.get(key)

    return {
        'parameters': node.get('parameters'),
        'max_zero_loss_rate_hz': node_rate,
        'relay_max_zero_loss_rate_hz': relay_rate,
        'rate_over_relay': ratio(node_rate, relay_rate),
        'latency_rate_hz': at_hz,
        'latency_p50_ms': get(node_at, 'latency_p50_ms'),
        'latency_p99_ms': get(node_at, 'latency_p99_ms'),
        'relay_latency_p50_ms': get(relay_at, 'latency_p50_ms'),
        'relay_latency_p99_ms': get(relay_at, 'latency_p99_ms'),
        'added_latency_p99_ms': (None if not (node_at and relay_at) else
                                 node_at['latency_p99_ms'] - relay_at['latency_p99_ms']),
        'node_cpu_percent': get(node_at, 'cpu_percent'),
        'relay_cpu_percent': get(relay_at, 'cpu_percent'),
        'common_rate_hz': common,
        'latency_p50_ms_at_common': get(node_common, 'latency_p50_ms'),
        'latency_p99_ms_at_common': get(node_common, 'latency_p99_ms'),
        'relay_latency_p50_ms_at_common': get(relay_common, 'latency_p50_ms'),
        'relay_latency_p99_ms_at_common': get(relay_common, 'latency_p99_ms'),
    }


def _p99(runs: dict[str, dict[str, Any]], key: str) -> float:
    at = runs.get(key, {}).get('at_max') or {}
    value = at.get('latency_p99_ms')
    return float(value) if value is not None and np.isfinite(value) else float('inf')
