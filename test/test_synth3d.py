"""synth on the 3-D road: measured IMUs of a model kind, the CLI options, determinism."""

import subprocess
import sys

import numpy as np
import pytest
from scipy import signal

from npts_ros.bag.reader import BagReader
from npts_ros.imu.gravity import STANDARD_GRAVITY_MPS2 as G
from npts_ros.physics.kinds import build_system
from npts_ros.physics.params import PAPER_PARAMETERS
from npts_ros.sim.road3d import Corner, RoadEvent
from npts_ros.sim.synth3d import synthesize_recording_3d

FS = 400
ROAD = dict(duration_s=8, fs=FS, road_class='C', speed_kmh=40, seed=5, with_measured=True,
            noise=False, corners=[Corner(start_s=1, duration_s=6, radius_m=30)],
            road_events=[RoadEvent(time_s=4, height_m=-0.04, length_m=0.6, track='left')])
SIX = ('floor_x_acc', 'floor_y_acc', 'floor_z_acc', 'floor_roll_rate', 'floor_pitch_rate',
       'floor_yaw_rate')


@pytest.mark.parametrize('kind', ['pitch', 'roll', '3d', '7dof'])
def test_measured_imus_are_lsim_of_the_kind_driven_by_the_floor_imu(kind):
    # an asymmetric stretcher and a neonate off the centreline couple roll and heave
    params = PAPER_PARAMETERS.replace(y_patient=0.05, foot_left_share=0.55)
    rec = synthesize_recording_3d(kind=kind, params=params, **ROAD)
    # The truth: what the noise-free floor IMU reads, minus its rest reading, into lsim.
    floor = np.column_stack([rec.floor.linear_acceleration - [0.0, 0.0, G],
                             rec.floor.angular_velocity])
    system = build_system(params, kind)
    u = floor[:, [SIX.index(name) for name in system.input_names]]
    t = np.arange(len(u)) / FS
    x0 = -np.linalg.solve(system.A, system.B @ u[0])      # the stepper's steady start
    _, y, x = signal.lsim((system.A, system.B, system.C, system.D), u, t, X0=x0)
    npts = rec.npts.linear_acceleration - [0.0, 0.0, G]
    neonate = rec.neonate.linear_acceleration - [0.0, 0.0, G]
    checked = 0
    for name, reading in (('npts', npts), ('neonate', neonate)):
        for axis, column in (('x', 0), ('y', 1), ('z', 2)):
            if f'{name}_{axis}_acc' not in system.output_names:
                continue
            truth = y[:, system.output_index(f'{name}_{axis}_acc')]
            error = np.abs(reading[:, column] - truth).max()
            assert error < 1e-9 * max(np.abs(truth).max(), 1.0), (name, axis, error)
            checked += 1
    assert checked == {'pitch': 2, 'roll': 4, '3d': 6, '7dof': 6}[kind]
    # The gyro: the kind's absolute-rate states, the floor's where the kind holds them.
    for axis, rotation in enumerate(('roll', 'pitch', 'yaw')):
        name = f'npts_{rotation}_rate'
        expected = x[:, system.state_names.index(name)] if name in system.state_names \
            else floor[:, 3 + axis]
        np.testing.assert_allclose(rec.npts.angular_velocity[:, axis], expected,
                                   rtol=0, atol=1e-9)
        np.testing.assert_array_equal(rec.neonate.angular_velocity[:, axis],
                                      rec.npts.angular_velocity[:, axis])
    assert np.std(rec.floor.angular_velocity[:, 0]) > 1e-3       # the road rolls the car


def test_in_the_turn_the_neonate_leans_on_the_npts_wheels():
    rec = synthesize_recording_3d(**{**ROAD, 'road_class': None, 'road_events': (),
                                     'surge_rms_mps2': 0.0})
    i = rec.output_names.index('neonate_y_acc')
    turn = (rec.motion.t_s > 3.5) & (rec.motion.t_s < 4.5)       # the steady part
    floor_y = rec.floor.linear_acceleration[turn, 1]
    # The NPTS rolls on its wheels by (M r + m h) f_y / (K1 b_foot^2 + K2 b_head^2), and the
    # tilted IMU adds g times that (statics by hand, docs/model3d.md's 1.024 fact).
    p = PAPER_PARAMETERS
    lean = 1.0 + G * (p.M * p.r + p.m * p.h) / (p.K1 * p.b_foot**2 + p.K2 * p.b_head**2)
    assert 1.01 < lean < 1.05
    assert np.mean(floor_y) > 2.5                                 # v^2 / R = 4.1 m/s^2
    assert np.mean(rec.truth[turn, i]) == pytest.approx(lean * np.mean(floor_y), rel=1e-3)


def test_deterministic_and_noise_is_seeded():
    a = synthesize_recording_3d(duration_s=3, fs=200, seed=3, with_measured=True)
    b = synthesize_recording_3d(duration_s=3, fs=200, seed=3, with_measured=True)
    np.testing.assert_array_equal(a.neonate.linear_acceleration, b.neonate.linear_acceleration)
    np.testing.assert_array_equal(a.floor.angular_velocity, b.floor.angular_velocity)


def _synth(tmp_path, *extra):
    return subprocess.run([sys.executable, '-m', 'npts_ros', 'synth', '-o',
                           str(tmp_path / 'bag'), '--duration', '6', '--rate', '200', *extra],
                          capture_output=True, text=True, timeout=120)


def test_synth_cli_writes_a_six_channel_3d_bag(tmp_path):
    result = _synth(tmp_path, '--with-measured', '--kind', 'roll', '--speed-kmh', '30',
                    '--corner', '0.5', '5', '-20',
                    '--bump', '0.03', '0.5', '50m', 'right', '--pothole', '0.02', '0.6', '4')
    assert result.returncode == 0, result.stderr
    assert '3-D road (kind roll)' in result.stdout
    with BagReader(tmp_path / 'bag') as bag:
        counts = {t.name: t.message_count for t in bag.summary.topics}
        floor = bag.read_imu('floor/imu')
    assert counts == {'/floor/imu': 1200, '/npts/imu': 1200, '/neonate/imu': 1200}
    assert len(floor) == 1200
    # a right turn: the floor pushes the car to the right (-y), the yaw rate is negative
    assert np.mean(floor.linear_acceleration[400:800, 1]) < -1.0
    assert np.mean(floor.angular_velocity[400:800, 2]) < -0.1
    assert np.std(floor.angular_velocity[:, 0]) > 1e-3


@pytest.mark.parametrize('extra, message', [
    (('--road', '2d', '--kind', '3d'), '--kind needs the 3-D road'),
    (('--bump', '0.1', '0.5'), '--bump takes'),
    (('--pothole', '0.1', '0.5', '2', 'middle'), 'TRACK must be one of'),
    (('--bump', '0.1', '0.5', '9'), 'within the record'),
    (('--bump', '0.1', '0.5', '900m'), 'within the record'),
    (('--bump', '0.1', '0.5', 'soon'), 'must be numbers'),
    (('--track-width', '9'), '--track-width must be'),
    (('--corner', '1', '2', '30'), '--corner 1 2 30: Corner.duration_s'),
    (('--corner', '1', '4', '30', '--speed-kmh', '70'), "beyond the tyres' grip"),
    (('--road', '3d', '--duration', '3600', '--rate', '1100'), "3-D road's limit"),
])
def test_synth_refuses_bad_3d_options_in_one_line(tmp_path, extra, message):
    result = _synth(tmp_path, *extra)
    assert result.returncode != 0
    assert message in result.stderr and 'Traceback' not in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1
    assert not (tmp_path / 'bag').exists()
