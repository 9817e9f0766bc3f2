"""
The joint fit across bags (npts_ros.fleet.jointfit): bags simulated with one parameter set
give those parameters back from a wrong start, a bag simulated with another is flagged; one
fit per metadata group recovers each group's own set; weights; the Welch noise level.
"""

from __future__ import annotations

import contextlib
import io
import json

import numpy as np
import pytest
import scipy.signal

from fleet_archive import synth
from npts_ros.cli import main
from npts_ros.config import load_parameters
from npts_ros.fit import measured_spectra
from npts_ros.fleet.jointfit import FLAG_FACTOR, SpectraJob, bag_spectra, joint_fit, welch_noise_db
from npts_ros.physics.params import PAPER_PARAMETERS, STIFFNESS_DAMPING

#: The other mount: a stiffer, more damped mattress and softer front stretcher spring.
OTHER = PAPER_PARAMETERS.replace(k=16000.0, c=120.0, K1=300000.0)
#: The start: every stiffness and damping 20-30 % off the paper's.
START = PAPER_PARAMETERS.replace(K1=550000.0, K2=180000.0, k=10000.0, C1=2200.0, C2=1300.0,
                                 c=80.0)
#: name -> (road class, speed km/h, seed, parameters)
BAGS = {'A/p1': ('B', 60.0, 11, PAPER_PARAMETERS), 'A/p2': ('C', 50.0, 12, PAPER_PARAMETERS),
        'A/p3': ('B', 80.0, 13, PAPER_PARAMETERS), 'B/o1': ('C', 60.0, 14, OTHER),
        'B/o2': ('B', 70.0, 15, OTHER)}
DURATION_S, RATE_HZ, NPERSEG = 30.0, 200.0, 500
TARGETS = ('npts', 'neonate', 'pitch')


def params_file(path, params):
    from npts_ros.config import dump_parameters
    dump_parameters(params, path)
    return path


@pytest.fixture(scope='module')
def fit_archive(tmp_path_factory):
    root = tmp_path_factory.mktemp('fit')
    files = {'paper': params_file(root / 'paper.yaml', PAPER_PARAMETERS),
             'other': params_file(root / 'other.yaml', OTHER)}
    for name, (road, speed, seed, params) in BAGS.items():
        synth(root / 'archive' / name, road, speed, RATE_HZ, seed, True, duration=DURATION_S,
              params=files['paper' if params is PAPER_PARAMETERS else 'other'])
    start = params_file(root / 'start.yaml', START)
    (root / 'metadata.csv').write_text(
        'bag,vehicle\n' + ''.join(f'{n},{n[0]}\n' for n in BAGS))
    return root, start


@pytest.fixture(scope='module')
def spectra(fit_archive):
    root, _ = fit_archive
    return {name: bag_spectra(SpectraJob(name, str(root / 'archive' / name), TARGETS, None,
                                         (0.0, 0.0, 0.0), 'auto', NPERSEG)) for name in BAGS}


def batch(*args):
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed), contextlib.redirect_stderr(io.StringIO()):
        status = main(['batch', *map(str, args), '--quiet', '--no-plots', '--workers', '2'])
    assert status == 0, printed.getvalue()
    return printed.getvalue()


def relative_errors(fitted, truth):
    return {n: getattr(fitted, n) / getattr(truth, n) - 1.0 for n in STIFFNESS_DAMPING}


@pytest.mark.slow
def test_joint_fit_recovers_the_shared_parameters_and_flags_the_other_bag(fit_archive,
                                                                          tmp_path):
    root, start = fit_archive
    archive = root / 'archive'
    out = tmp_path / 'out'
    printed = batch(archive / 'A', archive / 'B' / 'o1', '-o', out, '--params', start,
                    '--fit', '--fit-nperseg', NPERSEG)
    fitted = load_parameters(out / 'fit' / 'all.yaml')
    errors = relative_errors(fitted, PAPER_PARAMETERS)
    assert max(map(abs, errors.values())) < 0.05, errors
    assert max(abs(v) for v in relative_errors(START, PAPER_PARAMETERS).values()) > 0.2
    report = json.loads((out / 'fit' / 'fit.json').read_text())['fits'][0]
    assert report['flagged'] == ['o1/o1']
    bags = {b['name']: b for b in report['bags']}
    assert not bags['o1/o1']['used']
    assert bags['o1/o1']['rms_db'] > FLAG_FACTOR * bags['o1/o1']['noise_db']
    for name in ('A/p1', 'A/p2', 'A/p3'):
        assert bags[name]['used'] and not bags[name]['flagged']
        assert bags[name]['rms_db'] < bags['o1/o1']['rms_db'] / 3
        for target in TARGETS:                  # the fit improved every target of every bag
            assert bags[name]['rms_db_fitted'][target] < bags[name]['rms_db_start'][target]
    assert 'flagged: o1/o1' in printed
    page = (out / 'fleet.html').read_text()
    assert '<tr class="above"><td>o1/o1</td>' in page
    assert 'data-key="fit.all bags.bags.o1/o1.flagged" data-value="True"' in page


@pytest.mark.slow
def test_one_fit_per_group_recovers_each_groups_parameters(fit_archive, tmp_path):
    root, start = fit_archive
    out = tmp_path / 'out'
    batch(root / 'archive', '-o', out, '--params', start, '--metadata', root / 'metadata.csv',
          '--fit-by', 'vehicle', '--fit-nperseg', NPERSEG)
    for group, truth in (('A', PAPER_PARAMETERS), ('B', OTHER)):
        fitted = load_parameters(out / 'fit' / f'vehicle={group}.yaml')
        errors = relative_errors(fitted, truth)
        assert max(map(abs, errors.values())) < 0.05, (group, errors)
    report = json.loads((out / 'fit' / 'fit.json').read_text())
    assert [f['group'] for f in report['fits']] == ['vehicle=A', 'vehicle=B']
    assert all(not f['flagged'] for f in report['fits'])


def test_weights_decide_what_an_unflagged_joint_fit_follows(spectra):
    names = ['A/p1', 'A/p2', 'B/o1']
    chosen = {n: spectra[n] for n in names}
    equal = joint_fit(chosen, start=START, free=STIFFNESS_DAMPING, targets=TARGETS,
                      flag=False)
    weighted = joint_fit(chosen, start=START, free=STIFFNESS_DAMPING, targets=TARGETS,
                         flag=False, weights={'A/p1': 1.0, 'A/p2': 1.0, 'B/o1': 1e-6})
    towards = joint_fit(chosen, start=START, free=STIFFNESS_DAMPING, targets=TARGETS,
                        flag=False, weights={'A/p1': 1e-6, 'A/p2': 1e-6, 'B/o1': 1.0})
    assert not equal.flagged and all(b.used for b in equal.bags)

    def worst(fit, truth):
        return max(map(abs, relative_errors(fit.fitted, truth).values()))
    assert worst(weighted, PAPER_PARAMETERS) < 0.05
    assert worst(towards, OTHER) < 0.08
    assert worst(equal, PAPER_PARAMETERS) > 2 * worst(weighted, PAPER_PARAMETERS)


def test_welch_noise_level_matches_the_scatter_of_scipy_welch():
    rng = np.random.default_rng(3)
    fs, n, nperseg = 200.0, 4000, 500
    logs = []
    for _ in range(300):
        _, psd = scipy.signal.welch(rng.standard_normal(n), fs=fs, nperseg=nperseg)
        logs.append(10 * np.log10(psd[5:200]))
    scatter = float(np.mean(np.std(np.array(logs), axis=0)))
    u = rng.standard_normal((n, 3))
    spectra = measured_spectra(u, {'npts': rng.standard_normal(n)}, fs, nperseg=nperseg)
    assert welch_noise_db(spectra) == pytest.approx(scatter, rel=0.05)


@pytest.mark.slow
def test_a_fit_without_measured_imus_is_one_line_and_keeps_the_table(tmp_path):
    import os
    import subprocess
    import sys
    synth(tmp_path / 'archive' / 'floor_only', 'B', 50.0, 200.0, 1, False)
    out = tmp_path / 'out'
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    done = subprocess.run([sys.executable, '-m', 'npts_ros', 'batch', str(tmp_path / 'archive'),
                           '-o', str(out), '--workers', '1', '--quiet', '--no-plots', '--fit'],
                          capture_output=True, text=True, env=env, timeout=300)
    assert done.returncode == 2, done.stderr
    assert done.stderr.count('\n') == 1 and 'Traceback' not in done.stderr
    assert "--fit: no bag has the measured IMUs" in done.stderr
    assert "no topic 'npts/imu'" in done.stderr
    from npts_ros.fleet.table import read_table
    (row,) = read_table(out / 'transports.parquet')
    assert row['name'] == 'floor_only' and row['status'] == 'ok'
    assert (out / 'fleet.html').is_file() and not (out / 'fit').exists()
