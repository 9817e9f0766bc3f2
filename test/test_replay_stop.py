"""A replay stopped by a signal: every output finished and marked partial, or salvageable.

Each run is a real ``python -m npts_ros replay`` process signalled mid-run, as Ctrl-C
(SIGINT), ``timeout``/systemd/``docker stop`` (SIGTERM) or a closed terminal (SIGHUP) would.
Truth from outside the replay: rosbags' AnyReader and the ``mcap`` library reading the output
bag, and the Estimator run on the whole bag at once (the partial CSV must be its first rows).
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from mcap.reader import make_reader
from replay_bags import csv_stamps_ns, estimator_on, road, write_road_bag
from rosbags.highlevel import AnyReader

from npts_ros.bag import BagDamagedError, BagReader
from npts_ros.report import partial_reason, read_predicted_csv

pytestmark = pytest.mark.slow

SAMPLES = 120_000                 # 2 min at 1 kHz: several seconds of replay


@pytest.fixture(scope='module')
def long_bag(tmp_path_factory):
    """The bag, and the estimator's predictions on all of it at once."""
    bag = write_road_bag(tmp_path_factory.mktemp('stop') / 'big',
                         road(SAMPLES, fs=1000.0, seed=6), measured=False)
    stamps, _, outputs = estimator_on(bag)
    return bag, stamps, outputs


def start_replay(bag: Path, out: Path) -> subprocess.Popen[bytes]:
    return subprocess.Popen(
        [sys.executable, '-m', 'npts_ros', 'replay', str(bag), '-o', str(out), '--no-plots',
         '--chunk-size', '2000'], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
        env={**os.environ, 'PYTHONUNBUFFERED': '1'})


def wait_until_written(proc: subprocess.Popen[bytes], path: Path, size: int) -> None:
    """Wait until ``path`` holds ``size`` bytes, while the replay still runs (or, for a file
    written atomically, its temporary file beside it: ``.predicted.csv.*.tmp``)."""
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and proc.poll() is None:
        for file in [path, *path.parent.glob(f'.{path.name}.*.tmp')]:
            with contextlib.suppress(OSError):
                if file.stat().st_size > size:
                    return
        time.sleep(0.02)
    proc.kill()
    pytest.fail(f'replay ended (status {proc.returncode}) before {path} held {size} bytes')


def custom_data_in_mcap(mcap_path: Path) -> dict[str, str]:
    """custom_data of the rosbag2 metadata record, read with the mcap library."""
    with mcap_path.open('rb') as stream:
        records = [m for m in make_reader(stream).iter_metadata() if m.name == 'rosbag2']
    assert len(records) == 1
    return yaml.safe_load(records[0].metadata['serialized_metadata'])['custom_data']


@pytest.mark.parametrize('signum', [signal.SIGINT, signal.SIGTERM, signal.SIGHUP])
def test_a_stop_signal_finishes_every_output(tmp_path, long_bag, signum):
    bag, stamps, outputs = long_bag
    out = tmp_path / 'o'
    proc = start_replay(bag, out)
    wait_until_written(proc, out / 'predicted.csv', 100_000)
    proc.send_signal(signum)
    stdout, stderr = proc.communicate(timeout=120)
    name = signal.Signals(signum).name

    assert proc.returncode == 128 + signum, stderr.decode()
    assert b'Traceback' not in stderr
    by = '' if signum == signal.SIGINT else f' by {name}'
    assert stderr.decode().strip().splitlines()[-1] == f'npts_ros replay: interrupted{by}'
    assert str(out / 'bag') in stdout.decode()

    metrics = json.loads((out / 'metrics.json').read_text())
    assert metrics['complete'] is False and metrics['interrupted'] is True
    assert metrics['interrupted_by'] == name
    samples = metrics['samples']
    assert 0 < samples < SAMPLES

    csv_path = out / 'predicted.csv'
    csv_ = read_predicted_csv(csv_path)
    assert len(csv_['time_s']) == samples
    assert partial_reason(csv_path).startswith(f'interrupted by {name} after ')
    np.testing.assert_array_equal(csv_stamps_ns(csv_path), stamps[:samples])
    np.testing.assert_allclose(csv_['neonate_z_acc'], outputs[:samples, 2], rtol=1e-9,
                               atol=1e-12)

    with AnyReader([out / 'bag']) as reader:          # rosbags: metadata.yaml and index
        counts = {c.topic: c.msgcount for c in reader.connections}
        assert sum(1 for _ in reader.messages(
            [c for c in reader.connections if c.topic == '/npts/accel'])) == samples
    metadata = yaml.safe_load((out / 'bag' / 'metadata.yaml').read_text())
    custom = metadata['rosbag2_bagfile_information']['custom_data']
    assert counts['/npts/accel'] == counts['/neonate/accel'] == samples
    assert counts['/floor/imu'] >= samples
    assert custom['npts_ros.replay.complete'] == 'false'
    assert custom['npts_ros.replay.incomplete'].startswith(f'interrupted by {name}')

    (mcap_path,) = (out / 'bag').glob('*.mcap')
    with mcap_path.open('rb') as stream:              # the mcap library: summary and footer
        reader = make_reader(stream)
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None
        by_topic = {c.topic: summary.statistics.channel_message_counts[c.id]
                    for c in summary.channels.values()}
        assert sum(1 for _ in reader.iter_messages(topics=['/npts/accel'])) == samples
    assert by_topic == counts
    assert custom_data_in_mcap(mcap_path) == custom


def test_sigkill_leaves_a_bag_the_reader_salvages(tmp_path, long_bag):
    bag, stamps, outputs = long_bag
    out = tmp_path / 'o'
    proc = start_replay(bag, out)
    wait_until_written(proc, out / 'bag' / 'bag.mcap', 3_000_000)
    proc.kill()
    proc.wait(timeout=60)
    assert not (out / 'metrics.json').exists() and not (out / 'bag' / 'metadata.yaml').exists()

    got_stamps, z = [], []
    with BagReader(out / 'bag') as salvaged:          # the single .mcap, read to the damage
        with pytest.raises(BagDamagedError):
            for raw in salvaged.iter_raw(['/npts/accel']):
                message = salvaged.deserialize(raw)
                got_stamps.append(message.header.stamp.sec * 10**9
                                  + message.header.stamp.nanosec)
                z.append(message.accel.linear.z)
    count = len(got_stamps)
    assert 0 < count < SAMPLES
    np.testing.assert_array_equal(got_stamps, stamps[:count])
    np.testing.assert_allclose(z, outputs[:count, 0], rtol=1e-9, atol=1e-12)
