"""
``python -m bench [--only SECTION ...] [--quick] [-o results.json]``: run the benchmarks.

Sections run in the order core, offline, archive, live, memory; each one's failure is recorded in
the results (``error``) and the others still run. ``--quick`` shortens the live ramp and
the memory feed and skips the long replays of the memory section (for trying the harness,
not for quoting).
"""

from __future__ import annotations

import argparse
import json
import random
import sys
import time
from pathlib import Path
from typing import Any

from bench import archive, core, live, memory, offline
from bench.common import ROOT, log, machine, rounded

SECTIONS = ('core', 'offline', 'archive', 'live', 'memory')
#: Issue 7's targets: (section, key, comparison, value, what).
TARGETS = (
    ('estimator', 'per_sample_us_mean', '<=', 100.0, 'live path < 100 us per 1-row call'),
    ('estimator', 'block_samples_per_s', '>=', 300e3, 'blocks >= 300 k samples/s'),
    ('offline', 'replay_over_read_deserialize', '>=', 0.5,
     'replay >= 50 % of rosbags read + deserialise'),
    ('live', 'max_zero_loss_rate_hz', '>=', 2000.0, 'node zero loss at >= 2 kHz'),
    ('live', 'rate_over_relay', '>=', 0.8, 'node rate >= 80 % of the relay'),
    ('live', 'added_latency_p99_ms', '<=', 1.0, 'node p99 latency <= relay + 1 ms'),
    ('live.on_arrival', 'max_zero_loss_rate_hz', '>=', 2000.0,
     'on arrival: zero loss at >= 2 kHz'),
    ('live.on_arrival', 'rate_over_relay', '>=', 0.8, 'on arrival: rate >= 80 % of relay'),
    ('live.on_arrival', 'added_latency_p99_ms', '<=', 1.0,
     'on arrival: p99 <= relay + 1 ms'),
    ('memory', 'growth_mb', '<=', 5.0, 'node RSS flat (end - start <= 5 MB)'),
    # issue 16
    ('offline', 'end_to_end_over_read_deserialize', '>=', 1.0,
     'replay end to end >= 1.0x rosbags read+deserialise'),
    ('offline', 'first_message_s', '<=', 1.0, 'first message <= 1 s after process start'),
    ('live', 'default_added_latency_p99_ms', '<=', 2.0,
     'defaults, 1 kHz: p99 <= relay + 2 ms'),
    ('live', 'default_cpu_percent', '<=', 25.0, 'defaults, 1 kHz: node CPU <= 25 %'),
    ('live', 'max_zero_loss_rate_hz', '>=', 4000.0, 'defaults: zero loss at >= 4 kHz'),
    # issue 25
    ('memory.replay.2h_400hz', 'peak_pss_mb', '<=', 400.0,
     'replay 2 h at 400 Hz: memory (PSS) <= 400 MB'),
    ('memory.replay.2h_1000hz', 'peak_pss_mb', '<=', 400.0,
     'replay 2 h at 1 kHz: memory (PSS) <= 400 MB'),
)


def _targets(results: dict[str, Any]) -> list[dict[str, Any]]:
    rows = []
    for section, key, op, limit, what in TARGETS:
        place: Any = results
        for part in section.split('.'):
            place = place.get(part, {}) if isinstance(place, dict) else {}
        value = place.get(key)
        if section == 'memory' and key == 'growth_mb':
            start, end = results.get('memory', {}).get('rss_start_mb'), \
                results.get('memory', {}).get('rss_end_mb')
            value = None if start is None or end is None else end - start
        met = None if value is None else bool(value <= limit if op == "<=" else value >= limit)
        rows.append({'target': what, 'value': value, 'limit': f'{op} {limit:g}', 'met': met})
    return rows


def _fmt(value: float | None) -> str:
    return '-' if value is None else f'{value:.3g}'


def _get2(results: dict[str, Any], part: str, key: str, scale: float = 1.0) -> str:
    value = results.get('archive', {}).get(part, {}).get(key)
    return '-' if value is None else f'{value * scale:.3g}'


def _table(results: dict[str, Any]) -> str:
    """The printed summary: figures, baselines, ratios, targets."""
    def get(section: str, key: str, scale: float = 1.0, fmt: str = '{:.3g}') -> str:
        value = results.get(section, {}).get(key)
        return '-' if value is None else fmt.format(value * scale)

    lines = [
        f'machine: {results["machine"]["cpu_model"]}, {results["machine"]["cores"]} cores, '
        f'load {results["machine"]["load_average_1_5_15"]}',
        '',
        f'{"figure":46s} {"value":>12s} {"baseline":>12s} {"ratio":>8s}',
        f'{"stepper step (us/sample) vs numpy matvec":46s} {get("stepper", "per_sample_us"):>12s}'
        f' {get("stepper", "baseline_numpy_matvec_us"):>12s} '
        f'{get("stepper", "step_over_matvec"):>8s}',
        f'{"stepper run (M samples/s) vs scipy dlsim":46s} '
        f'{get("stepper", "array_samples_per_s", 1e-6):>12s} '
        f'{get("stepper", "baseline_dlsim_samples_per_s", 1e-6):>12s} '
        f'{get("stepper", "run_over_dlsim"):>8s}',
        f'{"estimator 1-row call (us) vs stepper step":46s} '
        f'{get("estimator", "per_sample_us_mean"):>12s} {get("stepper", "per_sample_us"):>12s} '
        f'{get("estimator", "live_over_step"):>8s}',
        f'{"estimator blocks (k samples/s) vs stepper run":46s} '
        f'{get("estimator", "block_samples_per_s", 1e-3):>12s} '
        f'{get("stepper", "array_samples_per_s", 1e-3):>12s} '
        f'{get("estimator", "block_over_run"):>8s}',
        f'{"replay (k msgs/s) vs rosbags read+deserialise":46s} '
        f'{get("offline", "replay_msgs_per_s", 1e-3):>12s} '
        f'{get("offline", "read_deserialize_msgs_per_s", 1e-3):>12s} '
        f'{get("offline", "replay_over_read_deserialize"):>8s}',
        f'{"replay end to end (k msgs/s) vs read+deser.":46s} '
        f'{get("offline", "end_to_end_msgs_per_s", 1e-3):>12s} '
        f'{get("offline", "read_deserialize_msgs_per_s", 1e-3):>12s} '
        f'{get("offline", "end_to_end_over_read_deserialize"):>8s}',
        f'{"replay first message (s after process start)":46s} '
        f'{get("offline", "first_message_s"):>12s} {"":>12s} {"":>8s}',
        f'{"replay peak RSS (MB) vs read+deserialise":46s} {get("offline", "peak_rss_mb"):>12s} '
        f'{get("offline", "read_deserialize_peak_rss_mb"):>12s} {"":>8s}',
        f'{"batch archive (bags/s) 2 workers vs 1":46s} '
        f'{_get2(results, "workers_2", "bags_per_s"):>12s} '
        f'{_get2(results, "workers_1", "bags_per_s"):>12s} '
        f'{get("archive", "speedup_2_over_1"):>8s}',
        f'{"batch archive (k samples/s) 2 workers vs 1":46s} '
        f'{_get2(results, "workers_2", "samples_per_s", 1e-3):>12s} '
        f'{_get2(results, "workers_1", "samples_per_s", 1e-3):>12s} {"":>8s}',
        f'{"node zero-loss rate (Hz) vs relay":46s} {get("live", "max_zero_loss_rate_hz"):>12s} '
        f'{get("live", "relay_max_zero_loss_rate_hz"):>12s} {get("live", "rate_over_relay"):>8s}',
        f'{"node latency p50 (ms) vs relay":46s} {get("live", "latency_p50_ms"):>12s} '
        f'{get("live", "relay_latency_p50_ms"):>12s} {"":>8s}',
        f'{"node latency p99 (ms) vs relay":46s} {get("live", "latency_p99_ms"):>12s} '
        f'{get("live", "relay_latency_p99_ms"):>12s} {"":>8s}',
        f'{"node CPU (% of a core) vs relay":46s} {get("live", "node_cpu_percent"):>12s} '
        f'{get("live", "relay_cpu_percent"):>12s} {"":>8s}',
        f'{"node RSS start -> end (MB)":46s} {get("memory", "rss_start_mb"):>12s} '
        f'{get("memory", "rss_end_mb"):>12s} {"":>8s}',
        *[f'{f"replay peak PSS / own RSS (MB), {key}":46s} '
          f'{_fmt(case.get("peak_pss_mb")):>12s} '
          f'{_fmt(case.get("peak_rss_replay_process_mb")):>12s} {"":>8s}'
          for key, case in results.get('memory', {}).get('replay', {}).items()
          if isinstance(case, dict)],
        '',
        f'executors: node {results.get("live", {}).get("node_executor", "-")}; relay '
        + ', '.join(f'{name} {v.get("max_zero_loss_rate_hz")} Hz (idle CPU '
                    f'{_fmt(v.get("idle_cpu_percent"))} %, stops on Ctrl-C: '
                    f'{v.get("stopped_on_sigint")})'
                    for name, v in results.get('live', {}).get('relay_executors', {}).items()),
        f'latency and CPU at {get("live", "latency_rate_hz")} Hz; at '
        f'{get("live", "common_rate_hz")} Hz (highest both sustain): node p50/p99 '
        f'{get("live", "latency_p50_ms_at_common")}/{get("live", "latency_p99_ms_at_common")}'
        f' ms, relay {get("live", "relay_latency_p50_ms_at_common")}/'
        f'{get("live", "relay_latency_p99_ms_at_common")} ms',
    ]
    on_arrival = results.get('live', {}).get('on_arrival')
    if on_arrival:
        lines.append(f'node processing on arrival (input.batch_period_s 0): zero loss up to '
                     f'{on_arrival.get("max_zero_loss_rate_hz")} Hz; at '
                     f'{on_arrival.get("latency_rate_hz")} Hz p50/p99 '
                     f'{_fmt(on_arrival.get("latency_p50_ms"))}/'
                     f'{_fmt(on_arrival.get("latency_p99_ms"))} ms, CPU '
                     f'{_fmt(on_arrival.get("node_cpu_percent"))} %')
    lines.append('')
    for row in results.get('targets', []):
        mark = {True: 'met', False: 'NOT met', None: 'n/a'}[row['met']]
        value = '-' if row['value'] is None else f'{row["value"]:.3g}'
        lines.append(f'target {row["target"]:48s} {value:>10s} {row["limit"]:>10s}  {mark}')
    return '\n'.join(lines)


def main(argv: list[str] | None = None) -> int:
    """Run the chosen sections, write the results and print the table."""
    parser = argparse.ArgumentParser(prog='python -m bench', description=__doc__)
    parser.add_argument('--only', nargs='+', choices=SECTIONS, default=list(SECTIONS))
    parser.add_argument('--quick', action='store_true', help='short live ramp and memory feed')
    parser.add_argument('-o', '--output', type=Path, default=ROOT / 'bench' / 'results.json')
    args = parser.parse_args(argv)
    domain = random.SystemRandom().randint(100, 200)
    started = time.monotonic()
    results: dict[str, Any] = {'machine': machine(), 'ros_domain_id': domain,
                               'started': time.strftime('%Y-%m-%dT%H:%M:%S%z')}
    log(f'machine: {results["machine"]["cpu_model"]}, {results["machine"]["cores"]} cores; '
        f'ROS_DOMAIN_ID {domain}')
    if 'core' in args.only:
        try:
            results.update(core.run())
        except Exception as err:  # noqa: BLE001 - keep the other sections
            log(f'core failed: {err}')
            results['stepper'] = {'error': str(err)}
    if 'offline' in args.only:
        try:
            results['offline'] = offline.run()
        except Exception as err:  # noqa: BLE001
            log(f'offline failed: {err}')
            results['offline'] = {'error': str(err)}
    if 'archive' in args.only:
        try:
            results['archive'] = archive.run()
        except Exception as err:  # noqa: BLE001
            log(f'archive failed: {err}')
            results['archive'] = {'error': str(err)}
    if 'live' in args.only:
        rates = (200, 1000, 2000, 4000) if args.quick else live.RATES_HZ
        results['live'] = live.run(domain, rates=rates, step_s=1.0 if args.quick else live.STEP_S)
    if 'memory' in args.only:
        found = results.get('live', {})
        rate = min(max(found.get('max_zero_loss_rate_hz') or 0.0, 1000.0), 4000.0)
        results['memory'] = memory.run(
            domain, rate_hz=rate,
            block_samples_per_s=results.get('estimator', {}).get('block_samples_per_s'),
            feed_s=20.0 if args.quick else memory.FEED_S, replay=not args.quick)
    results['targets'] = _targets(results)
    results['total_s'] = time.monotonic() - started
    args.output.write_text(json.dumps(rounded(results), indent=2) + '\n')
    print()
    print(_table(results))
    log(f'wrote {args.output} in {results["total_s"]:.0f} s')
    return 0


if __name__ == '__main__':
    sys.exit(main())
