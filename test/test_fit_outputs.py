"""fit refuses what would exhaust memory or clobber files, in one line (exit 2, no traceback).

Independent truth: the record length of the bag written here (3000 samples), an address-space
limit on the child process (a 1e9-point window alone would need 8 GB), tracemalloc's count of
what was allocated, and the bytes of files the run must not touch.
"""

import resource
import tracemalloc

import numpy as np
import pytest
import test_fit
from test_fit import run_cli

from npts_ros.config import load_parameters
from npts_ros.errors import ParameterError
from npts_ros.fit import fit_parameters, measured_spectra
from npts_ros.fit.predictor import KERNEL_MEMORY_LIMIT_BYTES

ADDRESS_SPACE_LIMIT = 3 * 2 ** 30
small_bag = test_fit.small_bag      # the fixture: bags 'road', 'no_neonate', 'gap'


def limit_address_space():
    resource.setrlimit(resource.RLIMIT_AS, (ADDRESS_SPACE_LIMIT, ADDRESS_SPACE_LIMIT))


def assert_one_line_refusal(result, *needles):
    assert result.returncode == 2, (result.returncode, result.stderr)
    assert result.stderr.count('\n') == 1 and 'Traceback' not in result.stderr, result.stderr
    for needle in needles:
        assert needle in result.stderr, (needle, result.stderr)


@pytest.mark.slow
def test_nperseg_longer_than_the_record_is_refused_before_allocating(small_bag, tmp_path):
    # The no_neonate bag holds 3000 samples per topic (15 s at 200 Hz).
    out = tmp_path / 'x.yaml'
    result = run_cli(small_bag / 'no_neonate', '-o', out, '--targets', 'npts,pitch',
                     '--nperseg', '1000000000', cwd=tmp_path, preexec_fn=limit_address_space)
    assert_one_line_refusal(result, 'nperseg 1000000000', 'record, 3000 samples',
                            'nperseg <= 3000')
    assert not out.exists()


def test_welch_kernels_beyond_the_memory_limit_are_refused_before_allocating():
    # 6000-point segments, 4x finer grid, every bin to Nyquist: about 2999 * 24000 * 40 bytes
    # (2.7 GiB) of kernels, over the 1 GiB limit.
    rng = np.random.default_rng(0)
    u = rng.standard_normal((9 * 4 * 6000 // 2, 3))
    spectra = measured_spectra(u, {'npts': u[:, 0] + 0.1 * rng.standard_normal(len(u))},
                               500.0, nperseg=6000)
    assert spectra.fine_nperseg == 24000
    tracemalloc.start()
    try:
        with pytest.raises(ParameterError, match=r'GiB limit: use nperseg <= \d+'):
            fit_parameters(spectra, band_hz=(0.5, 249.0), targets=['npts'], free=['K1'])
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak < KERNEL_MEMORY_LIMIT_BYTES / 4


def test_existing_outputs_and_links_are_refused_without_overwrite(small_bag, tmp_path):
    mine = tmp_path / 'mine.yaml'
    mine.write_text('estimator: {}\n')
    result = run_cli(small_bag / 'road', '-o', mine, cwd=tmp_path)
    assert_one_line_refusal(result, str(mine), 'already exists', '--overwrite')
    assert mine.read_text() == 'estimator: {}\n'
    # A report left by an earlier run counts too; so does a link, even a dangling one.
    (tmp_path / 'old.report.json').write_text('{}')
    result = run_cli(small_bag / 'road', '-o', tmp_path / 'old.yaml', cwd=tmp_path)
    assert_one_line_refusal(result, 'old.report.json', 'already exists')
    (tmp_path / 'link.yaml').symlink_to(tmp_path / 'nowhere.yaml')
    result = run_cli(small_bag / 'road', '-o', tmp_path / 'link.yaml', cwd=tmp_path)
    assert_one_line_refusal(result, 'link.yaml', 'already exists')
    assert not (tmp_path / 'nowhere.yaml').exists()


@pytest.mark.slow
def test_overwrite_replaces_links_not_the_files_they_point_to(small_bag, tmp_path):
    elsewhere = tmp_path / 'elsewhere'
    elsewhere.mkdir()
    victims = {name: elsewhere / name for name in ('params.yaml', 'report.json')}
    for victim in victims.values():
        victim.write_text('keep me\n')
    out = tmp_path / 'run' / 'fitted.yaml'
    out.parent.mkdir()
    out.symlink_to(victims['params.yaml'])
    (out.parent / 'fitted.report.json').symlink_to(victims['report.json'])
    (out.parent / 'fitted.psd_npts.png').write_bytes(b'old plot')
    result = run_cli(small_bag / 'road', '-o', out, '--overwrite', cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    for victim in victims.values():
        assert victim.read_text() == 'keep me\n'
    for path in (out, out.parent / 'fitted.report.json'):
        assert path.is_file() and not path.is_symlink()
    assert load_parameters(out).K1 > 0
    assert (out.parent / 'fitted.psd_npts.png').read_bytes()[:4] == b'\x89PNG'
    assert sorted(p.name for p in out.parent.iterdir()) == [
        'fitted.psd_neonate.png', 'fitted.psd_npts.png', 'fitted.psd_pitch.png',
        'fitted.report.json', 'fitted.yaml']
