"""The command-line tools as a user runs them: exit codes, one-line errors, JSON contract."""

import json
import subprocess
import sys

import numpy as np


def _run(*args):
    return subprocess.run([sys.executable, '-m', 'npts_ros', *args], capture_output=True,
                          text=True, timeout=120)


def test_modes_json_contract():
    result = _run('modes', '--json')
    assert result.returncode == 0, result.stderr
    data = json.loads(result.stdout)
    for key in ('natural_frequencies_hz', 'damped_natural_frequencies_hz',
                'undamped_natural_frequencies_hz', 'damping_ratios'):
        assert len(data[key]) == 3 and data[key] == sorted(data[key])
    np.testing.assert_allclose(data['natural_frequencies_hz'], [7.93, 9.26, 12.41], rtol=0.01)
    np.testing.assert_allclose(data['damped_natural_frequencies_hz'], [7.82, 9.05, 12.20],
                               rtol=0.01)


def test_modes_table_shows_the_paper_alongside():
    result = _run('modes')
    assert result.returncode == 0
    assert 'paper nat.' in result.stdout and '7.93' in result.stdout and '7.89' in result.stdout


def test_modes_with_a_params_file(tmp_path):
    path = tmp_path / 'soft.yaml'
    path.write_text('estimator:\n  ros__parameters:\n    model:\n      k: 4000.0\n')
    data = json.loads(_run('modes', '--params', str(path), '--json').stdout)
    # a softer mattress lowers the mattress mode (about 9.25 Hz -> below 7 Hz)
    assert min(data['natural_frequencies_hz']) < 7.0


def test_bad_params_file_gives_one_line_and_exit_2(tmp_path):
    path = tmp_path / 'bad.yaml'
    path.write_text('estimator:\n  ros__parameters:\n    model:\n      M: -3\n')
    result = _run('modes', '--params', str(path))
    assert result.returncode == 2
    assert 'Traceback' not in result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and 'bad.yaml' in lines[0] and 'M' in lines[0] and '-3' in lines[0]


def test_unknown_tool():
    result = _run('frobnicate')
    assert result.returncode == 2 and 'unknown tool' in result.stderr


def test_modes_json_keeps_damping_paired_with_its_mode():
    data = json.loads(_run('modes', '--json').stdout)
    per_mode = data['modes']
    assert [m['natural_frequency_hz'] for m in per_mode] == data['natural_frequencies_hz']
    assert sorted(m['damping_ratio'] for m in per_mode) == data['damping_ratios']
    assert per_mode[1]['dominant_coordinate'] == 'neonate on mattress (q3)'


def test_modes_of_the_3d_kinds():
    pitch = json.loads(_run('modes', '--json').stdout)
    assert json.loads(_run('modes', '--kind', 'pitch', '--json').stdout) == pitch
    data = json.loads(_run('modes', '--kind', '3d', '--json').stdout)
    assert data['kind'] == '3d' and len(data['natural_frequencies_hz']) == 4
    # MODEL3D: the roll mode at 4.36 Hz below the pitch model's three
    np.testing.assert_allclose(data['natural_frequencies_hz'],
                               [4.360] + pitch['natural_frequencies_hz'], atol=6e-4)
    assert data['modes'][0]['dominant_coordinate'] == 'NPTS roll'
    table = _run('modes', '--kind', '7dof')
    assert table.returncode == 0 and 'ASSUMED' in table.stdout and '15.85' in table.stdout
