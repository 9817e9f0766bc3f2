"""replay in kalman mode: params file and --estimation, predicted.csv, metrics.json."""

import json

import numpy as np
import yaml

from npts_ros import cli
from npts_ros.config import Settings
from npts_ros.estimation import KalmanConfig, kalman_batch
from npts_ros.estimator import Estimator, Predictions
from npts_ros.physics.model import mass_matrix, state_space
from npts_ros.physics.params import PAPER_PARAMETERS as P
from npts_ros.report.csv import CSV_COLUMNS
from npts_ros.sim.synth import synthesize_recording
from npts_ros.tools.synth import write_bag

FS = 100.0


def _bag(tmp_path):
    true = P.replace(K1=P.K1 * 0.75, K2=P.K2 * 1.25, C1=P.C1 * 1.3, C2=P.C2 * 0.8)
    rec = synthesize_recording(duration_s=40.0, fs=FS, seed=11, with_measured=True,
                               params=true, start_time_s=100.0)
    bag = tmp_path / 'road'
    write_bag(bag, rec, compress=False)
    return rec, bag


def _read(path):
    with path.open() as stream:
        header = stream.readline().strip().split(',')
        data = np.loadtxt(stream, delimiter=',', ndmin=2, comments='#')
    return header, data


def test_replay_params_kalman_filters_the_neonate_and_keeps_the_open_loop(tmp_path):
    rec, bag = _bag(tmp_path)
    params = tmp_path / 'params.yaml'
    params.write_text(yaml.safe_dump({'estimator': {'ros__parameters': {
        'estimation': {'mode': 'kalman'}}}}))
    assert cli.main(['replay', str(bag), '-o', str(tmp_path / 'k'), '--params', str(params),
                     '--no-plots', '--quiet']) == 0
    header, data = _read(tmp_path / 'k' / 'predicted.csv')
    assert header[:len(CSV_COLUMNS)] == list(CSV_COLUMNS)   # the contract keeps its place
    assert 'neonate_z_acc_open_loop' in header[7:]   # added columns are found by name
    stamps = np.round(data[:, 0] * 1e9).astype(np.int64)
    truth = rec.truth[np.searchsorted(rec.floor.header_stamp_ns, stamps), 2]
    settle = int(10 * FS)

    def rms(col):
        return np.sqrt(np.mean((data[settle:, header.index(col)] - truth[settle:]) ** 2))
    assert rms('neonate_z_acc') < rms('neonate_z_acc_open_loop') / 3.0
    metrics = json.loads((tmp_path / 'k' / 'metrics.json').read_text())
    assert metrics['estimation']['mode'] == 'kalman'
    assert metrics['estimation']['corrected_samples'] > 0.99 * len(data)
    assert metrics['settings']['estimation.mode'] == 'kalman'

    # the live filter's core, fed the same rows, gives the same numbers
    est = Estimator(P, Settings.from_values().estimator)
    f = rec.floor
    pred = Predictions.concatenate([est.process(f.header_stamp_ns, f.linear_acceleration,
                                                f.angular_velocity), est.flush()])
    n = rec.npts
    core = kalman_batch(state_space(P), KalmanConfig(), floor_stamp_ns=pred.stamp_ns,
                        floor=pred.floor, open_loop=pred.outputs, period_s=est.period_s,
                        npts_stamp_ns=n.header_stamp_ns,
                        npts_specific_force=n.linear_acceleration,
                        npts_angular_velocity=n.angular_velocity, mass=mass_matrix(P))
    np.testing.assert_array_equal(core.stamp_ns, stamps)
    np.testing.assert_allclose(data[:, header.index('neonate_z_acc')], core.outputs[:, 2],
                               rtol=1e-9, atol=1e-9)

    # --estimation open_loop overrides the file: the usual columns
    assert cli.main(['replay', str(bag), '-o', str(tmp_path / 'o'), '--params', str(params),
                     '--estimation', 'open_loop', '--no-plots', '--quiet']) == 0
    header_o, data_o = _read(tmp_path / 'o' / 'predicted.csv')
    assert 'neonate_z_acc_open_loop' not in header_o
    np.testing.assert_allclose(data_o[:, header_o.index('neonate_z_acc')],
                               data[:, header.index('neonate_z_acc_open_loop')], atol=1e-9)


def test_replay_honours_any_measured_topic_name_as_the_node_does(tmp_path, monkeypatch):
    # a bag whose measured IMUs are on other topics than npts/imu and neonate/imu: the
    # settings name them, and replay filters and validates with them (issue 21)
    from npts_ros.tools import synth
    topics = dict(synth.TOPICS)
    topics['npts'] = ('/stretcher/imu', topics['npts'][1])
    topics['neonate'] = ('/manikin/chest_imu', topics['neonate'][1])
    monkeypatch.setattr(synth, 'TOPICS', topics)
    rec, bag = _bag(tmp_path)
    params = tmp_path / 'params.yaml'
    params.write_text(yaml.safe_dump({'estimator': {'ros__parameters': {
        'estimation': {'mode': 'kalman', 'npts_topic': 'stretcher/imu'},
        'validation': {'neonate_topic': '/manikin/chest_imu'}}}}))
    assert cli.main(['replay', str(bag), '-o', str(tmp_path / 'k'), '--params', str(params),
                     '--no-plots', '--quiet']) == 0
    metrics = json.loads((tmp_path / 'k' / 'metrics.json').read_text())
    assert metrics['estimation']['corrected_samples'] > 0.99 * metrics['samples']
    assert not any('no NPTS IMU' in e for e in metrics['estimation']['events'])
    assert metrics['validation']['topics'] == {'npts': '/stretcher/imu',
                                               'neonate': '/manikin/chest_imu'}
    assert metrics['estimation']['npts_clock']['estimate'] is not None
