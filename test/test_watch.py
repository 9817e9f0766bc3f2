"""
``python -m npts_ros watch`` against a running estimator node (processes as a user runs them).

A 14 s floor record at 200 Hz with one shock at 12 s goes through the node
(test_node's NodeProcess and Publisher); ``watch`` runs as a subprocess while it does and is
stopped with Ctrl-C (SIGINT) after the whole record: its last view must show the offline
core's figures on the same samples, the PSD peaks of the core's rolling PSD, and the event
the core's predictions give; Ctrl-C must end it with status 0 and no traceback.
"""

from __future__ import annotations

import re
import signal
import subprocess
import sys

import numpy as np
import pytest

pytest.importorskip('rclpy')

from test_node import (  # noqa: E402
    CONFIG, RELIABLE_INPUT, NodeProcess, Probe, Publisher, _domain, _env, _floor_record,
    _offline, _wait)

from npts_ros.config import load_parameters  # noqa: E402
from npts_ros.estimator import Estimator, EstimatorConfig  # noqa: E402
from npts_ros.estimator.events import PredictionEvents  # noqa: E402
from npts_ros.node import messages  # noqa: E402

FS = 200.0
N = int(14 * FS)


def _record() -> dict:
    record = _floor_record(N, FS, seed=11)
    t = np.arange(N) / FS
    inside = (t >= 12.0) & (t < 12.1)
    record['accel'][inside, 2] += 8.0 * np.sin(np.pi * (t[inside] - 12.0) / 0.1)
    return record


@pytest.fixture(scope='module')
def watched(tmp_path_factory):
    tmp = tmp_path_factory.mktemp('watch')
    domain = _domain()
    record = _record()
    node = NodeProcess(tmp, domain, *RELIABLE_INPUT)
    publisher = Publisher(tmp, domain, record, rate=1000.0)
    probe = Probe(domain)
    log = (tmp / 'watch.log').open('w+')
    watch = subprocess.Popen([sys.executable, '-m', 'npts_ros', 'watch'], env=_env(domain),
                             stdout=log, stderr=subprocess.STDOUT, text=True)
    try:
        _wait(probe.connected, 'the estimator on the graph', log=node)
        _wait(lambda: 'neonate' in (tmp / 'watch.log').read_text(), 'a first view', log=node)
        publisher.go()
        last = int(record['stamp_ns'][-1])
        _wait(lambda: any(messages.psd_from_message(m).stamp_ns == last for m in probe.psd),
              'the PSD of the whole record', log=node)
        _wait(lambda: probe.last_status(': events', lambda v: v['total'] != '0'),
              'an event on /diagnostics', log=node)
        _wait(lambda: probe.last_status(': input', lambda v: v['received'] == str(N)),
              'diagnostics of the whole record', log=node)
        views = lambda: (tmp / 'watch.log').read_text().count('npts_ros watch:')  # noqa: E731
        seen = views()
        _wait(lambda: views() >= seen + 2, 'two more views', log=node)
        once = subprocess.run([sys.executable, '-m', 'npts_ros', 'watch', '--once'],
                              env=_env(domain), capture_output=True, text=True, timeout=60)
        watch.send_signal(signal.SIGINT)
        code = watch.wait(timeout=30)
        assert publisher.finished()
        yield {'record': record, 'code': code, 'output': (tmp / 'watch.log').read_text(),
               'once': once}
    finally:
        if watch.poll() is None:
            watch.kill()
        publisher.kill()
        node.kill()
        probe.close()
        log.close()


def _last_view(output: str) -> str:
    return 'npts_ros watch:' + output.split('npts_ros watch:')[-1]


@pytest.mark.ros
def test_ctrl_c_ends_watch_cleanly(watched):
    assert watched['code'] == 0, watched['output'][-2000:]
    assert 'Traceback' not in watched['output']


@pytest.mark.ros
def test_watch_shows_the_cores_figures_psd_peaks_and_events(watched):
    record = watched['record']
    offline = _offline(record)
    metrics, guidance = offline.metrics(), offline.guidance()
    view = _last_view(watched['output'])
    for channel in ('neonate', 'npts', 'floor'):
        line = next(ln for ln in view.splitlines() if ln.startswith(f'{channel} '))
        a_w = float(re.search(r'a_w (\S+) m/s\^2', line).group(1))
        assert a_w == float(f'{metrics[channel].a_w:.4g}'), line
        mtvv = float(re.search(r'MTVV (\S+) m/s\^2', line).group(1))
        assert mtvv == float(f'{metrics[channel].mtvv:.4g}'), line
        assert f'zone {guidance[channel].rms_zone}' in line
    assert 'exposure index, not a health verdict' in view
    psd_line = next(ln for ln in view.splitlines() if ln.startswith('PSD '))
    snapshot_f, psd = offline.psd()
    for row, name in enumerate(('floor_z_acc', 'npts_z_acc', 'neonate_z_acc')):
        band = snapshot_f >= 0.5
        peak = snapshot_f[band][np.argmax(psd[row][band])]
        assert f'{name} {peak:.4g} Hz' in psd_line, psd_line
    assert f'received {N}, used {N}, bad 0, missed 0' in view
    # the events line: the latest event the core's own predictions give
    predictions = Estimator(load_parameters(CONFIG), EstimatorConfig()).process(
        record['stamp_ns'], record['accel'], record['gyro'])
    events = PredictionEvents()
    events.push(predictions, offline.period_s)
    events.close()
    floor = [e for e in events.events if e.kind == 'shock' and e.channel == 'floor']
    assert len(floor) == 1 and abs(floor[0].time_s - 12.0) < 0.05
    events_line = next(ln for ln in view.splitlines() if ln.startswith('events '))
    assert events_line.startswith(f'events   {events.total} events; latest: ')


@pytest.mark.ros
def test_watch_once_prints_one_view_and_exits(watched):
    once = watched['once']
    assert once.returncode == 0, once.stdout + once.stderr
    assert once.stdout.count('npts_ros watch:') == 1
    assert 'neonate  a_w' in once.stdout


@pytest.mark.ros
def test_watch_without_a_node_says_so_in_one_line():
    run = subprocess.run([sys.executable, '-m', 'npts_ros', 'watch', '--once', '--timeout',
                          '2'], env=_env(_domain()), capture_output=True, text=True,
                         timeout=60)
    assert run.returncode == 1
    assert run.stderr.strip().splitlines() == [
        "npts_ros watch: error: no /diagnostics from node 'estimator' in 2 s (is it "
        'running, on this ROS_DOMAIN_ID?)']


@pytest.mark.ros
def test_watch_says_no_node_then_marks_a_node_that_died_as_stale(tmp_path):
    """Without a node the view says so (it stayed blank); after the node is killed the last
    values are shown as STALE with their age (they read "input OK" under a fresh clock)."""
    domain = _domain()
    log_path = tmp_path / 'watch.log'
    log = log_path.open('w+')
    watch = subprocess.Popen([sys.executable, '-m', 'npts_ros', 'watch', '--period', '0.3',
                              '--timeout', '1', '--stale', '2'], env=_env(domain),
                             stdout=log, stderr=subprocess.STDOUT, text=True)
    node = publisher = None
    try:
        _wait(lambda: 'no node: no /diagnostics from node' in log_path.read_text(),
              'the "no node" view')
        record = _floor_record(400, FS, seed=3)
        node = NodeProcess(tmp_path, domain, *RELIABLE_INPUT)
        publisher = Publisher(tmp_path, domain, record, rate=400.0)
        _wait(lambda: 'last /diagnostics' in log_path.read_text(), 'a view of the node',
              log=node)
        publisher.go()
        _wait(lambda: 'received 400' in _last_view(log_path.read_text()),
              'the record received', log=node)
        live = _last_view(log_path.read_text())
        assert f'pid {node.proc.pid}' in live and 'STALE' not in live
        node.proc.kill()                          # dies without a word
        node.proc.wait()
        _wait(lambda: 'STALE: no /diagnostics' in log_path.read_text(), 'the stale view')
        watch.send_signal(signal.SIGINT)
        assert watch.wait(timeout=30) == 0
        view = _last_view(log_path.read_text())
        assert "STALE: no /diagnostics from node 'estimator'" in view
        assert 'input    STALE' in view and 'input    OK' not in view
        assert 'received 400' in view                          # the last values, marked
        assert 'Traceback' not in log_path.read_text()
    finally:
        if watch.poll() is None:
            watch.kill()
        for process in (publisher, node):
            if process is not None:
                process.kill()
        log.close()


@pytest.mark.ros
def test_two_nodes_of_one_name_are_named_and_the_live_one_shown(tmp_path):
    """Two estimators named 'estimator', one fed, one idle: the view names both and shows
    the fed one (it showed whichever spoke last, the idle one, silently)."""
    domain = _domain()
    (tmp_path / 'a').mkdir()
    (tmp_path / 'b').mkdir()
    fed = NodeProcess(tmp_path / 'a', domain, *RELIABLE_INPUT)
    idle = NodeProcess(tmp_path / 'b', domain, *RELIABLE_INPUT, '-r', 'floor/imu:=/nobody')
    publisher = Publisher(tmp_path, domain, _floor_record(400, FS, seed=4), rate=400.0)
    probe = Probe(domain)
    try:
        _wait(probe.connected, 'the estimator on the graph', log=fed)
        publisher.go()
        _wait(lambda: probe.last_status(': input', lambda v: v['received'] == '400'),
              'the fed node received the record', log=fed)
        run = subprocess.run([sys.executable, '-m', 'npts_ros', 'watch', '--count', '4',
                              '--period', '0.5'], env=_env(domain), capture_output=True,
                             text=True, timeout=120)
        assert run.returncode == 0, run.stdout + run.stderr
        view = _last_view(run.stdout)
        assert "warning: 2 nodes are named 'estimator'" in view, view
        assert f'showing the live one ({_host()} pid {fed.proc.pid}, received 400)' in view
        assert f'pid {idle.proc.pid}: received 0, idle' in view
        assert 'received 400' in view.split('input    ')[1]
    finally:
        publisher.kill()
        fed.kill()
        idle.kill()
        probe.close()


def _host() -> str:
    import socket
    return socket.gethostname()
def _values(status) -> dict[str, str]:
    return {kv.key: kv.value for kv in status.values}


def test_watch_view_rounds_labels_extrapolation_and_keeps_the_neonate_together():
    """A node status (diagnostics.vibration_status of a steady 8 Hz tone, the figures from
    the core) rendered: one rounding rule (4 digits, zone limits too), the VDV the level
    comes from shown, VDV(1 h) labelled as extrapolated from the 20 s recorded, the
    neonate's exposure line under the neonate's own line."""
    from npts_ros.config import DiagnosticThresholds
    from npts_ros.node import diagnostics
    from npts_ros.tools.watch import render_view
    from npts_ros.vibration import health_guidance, wbv_metrics
    from npts_ros.vibration.guidance import exposure_for

    fs = 200.0
    t = np.arange(int(30 * fs)) / fs
    metrics = wbv_metrics(2.0 * np.sin(2 * np.pi * 8.0 * t), fs, skip_s=10.0)   # 20 s
    statuses = {}
    for channel, stated in (('neonate', 3600.0), ('npts', 0.0)):
        guidance = health_guidance(metrics, exposure_for(stated, metrics.duration_s))
        status = diagnostics.vibration_status(
            f'estimator: {channel} vibration', channel, metrics=metrics, guidance=guidance,
            running_rms=1.0, psd_peak_hz=8.0, thresholds=DiagnosticThresholds())
        statuses[status.name] = (int.from_bytes(status.level, 'little'), status.message,
                                 _values(status))
    view = render_view(statuses, None, node='estimator', stamp='now')
    lines = view.splitlines()
    neonate = next(i for i, ln in enumerate(lines) if ln.startswith('neonate '))
    assert lines[neonate + 1].lstrip().startswith('exposure judged 1 h')
    assert not re.search(r'\d\.\d{5,}', view), view          # nothing beyond 4 digits
    lo, hi = 3.0 * (600 / 3600) ** 0.5, 6.0 * (600 / 3600) ** 0.5     # Eq. (B.1) at 1 h
    assert f'caution zone a_w {lo:.4g}-{hi:.4g} m/s^2' in lines[neonate + 1]
    vdv_1h = metrics.vdv * (3600.0 / metrics.duration_s) ** 0.25
    assert f'VDV(1 h extrapolated from 20 s) {vdv_1h:.4g} m/s^1.75' in lines[neonate]
    npts = next(ln for ln in lines if ln.startswith('npts '))
    assert 'extrapolated' not in npts and f'VDV {metrics.vdv:.4g} m/s^1.75 (zone' in npts
    # the level shown comes from the a_w and VDV zones the line shows
    grade = max(2 if vdv_1h > 17.0 else 1 if vdv_1h >= 8.5 else 0,
                2 if metrics.a_w > hi else 1 if metrics.a_w >= lo else 0)
    level = ('OK', 'WARN', 'ERROR')[grade]
    assert f'  {level}  model prediction' in lines[neonate]
