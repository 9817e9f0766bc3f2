"""
``whatif``: variants of the model on recorded floor motion, against independent truth.

* every variant's figures equal those of ``replay --params`` with that variant's params file
  (to 1e-9), from the grid (``--vary``) and from a whole file (``--variant``);
* on a pure floor heave tone the neonate a_w ratio of two mattresses equals the ratio of the
  neonate transmissibilities ``|H|`` of an independent model at the tone (Wk cancels): the
  3-DOF matrices of the paper's Eq. 31 written here and ``scipy.signal.freqresp``;
* the optimiser finds the optimum of a brute-force fine grid of that independent model;
* bad variants are refused in one line naming them; the static deflection is m g / k;
* the run resumes; the local Dask cluster gives the same figures; whatif.html renders in a
  headless chromium with the table's figures and nothing fetched.
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import scipy.signal
from replay_bags import T0_NS, write_road_bag

from npts_ros.cli import main
from npts_ros.config import Settings
from npts_ros.physics.params import PAPER_PARAMETERS
from npts_ros.whatif.table import read_csv

FS = 400.0
TONE_HZ = 13.0
REPO = Path(__file__).resolve().parents[1]
BROWSER = shutil.which('chromium') or shutil.which('chromium-browser')
# model.surge_moment explicitly: the default may change; the test states the one it uses.
BASE_YAML = """estimator:
  ros__parameters:
    model:
      surge_moment: paper
{extra}"""


def _params_file(path: Path, model: dict[str, float]) -> Path:
    extra = ''.join(f'      {k}: {v!r}\n' for k, v in model.items())
    path.write_text(BASE_YAML.format(extra=extra))
    return path


def _tone_bag(path: Path, *, seconds: float = 60.0, amplitude: float = 0.5) -> Path:
    """A pure floor heave tone at TONE_HZ (faded in over 2 s), no pitch, no surge."""
    n = int(seconds * FS)
    t = np.arange(n) / FS
    fade = np.clip(t / 2.0, 0.0, 1.0) ** 2
    u = np.zeros((n, 3))
    u[:, 0] = amplitude * np.sin(2 * np.pi * TONE_HZ * t) * fade
    data = {'stamps': T0_NS + np.round(t * 1e9).astype(np.int64), 'u': u}
    return write_road_bag(path, data, measured=False)


def _road_bag(path: Path, seconds: float = 20.0) -> Path:
    """Broadband heave, pitch rate and surge (the replay tests' road, shorter)."""
    from replay_bags import road
    return write_road_bag(path, road(int(seconds * FS)), measured=False)


def _run(argv: list[str]) -> tuple[int, str]:
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        status = main(argv)
    return status, printed.getvalue()


def _matrices(p) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """M, C, K of the paper's linearised Eq. 31 (MODEL.md), J = M r^2 + m (f^2 + h^2) + Iy."""
    J = p.M * p.r ** 2 + p.m * (p.f ** 2 + p.h ** 2) + p.Iy
    M = np.array([[p.M + p.m, -p.f * p.m, p.m], [-p.f * p.m, J, -p.f * p.m],
                  [p.m, -p.f * p.m, p.m]])
    C = np.array([[p.C1 + p.C2, p.C1 * p.d1 - p.C2 * p.d2, 0],
                  [p.C1 * p.d1 - p.C2 * p.d2, p.C1 * p.d1 ** 2 + p.C2 * p.d2 ** 2, 0],
                  [0, 0, p.c]])
    K = np.array([[p.K1 + p.K2, p.K1 * p.d1 - p.K2 * p.d2, 0],
                  [p.K1 * p.d1 - p.K2 * p.d2, p.K1 * p.d1 ** 2 + p.K2 * p.d2 ** 2, 0],
                  [0, 0, p.k]])
    return M, C, K


def independent_neonate_h(p, f_hz: float) -> complex:
    """
    Neonate vertical acceleration per floor vertical acceleration of the paper's linearised
    Eq. 31 (MODEL.md): ``M w'' + C w' + K w = -M[:, 0] z''`` in floor-relative coordinates,
    neonate ``q1'' + q3'' - f q2'' = z'' + w1'' + w3'' - f w2''``, via scipy.signal.freqresp.
    """
    M, C, K = _matrices(p)
    Mi = np.linalg.inv(M)
    A = np.block([[np.zeros((3, 3)), np.eye(3)], [-Mi @ K, -Mi @ C]])
    B = np.concatenate([np.zeros(3), -Mi @ M[:, 0]])[:, None]
    out = np.array([1.0, -p.f, 1.0])
    Cy = (out @ np.hstack([-Mi @ K, -Mi @ C]))[None, :]
    Dy = np.array([[out @ (-Mi @ M[:, 0]) + 1.0]])
    _, h = scipy.signal.freqresp((A, B, Cy, Dy), w=[2 * np.pi * f_hz])
    return complex(h[0])


def direct_neonate_h(p, f_hz: float) -> complex:
    """The same from the dynamic stiffness: ``(K + j w C - w^2 M) W = -M[:, 0]`` per unit
    ``z''``, neonate ``1 - w^2 (W1 - f W2 + W3)`` (a second formulation, ~50x faster)."""
    M, C, K = _matrices(p)
    w = 2 * np.pi * f_hz
    W = np.linalg.solve(K + 1j * w * C - w ** 2 * M, -M[:, 0])
    return complex(1.0 - w ** 2 * (W[0] - p.f * W[1] + W[2]))


@pytest.fixture(scope='module')
def bags(tmp_path_factory):
    root = tmp_path_factory.mktemp('whatif')
    return {'tone': _tone_bag(root / 'tone.mcap'), 'road': _road_bag(root / 'road.mcap'),
            'root': root}


@pytest.mark.slow
def test_each_variant_equals_replay_with_its_params_file(bags, tmp_path):
    soft = _params_file(tmp_path / 'soft.yaml', {'k': 3000.0, 'c': 25.0, 'm': 1.0})
    # another stretcher position too: the IMU 0.3 m ahead (its own floor motion, lever arm)
    soft.write_text(soft.read_text() + '    mounting:\n      x_m: 0.3\n')
    base = _params_file(tmp_path / 'base.yaml', {})
    out = tmp_path / 'out'
    status, printed = _run(['whatif', str(bags['road']), '-o', str(out), '--params', str(base),
                            '--vary', 'model.k=4000,16000', '--vary', 'model.m=0.7,3.5',
                            '--variant', f'soft={soft}', '--workers', '1', '--quiet'])
    assert status == 0, printed
    rows = {r['variant']: r for r in read_csv(out / 'whatif.csv')}
    assert set(rows) == {'baseline', 'k=4000 m=0.7', 'k=4000 m=3.5', 'k=16000 m=0.7',
                         'k=16000 m=3.5', 'soft'}
    files = {'baseline': base, 'soft': soft}
    for name in ('k=4000 m=0.7', 'k=16000 m=3.5'):
        k, m = (float(part.split('=')[1]) for part in name.split())
        files[name] = _params_file(tmp_path / f'{name.replace(" ", "_")}.yaml',
                                   {'k': k, 'm': m})
    base_aw = float(rows['baseline']['neonate_a_w_m_s2'])
    for name, params in files.items():
        replay_out = tmp_path / f'replay-{name.replace(" ", "_")}'
        status, printed = _run(['replay', str(bags['road']), '-o', str(replay_out),
                                '--params', str(params), '--no-plots'])
        assert status == 0, printed
        metrics = json.loads((replay_out / 'metrics.json').read_text())
        row = rows[name]
        for column, (channel, key) in {
                'neonate_a_w_m_s2': ('neonate', 'a_w'), 'neonate_vdv_m_s1_75': ('neonate', 'vdv'),
                'neonate_mtvv_m_s2': ('neonate', 'mtvv'), 'npts_a_w_m_s2': ('npts', 'a_w'),
                'npts_vdv_m_s1_75': ('npts', 'vdv'), 'npts_mtvv_m_s2': ('npts', 'mtvv'),
                'floor_a_w_m_s2': ('floor', 'a_w'),
                'neonate_psd_peak_hz': ('neonate', 'psd_peak_hz')}.items():
            assert float(row[column]) == pytest.approx(metrics[channel][key], rel=1e-9,
                                                       abs=0), (name, column)
        assert float(row['duration_s']) == pytest.approx(metrics['duration_s'], rel=1e-12)
        assert float(row['neonate_a_w_change_pct']) == pytest.approx(
            100 * (metrics['neonate']['a_w'] / base_aw - 1), rel=1e-9, abs=1e-9)
        p = Settings.from_values({f'model.{k}': v for k, v in metrics['parameters'].items()}
                                 ).params
        assert float(row['static_deflection_mm']) == pytest.approx(
            1000 * p.m * 9.80665 / p.k, rel=1e-12)
        assert float(row['mattress_damping_ratio']) == pytest.approx(
            p.c / (2 * math.sqrt(p.k * p.m)), rel=1e-12)
        # the peak of an independent model's transmissibility, near the one reported
        f_peak = float(row['peak_transmissibility_hz'])
        grid = np.geomspace(0.5, 60, 3000)
        h = np.array([abs(independent_neonate_h(p, f)) for f in grid])
        assert f_peak == pytest.approx(grid[np.argmax(h)], rel=3e-3)
        assert float(row['peak_transmissibility']) == pytest.approx(h.max(), rel=1e-3)
    assert (out / 'whatif.parquet').exists() == _has_pyarrow()


def _has_pyarrow() -> bool:
    try:
        import pyarrow  # noqa: F401
    except ImportError:
        return False
    return True


def test_tone_a_w_ratio_is_the_independent_transmissibility_ratio(bags, tmp_path):
    out = tmp_path / 'out'
    base = _params_file(tmp_path / 'base.yaml', {})
    status, printed = _run(['whatif', str(bags['tone']), '-o', str(out), '--params', str(base),
                            '--vary', 'model.k=4000,16000', '--vary', 'model.c=40,120',
                            '--workers', '1', '--quiet', '--no-html'])
    assert status == 0, printed
    rows = {r['variant']: r for r in read_csv(out / 'whatif.csv')}
    h = {}
    for name in rows:
        p = PAPER_PARAMETERS.replace(**{part.split('=')[0]: float(part.split('=')[1])
                                        for part in name.split()} if name != 'baseline'
                                     else {})
        h[name] = abs(independent_neonate_h(p, TONE_HZ))
    names = sorted(rows)
    assert len(names) == 5
    for a in names:
        for b in names:
            ratio = float(rows[a]['neonate_a_w_m_s2']) / float(rows[b]['neonate_a_w_m_s2'])
            # a slowly fading-in tone: the resonant variants lag it by their time constant
            assert ratio == pytest.approx(h[a] / h[b], rel=2e-3), (a, b)
    # the transmissibilities differ enough for the check to mean something
    assert max(h.values()) / min(h.values()) > 2


@pytest.mark.slow
def test_optimum_is_the_brute_force_optimum_of_an_independent_model(bags, tmp_path):
    out = tmp_path / 'out'
    base = _params_file(tmp_path / 'base.yaml', {})
    limit_mm = 3.0     # k >= 8172 N/m: the optimum damping then lies inside the bounds
    status, printed = _run(['whatif', str(bags['tone']), '-o', str(out), '--params', str(base),
                            '--minimise', 'neonate.a_w', '--over', 'model.k,model.c',
                            '--bounds', 'model.k=2000:20000,model.c=2:200',
                            '--max-deflection-mm', str(limit_mm), '--workers', '1',
                            '--quiet', '--no-html'])
    assert status == 0, printed
    rows = {r['variant']: r for r in read_csv(out / 'whatif.csv')}
    # brute force on a fine grid of the independent model (a_w is proportional to |H| here)
    k_min = PAPER_PARAMETERS.m * 9.80665 / (limit_mm / 1000)
    ks = np.geomspace(k_min, 20000, 100)
    cs = np.geomspace(2, 200, 400)
    grid = np.array([[abs(direct_neonate_h(PAPER_PARAMETERS.replace(k=k, c=c), TONE_HZ))
                      for c in cs] for k in ks])
    probe = PAPER_PARAMETERS.replace(k=ks[7], c=cs[99])
    assert direct_neonate_h(probe, TONE_HZ) == pytest.approx(
        independent_neonate_h(probe, TONE_HZ), rel=1e-7)   # freqresp: via a transfer function
    i, j = np.unravel_index(np.argmin(grid), grid.shape)
    k_opt, c_opt = float(rows['optimum']['model_k_n_m']), float(rows['optimum']['model_c_n_s_m'])
    assert 0 < j < len(cs) - 1, 'the case has an interior optimum in c'
    assert i == 0 and k_opt == pytest.approx(k_min, rel=1e-6)     # at the deflection limit
    assert c_opt == pytest.approx(cs[j], rel=0.03)
    h_opt = abs(direct_neonate_h(PAPER_PARAMETERS.replace(k=k_opt, c=c_opt), TONE_HZ))
    assert h_opt <= grid.min() * 1.001
    h_base = abs(direct_neonate_h(PAPER_PARAMETERS, TONE_HZ))
    ratio = (float(rows['optimum']['neonate_a_w_m_s2'])
             / float(rows['baseline']['neonate_a_w_m_s2']))
    assert ratio == pytest.approx(h_opt / h_base, rel=3e-3)
    assert float(rows['optimum']['static_deflection_mm']) <= limit_mm * (1 + 1e-9)
    assert 'k at its deflection limit' in printed.replace('model.k', 'k')
    gain = 100 * (1 - ratio)
    assert f'({gain:.1f} % less' in printed
    # the optimum's params file replays to the optimum's figures
    status, printed = _run(['replay', str(bags['tone']), '-o', str(tmp_path / 'replay'),
                            '--params', str(out / 'optimum.yaml'), '--no-plots'])
    assert status == 0, printed
    metrics = json.loads((tmp_path / 'replay' / 'metrics.json').read_text())
    assert metrics['parameters']['k'] == k_opt and metrics['parameters']['c'] == c_opt
    for column, key in (('neonate_a_w_m_s2', 'a_w'), ('neonate_vdv_m_s1_75', 'vdv')):
        assert float(rows['optimum'][column]) == pytest.approx(metrics['neonate'][key],
                                                               rel=1e-9)


def _run_cli(argv: list[str], cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, '-m', 'npts_ros', *argv], cwd=cwd,
                          capture_output=True, text=True, timeout=300,
                          env={**__import__('os').environ,
                               'PYTHONPATH': str(REPO)})


@pytest.mark.parametrize('argv, fragments', [
    (['--vary', 'model.k=4000,0'], ["variant 'k=0'", 'k', 'model.k must be a finite number in [100, 1e+06]']),
    (['--vary', 'model.m=-1'], ["variant 'm=-1'", 'model.m']),
    (['--vary', 'model.kk=1,2'], ["'model.kk' is not a setting"]),
    (['--vary', 'model.k'], ['expected NAME=V1,V2']),
    (['--variant', 'gel=missing.yaml'], ["variant 'gel'", 'missing.yaml']),
    (['--variant', f'optimum={REPO / "docs" / "whatif_1kg.yaml"}'],
     ["'optimum' is the optimiser's"]),
    (['--minimise', 'neonate.a_w', '--over', 'model.k'], ['--bounds', 'model.k']),
    (['--minimise', 'neonate.a_w', '--over', 'model.k', '--bounds', 'model.k=100:10',
      ], ['LOW < HIGH']),
])
def test_bad_variants_are_refused_in_one_line(bags, tmp_path, monkeypatch, argv, fragments):
    monkeypatch.chdir(tmp_path)
    errors = io.StringIO()
    with contextlib.redirect_stderr(errors):
        try:
            status = main(['whatif', str(bags['tone']), '-o', str(tmp_path / 'out'), *argv])
        except SystemExit as exit_:          # argparse's own usage errors
            status = exit_.code
    assert status == 2, errors.getvalue()
    lines = [line for line in errors.getvalue().splitlines() if line.strip()]
    assert len(lines) == 1 and 'Traceback' not in errors.getvalue(), errors.getvalue()
    for fragment in fragments:
        assert fragment in lines[0], lines[0]
    assert not (tmp_path / 'out').exists()


@pytest.mark.slow
def test_deflection_warning_resume_and_dask(bags, tmp_path):
    out = tmp_path / 'out'
    base = _params_file(tmp_path / 'base.yaml', {})
    argv = ['whatif', str(bags['road']), '-o', str(out), '--params', str(base),
            '--vary', 'model.k=1000,8000', '--quiet']
    run = _run_cli([*argv, '--workers', '1'], tmp_path)
    assert run.returncode == 0, run.stderr
    # 2.5 kg on 1000 N/m: 24.5 mm, over the stated 20 mm
    assert "variant 'k=1000': the mattress deflects 24.5 mm" in run.stderr
    assert '3 evaluated, 0 reused' in run.stdout
    first = read_csv(out / 'whatif.csv')
    # again with one variant more, on the local Dask cluster: only that one is evaluated
    run = _run_cli([*argv[:-3], '--vary', 'model.k=1000,8000,12000', '--quiet',
                    '--workers', '2'], tmp_path)
    assert run.returncode == 0, run.stderr
    assert '1 evaluated, 3 reused; 2 workers' in run.stdout
    again = {r['variant']: r for r in read_csv(out / 'whatif.csv')}
    for row in first:
        assert again[row['variant']] == row
    # the new one, from the cluster, equals an in-process run of it
    solo = tmp_path / 'solo'
    run = _run_cli(['whatif', str(bags['road']), '-o', str(solo), '--params', str(base),
                    '--vary', 'model.k=12000', '--workers', '1', '--quiet', '--no-html'],
                   tmp_path)
    assert run.returncode == 0, run.stderr
    alone = {r['variant']: r for r in read_csv(solo / 'whatif.csv')}
    for column in ('neonate_a_w_m_s2', 'neonate_vdv_m_s1_75', 'peak_transmissibility'):
        assert float(again['k=12000'][column]) == pytest.approx(
            float(alone['k=12000'][column]), rel=1e-12)


def test_whatif_html_in_chromium(bags, tmp_path):
    out = tmp_path / 'out'
    base = _params_file(tmp_path / 'base.yaml', {})
    status, printed = _run(['whatif', str(bags['road']), '-o', str(out), '--params', str(base),
                            '--vary', 'model.k=4000,16000', '--vary', 'model.c=30,90',
                            '--minimise', 'neonate.vdv', '--over', 'model.c',
                            '--bounds', 'model.c=10:200', '--workers', '1', '--quiet'])
    assert status == 0, printed
    text = (out / 'whatif.html').read_text()
    assert '<script' not in text and '<link' not in text
    assert 'http:' not in text and 'https:' not in text
    rows = read_csv(out / 'whatif.csv')
    if BROWSER is None:
        pytest.skip('no chromium on this machine (apt-get install chromium)')
    from test_report_html import _PROBE, _Cells
    page = tmp_path / 'probed.html'
    page.write_text(text.replace('</body>', _PROBE))
    run = subprocess.run(
        [BROWSER, '--headless', '--no-sandbox', '--disable-gpu', '--no-first-run',
         '--proxy-server=127.0.0.1:9', '--host-resolver-rules=MAP * ~NOTFOUND',
         f'--user-data-dir={tmp_path / "profile"}', '--virtual-time-budget=10000',
         '--dump-dom', page.as_uri()], capture_output=True, text=True, timeout=180)
    assert run.returncode == 0, run.stderr[-2000:]
    cells = _Cells()
    cells.feed(run.stdout)
    assert cells.body.get('data-probed') == 'yes'
    assert json.loads(str(cells.body['data-fetched'])) == []
    # PSD, transmissibility, a_w against k and against c: all decoded
    assert len(cells.images) == 4
    assert all(int(str(img['data-natural-width'])) > 100 for img in cells.images)
    # the table, sorted by gain, equals whatif.csv
    shown = [(cells.cells[f'row.{i}.variant'][0],
              float(cells.cells[f'row.{i}.neonate_a_w_change_pct'][0]))
             for i in range(len(rows))]
    assert [c for _, c in shown] == sorted(c for _, c in shown)
    by_name = {r['variant']: r for r in rows}
    for i, (name, change) in enumerate(shown):
        row = by_name[name]
        assert change == float(row['neonate_a_w_change_pct'])
        value, text_shown = cells.cells[f'row.{i}.neonate_a_w_m_s2']
        assert float(value) == float(row['neonate_a_w_m_s2'])
        assert float(text_shown) == pytest.approx(float(value), rel=5e-4)
    value, _ = cells.cells['optimum.model.c']
    assert float(value) == float(by_name['optimum']['model_c_n_s_m'])
    assert math.isfinite(float(cells.cells['optimum.gain_pct'][0]))


@pytest.mark.slow
def test_a_small_archive_damaged_bags_fail_alone(tmp_path):
    from fleet_archive import build_archive
    archive = build_archive(tmp_path / 'archive')
    out = tmp_path / 'out'
    base = _params_file(tmp_path / 'base.yaml', {})
    status, printed = _run(['whatif', str(archive), '-o', str(out), '--params', str(base),
                            '--vary', 'model.k=4000,16000', '--workers', '1', '--quiet',
                            '--no-html'])
    assert status == 0, printed
    rows = read_csv(out / 'whatif.csv')
    by_bag: dict[str, list[dict[str, str]]] = {}
    for row in rows:
        by_bag.setdefault(row['bag'], []).append(row)
    assert all(len(r) == 3 for r in by_bag.values())
    failed = {bag for bag, r in by_bag.items() if r[0]['status'] == 'failed'}
    assert failed == {'vanB/unreadable.db3'}
    # as replay: a damaged bag gives the figures of what was read before the damage
    truncated = by_bag['vanB/truncated.mcap']
    assert all(r['status'] == 'partial' and 'damaged' in r['reason'] for r in truncated)
    assert 0 < float(truncated[0]['duration_s']) < 20
    for bag in failed:
        assert all(r['status'] == 'failed' and r['reason'] for r in by_bag[bag])
    good = [bag for bag in by_bag if bag not in failed and bag != 'vanB/truncated.mcap']
    assert 'vanA/2026-01/b50' in good and 'vanB/long' in good
    for bag in good:
        assert all(r['status'] == 'ok' and float(r['neonate_a_w_m_s2']) > 0
                   for r in by_bag[bag])


def test_kalman_baseline_is_compared_open_loop_with_a_warning(bags, tmp_path):
    kalman = tmp_path / 'kalman.yaml'
    kalman.write_text(BASE_YAML.format(extra='') + '    estimation:\n      mode: kalman\n')
    plain = _params_file(tmp_path / 'plain.yaml', {})
    rows = {}
    for name, params in (('kalman', kalman), ('plain', plain)):
        errors = io.StringIO()
        with contextlib.redirect_stderr(errors):
            status, printed = _run(['whatif', str(bags['tone']), '-o', str(tmp_path / name),
                                    '--params', str(params), '--vary', 'model.k=4000',
                                    '--workers', '1', '--quiet', '--no-html'])
        assert status == 0, printed
        assert ('compared open loop' in errors.getvalue()) == (name == 'kalman')
        rows[name] = {r['variant']: r for r in read_csv(tmp_path / name / 'whatif.csv')}
    for variant in ('baseline', 'k=4000'):
        assert rows['kalman'][variant]['neonate_a_w_m_s2'] == \
            rows['plain'][variant]['neonate_a_w_m_s2']
