"""
One configuration: the params file, the node's declared parameters and the offline tools'
settings are the same thing, validated the same way, before any sample is processed.
"""

from pathlib import Path

import numpy as np
import pytest
import yaml

from npts_ros.config import (
    SETTINGS,
    Settings,
    load_parameters,
    load_settings,
    read_ros_parameters,
    settings_table,
)
from npts_ros.errors import ParameterError
from npts_ros.estimator import EstimatorConfig
from npts_ros.imu.mounting import mounting_rotation
from npts_ros.physics.params import PAPER_PARAMETERS

CONFIG = Path(__file__).resolve().parents[1] / 'config' / 'npts_pitch.yaml'


def _write(tmp_path, sections, name='params.yaml'):
    path = tmp_path / name
    path.write_text(yaml.safe_dump({'estimator': {'ros__parameters': sections}}))
    return path


def test_defaults_are_the_core_defaults_and_the_shipped_file_holds_them():
    settings = Settings.from_values()
    assert settings.estimator == EstimatorConfig()
    assert settings.params == PAPER_PARAMETERS
    assert settings.stamp_source == 'auto' and settings.frame_id == 'base_link'
    defaults = {s.name: s.default for s in SETTINGS}
    for name, value in read_ros_parameters(CONFIG).items():
        assert name in defaults, f'{name} in {CONFIG.name} is not a setting'
        assert value == defaults[name], name
    assert load_parameters(CONFIG) == PAPER_PARAMETERS
    table = settings_table()
    assert all(f'`{s.name}`' in table for s in SETTINGS)


def test_every_section_of_the_file_reaches_the_estimator(tmp_path):
    path = _write(tmp_path, {
        'model': {'k': 6000, 'c': 75.5, 'surge_moment': 'dalembert'},
        'input': {'stamp_source': 'header', 'full_scale_m_s2': 156.9, 'hold': 'zoh'},
        'mounting': {'roll_rad': 3.141592653589793, 'pitch_rad': 0.1, 'x_m': 0.4,
                     'z_m': 0.05, 'tilt_warn_deg': 20.0},
        'psd': {'nperseg': 512, 'noverlap': 128, 'segments': 4, 'window': 'hamming',
                'detrend': 'linear'},
        'metrics': {'tau_s': 0.5, 'exposure_s': 3600.0},
    })
    s = load_settings(path)
    e = s.estimator
    assert s.params == PAPER_PARAMETERS.replace(k=6000.0, c=75.5)
    assert e.time_source == 'header' and e.full_scale_m_s2 == 156.9 and e.hold == 'zoh'
    assert e.surge_moment == 'dalembert'
    np.testing.assert_allclose(e.mounting, mounting_rotation(np.pi, 0.1, 0.0), atol=1e-15)
    assert e.imu_position_m == (0.4, 0.0, 0.05) and e.tilt_warn_deg == 20.0
    assert (e.psd_nperseg, e.psd_noverlap, e.psd_segments) == (512, 128, 4)
    assert e.psd_window == 'hamming' and e.psd_detrend == 'linear'
    assert e.wbv_tau_s == 0.5 and e.exposure_s == 3600.0
    used = s.values()
    assert used['psd.window'] == 'hamming' and used['mounting.x_m'] == 0.4
    assert used['model.k'] == 6000.0 and set(used) == {x.name for x in SETTINGS}
    # command-line overrides win over the file
    over = load_settings(path, overrides={'psd.nperseg': 1000, 'metrics.exposure_s': 7200.0})
    assert over.estimator.psd_nperseg == 1000 and over.estimator.exposure_s == 7200.0
    assert over.estimator.psd_window == 'hamming'
    assert Settings.from_values(s.values(), source=s.source) == s


@pytest.mark.parametrize('values, match', [
    ({'input.stamp_source': 'gps'}, 'input.stamp_source must be one of'),
    ({'model.k': 0.0}, r'model.k must be a finite number in \[100, 1e\+06\] \(its plausible'),
    ({'model.k': 1e6}, 'outside the plausible 0.5-100 Hz'),
    ({'diagnostics.a_w_warn': 2.0, 'diagnostics.a_w_error': 1.0}, 'diagnostics.a_w_warn'),
    ({'psd.window': 'notawindow'}, "psd.window 'notawindow' is not a scipy.signal window"),
    ({'psd.window': 'hanning'}, "psd.window 'hanning'"),
    ({'psd.nperseg': 1048576, 'psd.segments': 10000}, 'MiB limit'),
    ({'psd.noverlap': 1000}, 'psd.noverlap must be < psd.nperseg'),
    ({'input.max_batch': 1}, r'input.max_batch must be a finite number in \[100'),
    ({'output.frame_id': 'x' * 5000}, 'output.frame_id is 5000 characters'),
    ({'mounting.mode': 'upside_down'}, 'mounting.mode must be one of'),
    ({'psd.nperseg': 'many'}, 'psd.nperseg expected a number'),
    ({'psd.nperseg': 100.5}, 'psd.nperseg must be a whole number'),
    ({'model.surge_moment': 'newton'}, 'model.surge_moment must be one of paper, dalembert'),
    ({'input.hold': 'compensated', 'estimation.mode': 'kalman'},
     'input.hold compensated is not available with estimation.mode kalman'),
])
def test_invalid_settings_are_refused_at_start_with_the_name(values, match):
    with pytest.raises(ParameterError, match=match):
        Settings.from_values(values)


def test_bad_files_are_one_line_errors(tmp_path):
    binary = tmp_path / 'binary.yaml'
    binary.write_bytes(bytes(range(256)))
    broken = tmp_path / 'broken.yaml'
    broken.write_text('estimator: [unclosed\n')
    other = _write(tmp_path, {'model': {'k': 1.0}}, 'other.yaml')
    other.write_text(other.read_text().replace('estimator', 'someone_else'))
    cases = [(binary, 'not a params file: not UTF-8 text'), (broken, 'not valid YAML'),
             (tmp_path / 'absent.yaml', 'cannot read params file'),
             (tmp_path, 'cannot read params file: Is a directory'), (other, 'no "estimator: ros__parameters:"')]
    for path, match in cases:
        with pytest.raises(ParameterError, match=match) as info:
            load_settings(path)
        assert '\n' not in str(info.value) and str(path) in str(info.value)


def test_unknown_keys_are_listed_and_ros_keys_are_not(tmp_path):
    path = _write(tmp_path, {'use_sim_time': True, 'camera_exposure': 10,
                             'qos_overrides': {'/floor/imu': {'subscription': {'depth': 5}}}})
    assert load_settings(path).unknown == ('camera_exposure',)


def test_parameters_source_says_paper_fitted_or_assumed(tmp_path):
    """What report.html's verdict states about the model's parameters."""
    import dataclasses

    from npts_ros.config import dump_parameters, load_settings
    from npts_ros.config.provenance import FIT_HEADER, parameters_source

    assert parameters_source(PAPER_PARAMETERS, None) == 'paper'
    changed = dataclasses.replace(PAPER_PARAMETERS, k=6500.0)
    typed, fitted = tmp_path / 'typed.yaml', tmp_path / 'fitted.yaml'
    dump_parameters(changed, typed, header='values from the incubator maker')
    dump_parameters(changed, fitted, header=f'{FIT_HEADER} (npts_ros 0) on today.\nbag: x')
    assert load_settings(typed).params == changed
    assert parameters_source(changed, typed) == 'assumed'
    assert parameters_source(changed, fitted) == 'fitted'
    assert parameters_source(changed, tmp_path / 'missing.yaml') == 'assumed'
    assert parameters_source(PAPER_PARAMETERS, fitted) == 'paper'


@pytest.mark.parametrize('key, nearest', [('psd.npersegg', 'psd.nperseg'),
                                          ('mdoel.K1', 'model.K1'),
                                          ('estimation.npts_topik', 'estimation.npts_topic'),
                                          ('validation.neonate_topics',
                                           'validation.neonate_topic')])
def test_a_typo_of_a_setting_is_refused_with_the_nearest_name(tmp_path, key, nearest):
    # issue 25 item 12: a name in a section of the settings, or a near miss of one (difflib
    # ratio >= 0.8), is a mistake: refused in one line with the nearest known name
    import difflib

    assert difflib.SequenceMatcher(None, key, nearest).ratio() >= 0.8
    section, _, leaf = key.partition('.')
    path = _write(tmp_path, {section: {leaf: 10}})
    with pytest.raises(ParameterError, match=f'did you mean {nearest}') as info:
        load_settings(path)
    assert key in str(info.value) and str(path) in str(info.value)
    with pytest.raises(ParameterError, match=f'{key} is not a setting'):
        Settings.from_values({key: 10})


def test_command_line_overrides_are_read_as_ros_reads_them_and_never_ignored():
    # the offline tools' -p NAME:=VALUE (issue 25 items 5, 12): values as rcl reads them
    from npts_ros.config.files import parse_overrides

    got = parse_overrides(['model.k:=6000', 'model.c:=75.5', 'input.stamp_source:=header',
                           'model.M:=1e2', 'use_sim_time:=true', 'output.frame_id:='])
    assert got == {'model.k': 6000, 'model.c': 75.5, 'input.stamp_source': 'header',
                   'model.M': 100.0, 'use_sim_time': True, 'output.frame_id': ''}
    assert isinstance(got['model.k'], int) and isinstance(got['model.M'], float)
    for items, match in ((['mdoel.K1:=5e5'], r'mdoel.K1 is not a setting .*did you mean '
                                             r'model.K1\?'),
                         (['camera_exposure:=3'], 'camera_exposure is not a setting'),
                         (['model.k'], 'NAME:=VALUE'),
                         (['model.k:=[1, 2'], 'not valid YAML')):
        with pytest.raises(ParameterError, match=match):
            parse_overrides(items)


@pytest.mark.parametrize('tool', ['replay', 'batch', 'synth', 'fit'])
def test_every_offline_tool_refuses_a_mistyped_p_in_one_line(tmp_path, capsys, tool):
    from npts_ros import cli

    argv = {'replay': ['replay', str(tmp_path / 'bag'), '-o', str(tmp_path / 'o')],
            'batch': ['batch', str(tmp_path / 'bag'), '-o', str(tmp_path / 'o')],
            'synth': ['synth', '-o', str(tmp_path / 'o')],
            'fit': ['fit', str(tmp_path / 'bag'), '-o', str(tmp_path / 'o.yaml')]}[tool]
    for extra, fragment in ((['-p', 'mdoel.K1:=5e5'], 'did you mean model.K1?'),
                            (['-p', 'model.k:=1e-300'], 'model.k must be a finite number')):
        code = cli.main([*argv, *extra])
        err = capsys.readouterr().err
        lines = [line for line in err.splitlines() if line.strip()]
        assert code == 2 and len(lines) == 1 and 'Traceback' not in err, err
        assert lines[0].startswith(f'npts_ros {tool}: error: ') and fragment in lines[0]
        assert not (tmp_path / 'o').exists() and not (tmp_path / 'o.yaml').exists()
