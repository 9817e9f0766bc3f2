"""
Memory figures: does RSS stay flat over a long run?

* the node: fed by the publisher of :mod:`bench.child` at one high rate for
  :data:`FEED_S` seconds, its RSS sampled twice a second. An hour of 1 kHz data (3.6 M
  messages) at the rate this 2-core machine sustains would take far longer than a bench
  run, so the feed is scaled down (the figures say how many messages it was);
* the core: the :class:`Estimator` in its own process over up to an hour of 1 kHz data
  (3.6 M samples) in 1000-row blocks, scaled to what fits in :data:`CORE_BUDGET_S`.

* the offline replay (``replay``): long synthetic bags (:data:`REPLAY_CASES`: 2 h at
  400 Hz, 1 h and 2 h at 1 kHz), written block by block (:func:`write_long_bag`: synth's
  recording of :data:`BLOCK_S` seconds at a time, the stamps contiguous), each replayed end to
  end (plots and report) in a child process whose RSS, and its children's (the output
  worker and its fork), is sampled every :data:`SAMPLE_S`: the peak of the sum, of the
  replay's own process, and the wall time. Flat memory is the same peak for 1 h and 2 h.

``rss_start_mb`` is taken once the first tenth of the feed has passed (warm-up, caches,
allocator pools), ``rss_end_mb`` at its end; ``growth_mb_per_million`` is the slope of a
line through the second half.

``python -m bench.memory replay [HOURS@HZ ...]`` runs the replay cases alone and writes them
into ``bench/results.json`` under ``memory.replay``.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from bench.common import ROOT, child_command, die_with_parent, log, ros_env, rounded
from bench.live import PAUSE_S, WARMUP, _node_command, _node_env, _terminate

FEED_S = 60.0
CORE_SAMPLES = 3_600_000
CORE_BUDGET_S = 45.0
#: Replay cases: (hours, IMU rate Hz). The 8 h, 1 kHz air transport (28.8 M samples) writes
#: a ~17 GB output bag and takes ~10 min here: ``python -m bench.memory replay 8@1000``.
REPLAY_CASES = ((2.0, 400.0), (1.0, 1000.0), (2.0, 1000.0))
#: Seconds of road synthesised at a time for a long bag.
BLOCK_S = 600.0
#: RSS sampling period of the replay, s.
SAMPLE_S = 0.2


def _figures(samples: np.ndarray, rss_mb: np.ndarray, total: int) -> dict[str, Any]:
    """Start/end RSS and the late growth slope from (messages so far, RSS) samples."""
    start = int(np.searchsorted(samples, 0.1 * total))
    late = samples >= 0.5 * total
    slope = float('nan')
    if late.sum() >= 3 and np.ptp(samples[late]) > 0:
        slope = float(np.polyfit(samples[late] / 1e6, rss_mb[late], 1)[0])
    return {'rss_start_mb': float(rss_mb[min(start, len(rss_mb) - 1)]),
            'rss_end_mb': float(rss_mb[-1]), 'rss_max_mb': float(rss_mb.max()),
            'growth_mb_per_million': slope, 'samples': int(total)}


def node_memory(domain: int, rate_hz: float, *, feed_s: float = FEED_S) -> dict[str, Any]:
    """The node's RSS while it estimates ``rate_hz * feed_s`` messages."""
    import psutil

    work = Path(tempfile.mkdtemp(prefix='npts_mem_'))
    steps = [WARMUP, (rate_hz, feed_s)]
    target_log = open(work / 'node.log', 'w')  # noqa: SIM115 - closed below
    target = subprocess.Popen(_node_command(), cwd=ROOT, env=_node_env(domain),
                              stdout=target_log, stderr=subprocess.STDOUT,
                              preexec_fn=die_with_parent)
    publisher = None
    try:
        publisher = subprocess.Popen(
            child_command('publisher', json.dumps({'steps': steps, 'pause_s': PAUSE_S}),
                          work / 'published.npz'),
            cwd=ROOT, env=ros_env(domain), stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL, preexec_fn=die_with_parent)
        probe = psutil.Process(target.pid)
        points: list[tuple[float, float]] = []
        deadline = time.monotonic() + feed_s + 60.0
        while publisher.poll() is None and time.monotonic() < deadline:
            points.append((time.monotonic(), probe.memory_info().rss / 2 ** 20))
            time.sleep(0.5)
        if publisher.poll() is None or not (work / 'published.npz').exists():
            raise RuntimeError('the memory feed did not finish in time')
        steps_done = np.load(work / 'published.npz')['steps']
        rate, _, count, first_s, elapsed_s = steps_done[-1]
        t = np.array([p[0] for p in points])
        rss = np.array([p[1] for p in points])
        inside = (t >= first_s) & (t <= first_s + elapsed_s)
        fed = np.clip((t[inside] - first_s) / elapsed_s, 0.0, 1.0) * count
        result = _figures(fed, rss[inside], int(count))
        result.update({'rate_hz': float(rate), 'achieved_rate_hz': count / elapsed_s,
                       'feed_s': float(elapsed_s)})
        return result
    finally:
        if publisher is not None:
            _terminate(publisher)
        _terminate(target)
        target_log.close()
        shutil.rmtree(work, ignore_errors=True)


def core_memory(block_samples_per_s: float | None) -> dict[str, Any]:
    """The Estimator's RSS over up to 3.6 M samples (1 h at 1 kHz), in its own process."""
    rate = block_samples_per_s or 100_000.0
    samples = int(min(CORE_SAMPLES, max(100_000, rate * CORE_BUDGET_S)) // 1000 * 1000)
    work = Path(tempfile.mkdtemp(prefix='npts_core_mem_'))
    try:
        out = work / 'series.npy'
        subprocess.run(child_command('core-memory', samples, 1000.0, out), cwd=ROOT,
                       check=True, timeout=CORE_BUDGET_S * 6, capture_output=True)
        series = np.load(out)
        result = _figures(series[:, 0], series[:, 2], samples)
        result['seconds'] = float(series[-1, 1])
        result['hours_of_1khz_data'] = samples / 3.6e6
        return result
    finally:
        shutil.rmtree(work, ignore_errors=True)


def write_long_bag(path: Path, duration_s: float, rate_hz: float, *,
                   block_s: float = BLOCK_S) -> None:
    """
    A floor-IMU bag of ``duration_s`` at ``rate_hz`` in bounded memory: synth's recording
    (:func:`~npts_ros.sim.synth.synthesize_recording`, road class C at 70 km/h) of
    ``block_s`` at a time, a new seed per block, the stamps contiguous across blocks (the
    road changes at a block's start: a memory bench, not a road).
    """
    from npts_ros.bag.writer import BagWriter
    from npts_ros.msgs.cdr import imu_cdr
    from npts_ros.msgs.topics import IMU_TYPE
    from npts_ros.sim.synth import synthesize_recording
    from npts_ros.tools.synth import TOPICS, WRITE_BLOCK

    topic, frame_id = TOPICS['floor']
    bag = BagWriter(path, compress=True)
    bag.add_topic(topic, IMU_TYPE)
    per_block = int(round(block_s * rate_hz))
    total = int(round(duration_s * rate_hz))
    for k, first in enumerate(range(0, total, per_block)):
        n = min(per_block, total - first)
        floor = synthesize_recording(duration_s=n / rate_hz, fs=rate_hz, seed=k,
                                     stamp_jitter_s=20e-6,
                                     start_time_s=1.7e9 + first / rate_hz).floor
        gyro = np.diag([floor.angular_velocity_covariance0[0]] * 3).ravel()
        accel = np.diag([floor.linear_acceleration_covariance0[0]] * 3).ravel()
        for a in range(0, len(floor), WRITE_BLOCK):
            b = slice(a, a + WRITE_BLOCK)
            bag.write_many(topic, floor.receive_time_ns[b], imu_cdr(
                floor.header_stamp_ns[b], floor.linear_acceleration[b],
                floor.angular_velocity[b], frame_id=frame_id,
                angular_velocity_covariance=gyro, linear_acceleration_covariance=accel))
    bag.close()


def _tree_memory_mb(process: Any) -> tuple[float, float, float]:
    """``process``'s RSS, and the RSS and PSS summed over it and its descendants, MB.

    The output worker and its fork are forks: the pages they share with the replay count
    in each one's RSS (the sum overstates what the tree holds), once in the PSS sum
    (each shared page split between its sharers: what the tree costs the machine).
    """
    import psutil
    try:
        own = process.memory_full_info()
        rss, pss = own.rss, own.pss
        for child in process.children(recursive=True):
            try:
                info = child.memory_full_info()
            except psutil.Error:
                continue
            rss, pss = rss + info.rss, pss + info.pss
    except psutil.Error:
        return 0.0, 0.0, 0.0
    return own.rss / 2 ** 20, rss / 2 ** 20, pss / 2 ** 20


def replay_memory(hours: float, rate_hz: float) -> dict[str, Any]:
    """Peak RSS and wall time of ``replay`` (plots, report) over a synthetic long bag."""
    import psutil

    work = Path(tempfile.mkdtemp(prefix='npts_replay_mem_'))
    try:
        bag = work / 'bag'
        started = time.perf_counter()
        subprocess.run([sys.executable, '-m', 'bench.memory', 'write-bag', str(bag),
                        str(hours * 3600.0), str(rate_hz)], cwd=ROOT, check=True,
                       timeout=3600)
        bag_s = time.perf_counter() - started
        bag_mb = sum(f.stat().st_size for f in bag.rglob('*') if f.is_file()) / 2 ** 20
        log(f'memory: replay of {hours:g} h at {rate_hz:g} Hz ({bag_mb:.0f} MB bag, '
            f'written in {bag_s:.0f} s)')
        command = [sys.executable, '-m', 'npts_ros', 'replay', str(bag), '-o',
                   str(work / 'out'), '--quiet']
        started = time.perf_counter()
        replay = subprocess.Popen(command, cwd=ROOT, stdout=subprocess.DEVNULL,
                                  stderr=subprocess.PIPE, preexec_fn=die_with_parent)
        probe = psutil.Process(replay.pid)
        peaks = [0.0, 0.0, 0.0]
        while replay.poll() is None:
            peaks = [max(p, v) for p, v in zip(peaks, _tree_memory_mb(probe), strict=True)]
            time.sleep(SAMPLE_S)
        wall = time.perf_counter() - started
        stderr = replay.stderr.read().decode() if replay.stderr else ''
        if replay.returncode != 0:
            raise RuntimeError(f'replay failed ({replay.returncode}): {stderr[-500:]}')
        out_mb = sum(f.stat().st_size for f in (work / 'out').rglob('*')
                     if f.is_file()) / 2 ** 20
        samples = int(round(hours * 3600.0 * rate_hz))
        result = {'hours': hours, 'rate_hz': rate_hz, 'samples': samples,
                  'peak_pss_mb': peaks[2], 'peak_rss_replay_process_mb': peaks[0],
                  'peak_rss_sum_mb': peaks[1],
                  'wall_s': wall, 'samples_per_s': samples / wall, 'bag_mb': bag_mb,
                  'output_mb': out_mb, 'bag_write_s': bag_s}
        log(f'memory: replay {hours:g} h at {rate_hz:g} Hz: peak PSS {peaks[2]:.0f} MB, replay '
            f'process RSS {peaks[0]:.0f} MB, RSS sum {peaks[1]:.0f} MB, in {wall:.0f} s')
        return result
    finally:
        shutil.rmtree(work, ignore_errors=True)


def replay_cases(cases: tuple[tuple[float, float], ...] = REPLAY_CASES) -> dict[str, Any]:
    """The ``memory.replay`` figures: one entry per case, keyed ``'<hours>h_<rate>hz'``."""
    found: dict[str, Any] = {
        'note': f'replay end to end (plots, report.html), sampled every {SAMPLE_S:g} s: '
                'peak_pss_mb the PSS summed over the replay, its output worker and its '
                'fork (shared pages split between them: what the tree holds), '
                'peak_rss_replay_process_mb the replay process alone, peak_rss_sum_mb '
                'the RSS summed (shared pages counted in each fork: an upper bound); '
                f'synthetic floor-IMU bags written {BLOCK_S:g} s of road at a time'}
    for hours, rate in cases:
        key = f'{hours:g}h_{rate:g}hz'
        try:
            found[key] = replay_memory(hours, rate)
        except Exception as err:  # noqa: BLE001 - report and carry on
            log(f'memory: replay {key} failed: {err}')
            found[key] = {'error': str(err)}
    return found


def run(domain: int, *, rate_hz: float = 2000.0, block_samples_per_s: float | None = None,
        feed_s: float = FEED_S, replay: bool = True) -> dict[str, Any]:
    """The ``memory`` section of results.json (node figures at the top level; the replay's
    under ``replay``)."""
    log(f'memory: node fed at {rate_hz:g} Hz for {feed_s:g} s')
    try:
        node = node_memory(domain, rate_hz, feed_s=feed_s)
        log(f'memory: node RSS {node["rss_start_mb"]:.1f} -> {node["rss_end_mb"]:.1f} MB over '
            f'{node["samples"]} messages')
    except Exception as err:  # noqa: BLE001 - report and carry on with the core
        log(f'memory: node feed failed: {err}')
        node = {'error': str(err)}
    log('memory: core Estimator over up to 3.6 M samples')
    core = core_memory(block_samples_per_s)
    log(f'memory: core RSS {core["rss_start_mb"]:.1f} -> {core["rss_end_mb"]:.1f} MB over '
        f'{core["samples"]} samples')
    result = {k: node.get(k) for k in ('rss_start_mb', 'rss_end_mb', 'samples')}
    result.update({'node': node, 'core': core,
                   'note': 'node feed scaled down from 1 h of 1 kHz data to fit the run'})
    if replay:
        result['replay'] = replay_cases()
    return result


def main(argv: list[str]) -> int:
    """``replay [HOURS@HZ ...]``: the replay cases into results.json; ``write-bag``."""
    if argv[:1] == ['write-bag']:
        write_long_bag(Path(argv[1]), float(argv[2]), float(argv[3]))
        return 0
    if argv[:1] != ['replay']:
        print('usage: python -m bench.memory replay [HOURS@HZ ...] | write-bag PATH S HZ')
        return 2
    cases = tuple((float(h), float(r)) for h, r in (c.split('@') for c in argv[1:])) \
        or REPLAY_CASES
    found = replay_cases(cases)
    path = ROOT / 'bench' / 'results.json'
    results = json.loads(path.read_text()) if path.exists() else {}
    replay = results.setdefault('memory', {}).setdefault('replay', {})
    replay.update(found)
    from bench.__main__ import _targets         # the issue targets, with these figures
    results['targets'] = _targets(results)
    path.write_text(json.dumps(rounded(results), indent=2) + '\n')
    log(f'wrote {path} (memory.replay)')
    return 0


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))
