"""Tests of the offline ``replay`` tool: round trips, output folder contract, bad and foreign bags.

Truth from outside the replay: the Estimator run directly on the same samples (one call, not
chunked), scipy's ``lsim`` of the model for the measured IMUs, ``scipy.signal.welch`` and
iso2631's batch ``wbv_metrics`` on the written CSV, the ``mcap`` library reading the output
bag, and the counts and quirks other people's bags are documented with (their README, in
``test/external.py`` finds them; those tests skip without them).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import scipy.signal
from external import EXTERNAL
from replay_bags import (
    FS,
    IMU,
    T0_NS,
    csv_stamps_ns,
    estimator_on,
    road,
    usb_burst_times,
    write_road_bag,
)

from npts_ros import cli
from npts_ros.bag import BagReader
from npts_ros.bag.writer import RELIABLE_QOS, BagWriter
from npts_ros.config import load_settings
from npts_ros.imu import mounting_rotation
from npts_ros.offline import replay_offline
from npts_ros.physics.model import state_space
from npts_ros.physics.params import PAPER_PARAMETERS
from npts_ros.report import CSV_COLUMNS, read_predicted_csv
from npts_ros.tools.replay import parse_mounting
from npts_ros.vibration import EXPOSURE_INDEX_NOTE, wbv_metrics

#: Bags recorded by other people's software (not shipped): a folder with their README.


# --- helpers ------------------------------------------------------------------------------

def run_cli(capsys, *argv):
    code = cli.main(['replay', *map(str, argv)])
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def assert_one_line_error(err: str, *fragments: str) -> None:
    assert 'Traceback' not in err
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1, err
    assert lines[0].startswith('npts_ros replay: error: ')
    for fragment in fragments:
        assert fragment in lines[0], lines[0]


@pytest.fixture(scope='module')
def road_data():
    return road(int(12 * FS))


@pytest.fixture(scope='module')
def road_bag(tmp_path_factory, road_data):
    return write_road_bag(tmp_path_factory.mktemp('in') / 'road', road_data)


@pytest.fixture(scope='module')
def replayed(tmp_path_factory, road_bag):
    out = tmp_path_factory.mktemp('out') / 'report'
    result = replay_offline(road_bag, out, chunk_size=1000)
    assert result.error is None
    return out, result


# --- round trip ---------------------------------------------------------------------------

def test_csv_equals_the_estimator_on_the_same_samples(replayed, road_bag):
    out, _ = replayed
    stamps, floor, outputs = estimator_on(road_bag)
    csv_ = read_predicted_csv(out / 'predicted.csv')
    assert tuple(csv_) == CSV_COLUMNS
    np.testing.assert_array_equal(csv_stamps_ns(out / 'predicted.csv'), stamps)
    expected = {'floor_z_acc': floor[:, 0], 'floor_x_acc': floor[:, 2],
                'floor_pitch_rate': floor[:, 1], 'npts_z_acc': outputs[:, 0],
                'npts_pitch_acc': outputs[:, 1], 'neonate_z_acc': outputs[:, 2]}
    for name, values in expected.items():
        np.testing.assert_allclose(csv_[name], values, rtol=1e-9, atol=1e-12, err_msg=name)


def test_metrics_contract_units_and_values(replayed, road_data):
    out, result = replayed
    metrics = json.loads((out / 'metrics.json').read_text())
    assert metrics == result.metrics.to_json()
    for key in ('sample_rate_hz', 'samples', 'skipped_samples', 'duration_s', 'parameters',
                'floor', 'npts', 'neonate', 'health', 'events', 'mounting', 'warnings',
                'units', 'exposure_indices', 'comparison'):
        assert key in metrics, key
    n = len(road_data['stamps'])
    assert metrics['samples'] == n and metrics['skipped_samples'] == 0
    assert metrics['sample_rate_hz'] == pytest.approx(FS, rel=1e-6)
    assert metrics['duration_s'] == pytest.approx((n - 1) / FS, rel=1e-6)
    assert metrics['parameters'] == PAPER_PARAMETERS.as_dict()
    assert metrics['exposure_indices']['note'] == EXPOSURE_INDEX_NOTE
    assert metrics['complete'] is True
    assert metrics['units']['parameters']['K1'] == 'N/m' and metrics['units']['vdv'] == 'm/s^1.75'
    csv_ = read_predicted_csv(out / 'predicted.csv')
    fs_model = metrics['health']['rate_hz']
    for channel, column in (('floor', 'floor_z_acc'), ('npts', 'npts_z_acc'),
                            ('neonate', 'neonate_z_acc')):
        entry = metrics[channel]
        for key in ('a_w', 'mtvv', 'vdv', 'crest_factor', 'rms', 'psd_peak_hz'):
            assert isinstance(entry[key], float), (channel, key)
        batch = wbv_metrics(csv_[column], fs_model, weighting='k')
        assert entry['a_w'] == pytest.approx(batch.a_w, rel=1e-7)
        assert entry['vdv'] == pytest.approx(batch.vdv, rel=1e-7)
        assert entry['mtvv'] == pytest.approx(batch.mtvv, rel=1e-7)
        assert entry['rms'] == pytest.approx(np.sqrt(np.mean(csv_[column] ** 2)), rel=1e-7)
        f, p = scipy.signal.welch(csv_[column], fs=metrics['sample_rate_hz'], nperseg=1000)
        assert entry['psd_peak_hz'] == pytest.approx(f[f > 0.5][np.argmax(p[f > 0.5])])
    # The floor peaks at its 2 Hz heave; the neonate at the mattress mode near 8-9 Hz.
    assert metrics['floor']['psd_peak_hz'] == pytest.approx(2.0, abs=0.4)
    assert 7.5 <= metrics['neonate']['psd_peak_hz'] <= 9.5


def test_output_bag_is_readable_by_bagreader_and_the_mcap_library(replayed, road_bag):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    out, _ = replayed
    csv_ = read_predicted_csv(out / 'predicted.csv')
    n = len(csv_['time_s'])
    with BagReader(out / 'bag') as bag, BagReader(road_bag) as source:
        counts = {t.name: t.message_count for t in bag.summary.topics}
        assert counts == {'/floor/imu': n, '/npts/imu': n, '/neonate/imu': n,
                          '/npts/accel': n, '/neonate/accel': n}
        copy, original = bag.read_imu('/floor/imu'), source.read_imu('/floor/imu')
        np.testing.assert_array_equal(copy.linear_acceleration, original.linear_acceleration)
        np.testing.assert_array_equal(copy.header_stamp_ns, original.header_stamp_ns)
        np.testing.assert_array_equal(copy.receive_time_ns, original.receive_time_ns)
    (mcap_file,) = (out / 'bag').glob('*.mcap')
    stamps, z, pitch, bag_times = [], [], [], []
    with mcap_file.open('rb') as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        for _, _, message, decoded in reader.iter_decoded_messages(topics=['/npts/accel']):
            stamps.append(decoded.header.stamp.sec * 10**9 + decoded.header.stamp.nanosec)
            z.append(decoded.accel.linear.z)
            pitch.append(decoded.accel.angular.y)
            bag_times.append(message.log_time)
    np.testing.assert_array_equal(stamps, csv_stamps_ns(out / 'predicted.csv'))
    np.testing.assert_array_equal(bag_times, original.receive_time_ns)   # each input's bag time
    np.testing.assert_allclose(z, csv_['npts_z_acc'], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(pitch, csv_['npts_pitch_acc'], rtol=1e-9, atol=1e-12)


def test_measured_topics_agree_with_the_predictions_and_are_plotted(replayed):
    out, result = replayed
    comparison = result.metrics.to_json()['comparison']
    # measured = scipy lsim of the model + 0.1 mm/s^2 noise: the curves must coincide
    assert comparison['npts_z_acc']['psd_rmse_db'] < 0.1
    assert comparison['neonate_z_acc']['psd_rmse_db'] < 0.1
    assert comparison['npts_z_acc']['time_rmse'] < 1e-3
    assert comparison['neonate_z_acc']['time_rmse'] < 1e-3
    # (2 pi f)^2 S_rate weights the leakage of the 1.5 Hz pitch tone by each bin's own
    # frequency: up to 5 dB off one bin away, 0.8 dB r.m.s. over the band
    assert comparison['npts_pitch_acc']['psd_rmse_db'] < 1.0
    measured = result.metrics.to_json()['measured']
    assert measured['neonate']['a_w'] == pytest.approx(result.metrics.neonate.iso.a_w, rel=0.02)
    for name in ('psd_npts_vertical.png', 'psd_npts_pitch.png', 'psd_neonate_vertical.png'):
        assert (out / name).read_bytes()[:4] == b'\x89PNG'


def test_chunking_does_not_change_the_predictions(tmp_path, replayed, road_bag):
    out, _ = replayed
    result = replay_offline(road_bag, tmp_path / 'r', chunk_size=777, plots=False)
    a = read_predicted_csv(out / 'predicted.csv')
    b = read_predicted_csv(tmp_path / 'r' / 'predicted.csv')
    for name in CSV_COLUMNS[1:]:
        np.testing.assert_allclose(b[name], a[name], rtol=1e-9, atol=1e-12, err_msg=name)
    assert result.metrics.to_json()['neonate']['a_w'] == pytest.approx(
        json.loads((out / 'metrics.json').read_text())['neonate']['a_w'], rel=1e-9)


def test_cli_prints_the_summary_and_the_paths(tmp_path, capsys, road_bag):
    code, out, err = run_cli(capsys, road_bag, '-o', tmp_path / 'o', '--no-plots')
    assert code == 0, err
    assert 'neonate' in out and 'PSD peak Hz' in out
    for name in ('predicted.csv', 'metrics.json', 'bag'):
        assert str(tmp_path / 'o' / name) in out
    assert not list((tmp_path / 'o').glob('*.png'))
    code, _, err = run_cli(capsys, road_bag, '-o', tmp_path / 'o')
    assert code == 2
    assert_one_line_error(err, 'already holds a replay', '--overwrite')
    code, _, err = run_cli(capsys, road_bag, '-o', tmp_path / 'o', '--overwrite', '--no-plots')
    assert code == 0, err


def test_sqlite3_and_mcap_ros2_bags_give_the_same_predictions(tmp_path, road_data):
    from mcap_ros2.writer import Writer as McapRos2Writer

    data = {**road_data}
    short = slice(0, 2400)
    data = {k: (v[short] if isinstance(v, np.ndarray) else v) for k, v in data.items()}
    sqlite = write_road_bag(tmp_path / 'sqlite', data, measured=False, storage='sqlite3')
    other = tmp_path / 'other.mcap'
    with BagReader(sqlite) as reader:
        imu = reader.read_imu()
        raws = [reader.deserialize(m) for m in reader.iter_raw(['/floor/imu'])]
    with other.open('wb') as stream:
        writer = McapRos2Writer(stream)
        from rosbags.typesys import Stores, get_typestore
        msgdef, _ = get_typestore(Stores.ROS2_JAZZY).generate_msgdef(IMU, ros_version=2)
        schema = writer.register_msgdef(IMU, msgdef)
        for msg, time_ns in zip(raws, imu.receive_time_ns.tolist()):
            writer.write_message('/floor/imu', schema, {
                'header': {'stamp': {'sec': msg.header.stamp.sec,
                                     'nanosec': msg.header.stamp.nanosec},
                           'frame_id': msg.header.frame_id},
                'linear_acceleration': {'x': msg.linear_acceleration.x,
                                        'y': msg.linear_acceleration.y,
                                        'z': msg.linear_acceleration.z},
                'angular_velocity': {'x': msg.angular_velocity.x, 'y': msg.angular_velocity.y,
                                     'z': msg.angular_velocity.z},
            }, log_time=time_ns)
        writer.finish()
    a = replay_offline(sqlite, tmp_path / 'a', plots=False)
    b = replay_offline(other, tmp_path / 'b', plots=False)
    assert a.metrics.input.storage == 'sqlite3' and b.metrics.input.storage == 'mcap'
    ca, cb = read_predicted_csv(tmp_path / 'a' / 'predicted.csv'), read_predicted_csv(
        tmp_path / 'b' / 'predicted.csv')
    assert len(ca['time_s']) == 2400
    for name in CSV_COLUMNS:
        np.testing.assert_array_equal(ca[name], cb[name])
    # 2400 samples < 4 x 1000: the documented Welch fallback, said in metrics.json
    psd = a.metrics.to_json()['psd']
    assert psd['nperseg'] == 600 and 'samples // 4' in psd['note']


def test_zero_header_stamps_fall_back_to_bag_times(tmp_path, road_data):
    data = {k: (v[:2000] if isinstance(v, np.ndarray) else v) for k, v in road_data.items()}
    bag = write_road_bag(tmp_path / 'zero', data, measured=False,
                         header_stamps=np.zeros(2000, np.int64))
    result = replay_offline(bag, tmp_path / 'o', plots=False)
    assert result.metrics.to_json()['time_source']['used'] == 'receive'
    assert any('all zero' in w for w in result.metrics.warnings)
    np.testing.assert_array_equal(csv_stamps_ns(tmp_path / 'o' / 'predicted.csv'),
                                  data['stamps'])
    with BagReader(tmp_path / 'o' / 'bag') as out:     # written stamps: the times used
        np.testing.assert_array_equal(out.read_imu('/floor/imu').header_stamp_ns,
                                      data['stamps'])
    code = cli.main(['replay', str(bag), '-o', str(tmp_path / 'h'), '--time-source', 'header'])
    assert code == 2


def test_usb_burst_stamps_are_replayed_on_one_time_source(tmp_path):
    """A 1 kHz IMU read in packets of 10, stamped on receipt (issue 25, item 1): the input
    stage decides its time source on the first rows whatever the chunk size, as the bag
    summary does, so every prediction is in the output bag with the CSV's stamp, logged at
    its input sample's bag time (an IndexError before: the estimator chose the header stamps
    on a whole 10000-row chunk, the output bag the receive times on the first 64 rows)."""
    fs, n = 1000.0, 12_000
    data = road(n, fs=fs)
    header, bag_ns = usb_burst_times(n, fs)
    data['stamps'] = bag_ns
    bag = write_road_bag(tmp_path / 'usb', data, header_stamps=header)
    out = tmp_path / 'o'
    result = replay_offline(bag, out, plots=False)           # chunks of 10000 rows
    assert result.error is None
    used = result.metrics.to_json()['time_source']['used']
    with BagReader(bag) as source:
        floor = source.read_imu('/floor/imu')
    times = floor.time_ns(used)
    stamps = csv_stamps_ns(out / 'predicted.csv')
    assert len(stamps) == n
    np.testing.assert_array_equal(stamps, times)
    with BagReader(out / 'bag') as written:
        for topic in ('/npts/accel', '/neonate/accel'):
            raws = list(written.iter_raw([topic]))
            assert len(raws) == n, topic
            np.testing.assert_array_equal([m.bag_time_ns for m in raws], floor.receive_time_ns)
            decoded = [written.deserialize(m) for m in raws[::97]]
            np.testing.assert_array_equal(
                [d.header.stamp.sec * 10**9 + d.header.stamp.nanosec for d in decoded],
                stamps[::97])


def test_output_bag_refuses_a_prediction_with_no_input_sample_in_one_line():
    from npts_ros.errors import OutputError
    from npts_ros.offline.outbag import _BagTimes

    times = _BagTimes()
    times.feed(np.array([10, 20, 20, 30]), np.array([11, 21, 22, 31]))
    np.testing.assert_array_equal(times.match(np.array([20, 30])), [21, 31])
    times.feed(np.array([40, 50]), np.array([41, 51]))
    with pytest.raises(OutputError, match='no input sample at that time'):
        times.match(np.array([45]))


def test_mounting_given_and_found_from_gravity(tmp_path, road_data):
    data = {k: (v[:4000] if isinstance(v, np.ndarray) else v) for k, v in road_data.items()}
    rotation = mounting_rotation(math.pi / 2, 0.0, 0.0)    # sensor +y is the vehicle's up
    level = write_road_bag(tmp_path / 'level', data, measured=False)
    tilted = write_road_bag(tmp_path / 'tilted', data, measured=False, rotation=rotation)
    plain = replay_offline(level, tmp_path / 'plain', plots=False)
    given = replay_offline(tilted, tmp_path / 'given', mounting=parse_mounting('90deg,0,0'),
                           plots=False)
    assert math.degrees(given.metrics.mounting.roll_rad) == pytest.approx(90.0, abs=1e-9)
    found = replay_offline(tilted, tmp_path / 'found', mounting='auto', plots=False)
    wrong = replay_offline(tilted, tmp_path / 'wrong', plots=False)
    a = read_predicted_csv(tmp_path / 'plain' / 'predicted.csv')
    b = read_predicted_csv(tmp_path / 'given' / 'predicted.csv')
    np.testing.assert_allclose(b['neonate_z_acc'], a['neonate_z_acc'], rtol=1e-6, atol=1e-9)
    assert math.degrees(found.metrics.mounting.roll_rad) == pytest.approx(90.0, abs=0.5)
    assert found.metrics.neonate.iso.a_w == pytest.approx(plain.metrics.neonate.iso.a_w,
                                                       rel=0.01)
    assert not any('from the vehicle up axis' in w for w in found.metrics.warnings)
    assert any('from the vehicle up axis' in w for w in wrong.metrics.warnings)
    assert wrong.metrics.mounting.gravity_from_up_deg == pytest.approx(90.0, abs=0.5)


def test_parse_mounting():
    assert parse_mounting('auto') == 'auto'
    assert parse_mounting('0.1, -0.2, 3') == (0.1, -0.2, 3.0)
    assert parse_mounting('90deg,0,-45deg') == pytest.approx((math.pi / 2, 0.0, -math.pi / 4))
    assert parse_mounting('90deg') == pytest.approx((math.pi / 2, 0.0, 0.0))     # roll alone
    with pytest.raises(ValueError, match='--mounting'):
        parse_mounting('1,2')
    with pytest.raises(ValueError, match='not a number'):
        parse_mounting('1,x,2')


# --- bad bags -----------------------------------------------------------------------------

def string_bag(path: Path, topic: str = 'chatter', count: int = 3) -> Path:
    with BagWriter(path) as bag:
        bag.add_topic(topic, 'std_msgs/msg/String', qos=RELIABLE_QOS)
        store = bag.typestore
        for i in range(count):
            bag.write_message(topic, T0_NS + i, store.types['std_msgs/msg/String'](f'{i}'))
    return path


def test_unknown_path(tmp_path, capsys):
    code, _, err = run_cli(capsys, tmp_path / 'nope', '-o', tmp_path / 'o')
    assert code == 2
    assert_one_line_error(err, 'nope', 'does not exist')
    assert not (tmp_path / 'o').exists()


def test_not_a_bag(tmp_path, capsys):
    (tmp_path / 'x.txt').write_text('hello')
    code, _, err = run_cli(capsys, tmp_path / 'x.txt', '-o', tmp_path / 'o')
    assert code == 2
    assert_one_line_error(err, 'x.txt')


def test_no_imu_topic_lists_the_topics(tmp_path, capsys):
    bag = string_bag(tmp_path / 'strings')
    code, _, err = run_cli(capsys, bag, '-o', tmp_path / 'o')
    assert code == 2
    assert_one_line_error(err, 'no sensor_msgs/msg/Imu topic', '/chatter:std_msgs/msg/String')
    assert not (tmp_path / 'o').exists()


def test_wrong_message_type(tmp_path, capsys):
    bag = string_bag(tmp_path / 'strings')
    code, _, err = run_cli(capsys, bag, '-o', tmp_path / 'o', '--imu-topic', 'chatter')
    assert code == 2
    assert_one_line_error(err, 'std_msgs/msg/String', 'expected sensor_msgs/msg/Imu')
    floor_string = string_bag(tmp_path / 'floor_string', topic='floor/imu')
    code, _, err = run_cli(capsys, floor_string, '-o', tmp_path / 'o')
    assert code == 2
    assert_one_line_error(err, '/floor/imu', 'std_msgs/msg/String')


def test_empty_bag(tmp_path, capsys):
    with BagWriter(tmp_path / 'empty') as bag:
        bag.add_topic('floor/imu', IMU)
    code, _, err = run_cli(capsys, tmp_path / 'empty', '-o', tmp_path / 'o')
    assert code == 2
    assert_one_line_error(err, 'empty')


def test_bad_options_are_one_line(tmp_path, capsys, road_bag):
    code, _, err = run_cli(capsys, road_bag, '-o', tmp_path / 'o', '--mounting', 'up')
    assert code == 2
    assert_one_line_error(err, '--mounting')
    code, _, err = run_cli(capsys, road_bag)
    assert code == 2
    assert_one_line_error(err, '-o OUT')


@pytest.fixture(scope='module')
def long_bag(tmp_path_factory):
    """About 3 MB, several MCAP chunks: 8000 floor samples at 400 Hz, no measured topics."""
    data = road(8000, seed=5)
    return write_road_bag(tmp_path_factory.mktemp('long') / 'long', data, measured=False), data


def test_truncated_bag_reports_what_was_read(tmp_path, capsys, long_bag):
    source, data = long_bag
    bag = tmp_path / 'cut'
    bag.mkdir()
    (mcap,) = source.glob('*.mcap')
    raw = mcap.read_bytes()
    (bag / 'cut.mcap').write_bytes(raw[:int(len(raw) * 0.6)])
    code, out, err = run_cli(capsys, bag / 'cut.mcap', '-o', tmp_path / 'o', '--no-plots')
    assert code == 2
    assert_one_line_error(err, 'damaged', 'wrote the report')
    metrics = json.loads((tmp_path / 'o' / 'metrics.json').read_text())
    assert metrics['complete'] is False
    assert any('damaged' in w for w in metrics['warnings'])
    samples = metrics['samples']
    assert 0 < samples < len(data['stamps'])
    assert len(read_predicted_csv(tmp_path / 'o' / 'predicted.csv')['time_s']) == samples
    with BagReader(tmp_path / 'o' / 'bag') as written:
        assert written.topic('/npts/accel').message_count == samples
    # what was computed equals the estimator on the intact prefix
    stamps, _, outputs = estimator_on(source)
    csv_ = read_predicted_csv(tmp_path / 'o' / 'predicted.csv')
    np.testing.assert_allclose(csv_['neonate_z_acc'], outputs[:samples, 2], rtol=1e-9,
                               atol=1e-12)
    assert str(tmp_path / 'o' / 'predicted.csv') in out


def test_corrupted_bag_is_one_line(tmp_path, capsys, long_bag):
    source, _ = long_bag
    (mcap,) = source.glob('*.mcap')
    raw = bytearray(mcap.read_bytes())
    middle = len(raw) // 2
    raw[middle:middle + 4096] = np.random.default_rng(0).integers(0, 256, 4096,
                                                                  dtype=np.uint8).tobytes()
    bad = tmp_path / 'bad.mcap'
    bad.write_bytes(bytes(raw))
    code, _, err = run_cli(capsys, bad, '-o', tmp_path / 'o', '--no-plots')
    # rosbags reads past the broken chunk without an error: the replay notices the messages
    # missing against the index and the garbage values no IMU can measure
    assert code == 2
    assert_one_line_error(err, 'bad.mcap', 'damaged', '8000 messages', 'wrote the report')
    metrics = json.loads((tmp_path / 'o' / 'metrics.json').read_text())
    assert metrics['complete'] is False and 0 < metrics['samples'] < 8000
    assert metrics['implausible_samples'] >= 1
    assert any('implausible' in w and 'refused' in w for w in metrics['warnings'])
    assert metrics['neonate']['a_w'] < 10.0                 # garbage did not reach the metrics


# --- bags recorded by other people's software ---------------------------------------------

needs_external = pytest.mark.skipif(not EXTERNAL.exists(), reason=f'{EXTERNAL} not present')


@needs_external
def test_abitobot_simulation_time_header_stamps(tmp_path):
    result = replay_offline(EXTERNAL / 'abitobot' / 'rosbag', tmp_path / 'o', plots=False)
    m = result.metrics.to_json()
    assert m['input']['floor_topic'] == '/imu/data' and m['samples'] == 4712   # README
    assert m['sample_rate_hz'] == pytest.approx(50.0, rel=1e-3)
    assert m['time_source']['used'] == 'header'
    assert any('another clock' in w for w in m['warnings'])
    times = read_predicted_csv(tmp_path / 'o' / 'predicted.csv')['time_s']
    assert times[0] == pytest.approx(100.6, abs=0.1)        # simulation time, README
    assert m['psd']['shown'] and m['psd']['nperseg'] == 1000
    assert any('Wk weighting follows' in w for w in m['warnings'])   # 50 Hz: band limited
    assert m['neonate']['a_w'] > m['floor']['a_w'] > 0


@needs_external
def test_cougars_ten_hertz_and_zero_stamps_is_a_clear_statement(tmp_path, capsys):
    code, _, err = run_cli(capsys, EXTERNAL / 'cougars' / 'SO_bag', '-o', tmp_path / 'o')
    assert code == 2
    assert_one_line_error(err, '/coug2/modem_imu', 'header stamps all zero', 'Nyquist',
                          '9 Hz')
    assert not (tmp_path / 'o').exists()


@needs_external
def test_robot_localization_ros1_rotated_imu(tmp_path):
    bag = EXTERNAL / 'robot_localization' / 'test1.bag'
    plain = replay_offline(bag, tmp_path / 'plain', plots=False)
    assert plain.metrics.to_json()['input']['storage'] == 'rosbag1'
    assert plain.metrics.to_json()['samples'] == 11865                  # README
    assert any('from the vehicle up axis' in w for w in plain.metrics.warnings)
    found = replay_offline(bag, tmp_path / 'auto', mounting='auto', plots=False)
    mounting = found.metrics.to_json()['mounting']
    # gravity on +y: roll +90 deg puts the sensor's +y on the vehicle's +z
    assert math.degrees(mounting['roll_rad']) == pytest.approx(90.0, abs=3.0)
    # found from the first 5 s; the whole record's mean gravity stays within a few degrees
    assert mounting['gravity_from_up_deg'] < 3.0
    assert 'roll' in mounting['summary']
    assert not any('from the vehicle up axis' in w for w in found.metrics.warnings)


def test_synth_round_trip_predicted_matches_the_simulated_imus(tmp_path, capsys):
    bag = tmp_path / 'synth'
    assert cli.main(['synth', '-o', str(bag), '--duration', '12', '--rate', '400',
                     '--with-measured', '--seed', '3']) == 0
    capsys.readouterr()
    result = replay_offline(bag, tmp_path / 'o', plots=False)
    m = result.metrics.to_json()
    assert set(m['measured']) == {'npts', 'neonate'} and m['complete']
    # synth drives the same model with the true floor motion; the replay, with what the
    # floor IMU read: in the band where the response lives the PSDs must agree closely
    assert m['comparison']['npts_z_acc']['psd_rmse_db'] < 1.0
    assert m['neonate']['psd_peak_hz'] == pytest.approx(m['measured']['neonate']['psd_peak_hz'],
                                                        abs=0.5)


# --- model.surge_moment ---------------------------------------------------------------------

def _params_file(path: Path, surge_moment: str) -> Path:
    path.write_text('estimator:\n  ros__parameters:\n    model:\n'
                    f'      surge_moment: {surge_moment}\n')
    return path


def test_replay_params_surge_moment_dalembert_is_lsim_of_that_model(tmp_path, capsys,
                                                                     road_bag):
    # replay --params with model.surge_moment: dalembert; truth: scipy's lsim of the
    # d'Alembert state space driven by the inputs the replay used (its CSV floor columns)
    out = tmp_path / 'dalembert'
    code, _, err = run_cli(capsys, road_bag, '-o', out, '--no-plots', '--params',
                           _params_file(tmp_path / 'p.yaml', 'dalembert'))
    assert code == 0, err
    csv_ = read_predicted_csv(out / 'predicted.csv')
    u = np.column_stack([csv_['floor_z_acc'], csv_['floor_pitch_rate'], csv_['floor_x_acc']])
    t = np.arange(len(u)) / FS                 # the bag's uniform 400 Hz stamps
    for moment, tolerance in (('dalembert', 1e-9), ('paper', None)):
        system = state_space(PAPER_PARAMETERS, surge_moment=moment)
        x0 = -np.linalg.solve(system.A, system.B @ u[0])
        _, y, _ = scipy.signal.lsim((system.A, system.B, system.C, system.D), u, t, X0=x0)
        pitch = csv_['npts_pitch_acc']
        if tolerance is not None:
            for j, name in enumerate(('npts_z_acc', 'npts_pitch_acc', 'neonate_z_acc')):
                scale = np.abs(y[:, j]).max()
                np.testing.assert_allclose(csv_[name], y[:, j], rtol=0,
                                           atol=tolerance * scale, err_msg=name)
        else:                        # the paper's moment is another model: far from it
            assert np.abs(pitch - y[:, 1]).max() > 0.05 * np.abs(y[:, 1]).max()
    settings = json.loads((out / 'metrics.json').read_text())['settings']
    assert settings['model.surge_moment'] == 'dalembert'


def test_surge_paths_drop_by_the_lever_ratio_with_dalembert(tmp_path, road_data):
    # Surge alone: every output is linear in the surge lever, so the PSDs differ by
    # ((Iy / r) / (M r + m h))^2 at every frequency (4.63 dB with Table I).
    data = dict(road_data)
    data['u'] = road_data['u'] * np.array([0.0, 0.0, 1.0])
    rng = np.random.default_rng(5)
    data['u'][:, 2] += 0.3 * rng.standard_normal(len(data['u'])) * np.clip(
        road_data['t'] / 2.0, 0.0, 1.0) ** 2          # broadband surge, faded in
    bag = write_road_bag(tmp_path / 'surge', data, measured=False)
    p = PAPER_PARAMETERS
    expected_db = 20 * np.log10((p.Iy / p.r) / (p.M * p.r + p.m * p.h))
    assert expected_db == pytest.approx(4.63, abs=0.01)
    spectra = {}
    for moment in ('paper', 'dalembert'):
        out = tmp_path / moment
        result = replay_offline(bag, out, plots=False, settings=load_settings(
            _params_file(tmp_path / f'{moment}.yaml', moment)))
        assert result.error is None
        csv_ = read_predicted_csv(out / 'predicted.csv')
        f, psd = scipy.signal.welch(np.column_stack([csv_['npts_pitch_acc'],
                                                     csv_['neonate_z_acc']]).T, FS,
                                    nperseg=1024)
        spectra[moment] = psd
    band = (f >= 0.5) & (f <= 40.0)
    ratio_db = 10 * np.log10(spectra['paper'][:, band] / spectra['dalembert'][:, band])
    np.testing.assert_allclose(ratio_db, expected_db, atol=0.01)
