"""
Offline figures: a 278 s, 1 kHz synthetic bag through ``replay`` end to end.

The bag is made with ``python -m npts_ros synth`` in a temporary folder (deleted after).
Baseline, same bag, same run: reading and deserialising every floor IMU message with
rosbags (``AnyReader`` and the Jazzy typestore), each in its own process so that its peak
RSS is its own. The baseline and the two replays (``--no-plots``, and with plots) run in
turn, :data:`ROUNDS` times; the figures are the medians. The project's bulk reader (the numpy CDR decoder) is timed alone as well.
"""

from __future__ import annotations

import json
import shutil
import statistics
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
#: Rounds of (baseline, replay --no-plots, replay end to end), taken in turn.
ROUNDS = 3


def _replay_command(bag: Path, out: Path) -> list[str]:
    return [sys.executable, '-m', 'npts_ros', 'replay', str(bag), '-o', str(out),
            '--no-plots', '--quiet', '--overwrite']


def _median(values: list[float]) -> float:
    return float(statistics.median(values))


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
        fast = measured_run(child_command('fastread', bag, TOPIC), timeout_s=600)
        fast_stats = json.loads(fast['stdout'].strip().splitlines()[-1])
        log(f'offline: bulk reader {fast["wall_s"]:.1f} s')
        replay_available = (ROOT / 'npts_ros' / 'tools' / 'replay.py').exists()
        if not replay_available:
            raise RuntimeError('npts_ros/tools/replay.py is missing: no replay to measure')
        # the baseline and the two replays in turn, ROUNDS times: the medians (and the
        # ratios of the medians) do not move with one slow or lucky minute of the machine
        bases, replays, wholes, firsts = [], [], [], []
        for round_ in range(1, ROUNDS + 1):
            log(f'offline: round {round_}/{ROUNDS}: rosbags read + deserialise (typestore); '
                'replay --no-plots; replay with plots (first message timed)')
            base = measured_run(child_command('deserialize', bag, TOPIC), timeout_s=600)
            bases.append(base)
            replays.append(measured_run(_replay_command(bag, work / 'out'), timeout_s=900))
            whole = measured_run(child_command('replay-timed', bag, work / 'whole'),
                                 timeout_s=900)
            wholes.append(whole)
            firsts.append(json.loads(whole['stdout'].strip().splitlines()[-1])
                          ['first_message_s'])
            log(f'offline: deserialise {base["wall_s"]:.2f} s, replay --no-plots '
                f'{replays[-1]["wall_s"]:.2f} s, end to end {whole["wall_s"]:.2f} s, first '
                f'message at {firsts[-1]:.2f} s')
        base_stats = json.loads(bases[0]['stdout'].strip().splitlines()[-1])
        messages = int(base_stats['messages'])
        base_s = _median([b['wall_s'] for b in bases])
        replay_s = _median([r['wall_s'] for r in replays])
        whole_s = _median([w['wall_s'] for w in wholes])
        first_s = _median(firsts)
        result: dict[str, Any] = {
            'messages': messages,
            'bag_duration_s': duration_s,
            'bag_rate_hz': RATE_HZ,
            'rounds': ROUNDS,
            'replay_msgs_per_s': messages / replay_s,
            'end_to_end_msgs_per_s': messages / whole_s,
            'end_to_end_wall_s': whole_s,
            'end_to_end_peak_rss_mb': max(w['peak_rss_mb'] for w in wholes),
            'first_message_s': first_s,
            'read_deserialize_msgs_per_s': messages / base_s,
            'peak_rss_mb': max(r['peak_rss_mb'] for r in replays),
            'read_deserialize_peak_rss_mb': max(b['peak_rss_mb'] for b in bases),
            'replay_wall_s': replay_s,
            'read_deserialize_wall_s': base_s,
            'walls_s': {'read_deserialize': [b['wall_s'] for b in bases],
                        'replay_no_plots': [r['wall_s'] for r in replays],
                        'end_to_end': [w['wall_s'] for w in wholes],
                        'first_message': firsts},
            'bulk_read_msgs_per_s': int(fast_stats['messages']) / fast['wall_s'],
            'synth_wall_s': synth_s,
            'timing': 'wall time of each whole process, interpreter start included; '
                      'medians of the rounds',
        }
        result['replay_over_read_deserialize'] = ratio(result['replay_msgs_per_s'],
                                                       result['read_deserialize_msgs_per_s'])
        result['end_to_end_over_read_deserialize'] = ratio(
            result['end_to_end_msgs_per_s'], result['read_deserialize_msgs_per_s'])
        return result
    finally:
        shutil.rmtree(work, ignore_errors=True)
