"""
Offline figures: a 278 s, 1 kHz synthetic bag through ``replay`` end to end.

The bag is made with ``python -m npts_ros synth`` in a temporary folder (deleted after).
Baseline, same bag, same run: reading and deserialising every floor IMU message with
rosbags (``AnyReader`` and the Jazzy typestore), each in its own process so that its peak
RSS is its own. The project's bulk reader (the numpy CDR decoder) is timed alone as well.
"""

from __future__ import annotations

import json
import shutil
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from bench.common import ROOT, child_command, log, measured_run, ratio
from npts_ros.msgs.topics import FLOOR_IMU_TOPIC

DURATION_S = 278.0
RATE_HZ = 1000.0
TOPIC = FLOOR_IMU_TOPIC


def _replay_command(bag: Path, out: Path) -> list[str]:
    return [sys.executable, '-m', 'npts_ros', 'replay', str(bag), '-o', str(out),
            '--no-plots', '--quiet', '--overwrite']


def run(*, duration_s: float = DURATION_S) -> dict[str, Any]:
    """The ``offline`` section of results.json."""
    work = Path(tempfile.mkdtemp(prefix='npts_bench_'))
    try:
        bag = work / 'road'
        log(f'offline: synthesising a {duration_s:g} s, {RATE_HZ:g} Hz bag in {work}')
        started = time.perf_counter()
        measured_run([sys.executable, '-m', 'npts_ros', 'synth', '-o', str(bag),
                      '--duration', str(duration_s), '--rate', str(RATE_HZ)], timeout_s=600)
        synth_s = time.perf_counter() - started
        log('offline: baseline, rosbags read + deserialise (typestore)')
        base = measured_run(child_command('deserialize', bag, TOPIC), timeout_s=600)
        base_stats = json.loads(base['stdout'].strip().splitlines()[-1])
        messages = int(base_stats['messages'])
        log(f'offline: {messages} messages deserialised in {base["wall_s"]:.1f} s')
        fast = measured_run(child_command('fastread', bag, TOPIC), timeout_s=600)
        fast_stats = json.loads(fast['stdout'].strip().splitlines()[-1])
        log(f'offline: bulk reader {fast["wall_s"]:.1f} s')
        replay_available = (ROOT / 'npts_ros' / 'tools' / 'replay.py').exists()
        if not replay_available:
            raise RuntimeError('npts_ros/tools/replay.py is missing: no replay to measure')
        log('offline: replay BAG -o OUT --no-plots (end to end)')
        replay = measured_run(_replay_command(bag, work / 'out'), timeout_s=900)
        log(f'offline: replay {replay["wall_s"]:.1f} s, peak RSS {replay["peak_rss_mb"]:.0f} MB')
        log('offline: replay BAG -o OUT with plots (end to end, first message timed)')
        whole = measured_run(child_command('replay-timed', bag, work / 'whole'), timeout_s=900)
        first_s = json.loads(whole['stdout'].strip().splitlines()[-1])['first_message_s']
        log(f'offline: end to end {whole["wall_s"]:.1f} s, first message at {first_s:.2f} s')
        result: dict[str, Any] = {
            'messages': messages,
            'bag_duration_s': duration_s,
            'bag_rate_hz': RATE_HZ,
            'replay_msgs_per_s': messages / replay['wall_s'],
            'end_to_end_msgs_per_s': messages / whole['wall_s'],
            'end_to_end_wall_s': whole['wall_s'],
            'end_to_end_peak_rss_mb': whole['peak_rss_mb'],
            'first_message_s': first_s,
            'read_deserialize_msgs_per_s': messages / base['wall_s'],
            'peak_rss_mb': replay['peak_rss_mb'],
            'read_deserialize_peak_rss_mb': base['peak_rss_mb'],
            'replay_wall_s': replay['wall_s'],
            'read_deserialize_wall_s': base['wall_s'],
            'bulk_read_msgs_per_s': int(fast_stats['messages']) / fast['wall_s'],
            'synth_wall_s': synth_s,
            'timing': 'wall time of each whole process, interpreter start included',
        }
        result['replay_over_read_deserialize'] = ratio(result['replay_msgs_per_s'],
                                                       result['read_deserialize_msgs_per_s'])
        result['end_to_end_over_read_deserialize'] = ratio(
            result['end_to_end_msgs_per_s'], result['read_deserialize_msgs_per_s'])
        return result
    finally:
        shutil.rmtree(work, ignore_errors=True)
