"""Parameter set: the paper's tables, the params file, validation messages."""

import math
from pathlib import Path

import numpy as np
import pytest

from npts_ros.config import dump_parameters, load_parameters
from npts_ros.errors import ParameterError
from npts_ros.physics.model import mass_matrix
from npts_ros.physics.params import (
    PAPER_PARAMETERS,
    NptsParameters,
    parameters_from_mapping,
)

CONFIG = Path(__file__).resolve().parents[1] / 'config' / 'npts_pitch.yaml'

# Typed in from the paper, Table I (geometry, masses) and Table III (stiffness, damping).
PAPER_TABLES = {'h': 0.6, 'r': 0.43, 'd1': 0.99, 'd2': 1.04, 'f': 0.335, 'M': 227.5,
                'Iy': 72.8, 'm': 2.5, 'K1': 420000.0, 'K2': 240000.0, 'k': 8000.0,
                'C1': 1700.0, 'C2': 1700.0, 'c': 60.0}
# Typed in from the 3-D model's definition (docs/model3d.md, "Assumed parameters").
ASSUMED_3D = {'Ix': 12.0, 'Iz': 72.8, 'b_foot': 0.25, 'b_head': 0.25, 'y_patient': 0.0,
              'foot_left_share': 0.5, 'head_left_share': 0.5, 'kx_wheel': 5e4,
              'ky_wheel': 5e4, 'cx_wheel': 500.0, 'cy_wheel': 500.0}


def test_defaults_are_the_papers_tables():
    assert PAPER_PARAMETERS.as_dict() == PAPER_TABLES | ASSUMED_3D


def test_every_assumed_parameter_says_so_in_its_description():
    from npts_ros.config import SETTINGS_BY_NAME
    from npts_ros.physics.params import ASSUMED_SYMBOLS, PARAMETER_INFO
    assert set(ASSUMED_SYMBOLS) == set(ASSUMED_3D)
    text = CONFIG.read_text()
    for name in ASSUMED_SYMBOLS:
        assert 'ASSUMPTION' in PARAMETER_INFO[name][1], name
        assert 'ASSUMPTION' in SETTINGS_BY_NAME[f'model.{name}'].description, name
        line = next(x for x in text.splitlines() if x.strip().startswith(f'{name}:'))
        assert 'ASSUMPTION' in line, name
    for name in PAPER_TABLES:
        assert 'ASSUMPTION' not in PARAMETER_INFO[name][1], name


@pytest.mark.parametrize(('key', 'value'), [
    ('foot_left_share', 1.2), ('head_left_share', -0.1), ('Ix', 0.0), ('b_head', -0.25),
    ('kx_wheel', 0.0), ('cy_wheel', -1.0)])
def test_assumed_parameters_are_validated(key, value):
    with pytest.raises(ParameterError, match=key):
        PAPER_PARAMETERS.replace(**{key: value})


def test_config_file_holds_the_papers_tables():
    assert load_parameters(CONFIG) == PAPER_PARAMETERS


def test_dump_and_load_round_trip(tmp_path):
    changed = PAPER_PARAMETERS.replace(K1=3.1e5, c=75.5)
    path = tmp_path / 'fitted.yaml'
    dump_parameters(changed, path, header='fitted\nsecond line')
    assert load_parameters(path) == changed
    from npts_ros.config import load_settings
    assert load_settings(path).estimator.surge_moment == 'dalembert'    # the default
    dump_parameters(changed, path, surge_moment='paper')    # what fit writes with it
    assert load_settings(path).estimator.surge_moment == 'paper'
    assert 'surge_moment: paper' in path.read_text()
    assert load_parameters(path) == changed


def test_partial_file_keeps_paper_values_for_the_rest(tmp_path):
    path = tmp_path / 'p.yaml'
    path.write_text('estimator:\n  ros__parameters:\n    model:\n      k: 6000.0\n'
                    '    other_node_param: 3\n')
    assert load_parameters(path) == PAPER_PARAMETERS.replace(k=6000.0)


def test_wildcard_section_and_dotted_names(tmp_path):
    path = tmp_path / 'p.yaml'
    path.write_text("/**:\n  ros__parameters:\n    model.C2: 1500.0\n")
    assert load_parameters(path).C2 == 1500.0


@pytest.mark.parametrize(('key', 'value', 'words'), [
    ('M', -1.0, ['M', '-1.0', '> 0']),
    ('Iy', 0.0, ['Iy', '> 0']),
    ('k', -8000.0, ['k', '-8000.0']),
    ('C1', -5.0, ['C1', '-5.0', '>= 0']),
    ('r', 0.0, ['r', '> 0']),
    ('K2', math.nan, ['K2', 'finite']),
    ('d1', 'long', ['d1', "'long'", 'number']),
])
def test_invalid_values_are_rejected_naming_key_and_value(key, value, words):
    with pytest.raises(ParameterError) as err:
        parameters_from_mapping({key: value}, source='test.yaml')
    message = str(err.value)
    assert '\n' not in message and 'test.yaml' in message
    for word in words:
        assert word in message


def test_unknown_key_is_rejected(tmp_path):
    path = tmp_path / 'p.yaml'
    path.write_text('estimator:\n  ros__parameters:\n    model:\n      K3: 1.0\n')
    with pytest.raises(ParameterError, match=r"p.yaml: unknown model parameter 'model.K3'"):
        load_parameters(path)


def test_missing_file_and_missing_section(tmp_path):
    with pytest.raises(ParameterError, match='cannot read params file'):
        load_parameters(tmp_path / 'absent.yaml')
    path = tmp_path / 'p.yaml'
    path.write_text('other_node:\n  ros__parameters: {}\n')
    with pytest.raises(ParameterError, match='no "estimator: ros__parameters:" section'):
        load_parameters(path)


def test_binary_file_and_odd_yaml_are_one_line_errors(tmp_path):
    binary = tmp_path / 'blob.yaml'
    binary.write_bytes(bytes(range(256)) * 8)          # 0x80 at byte 128: not UTF-8
    with pytest.raises(ParameterError, match=r'blob.yaml: not a params file: not UTF-8 text '
                                             r'\(byte 128 is 0x80\)'):
        load_parameters(binary)
    with pytest.raises(ParameterError, match='cannot read params file'):
        load_parameters(tmp_path)                      # a folder
    numbers = tmp_path / 'numbers.yaml'
    numbers.write_text('1: 2\n3: 4\n')                  # node names that are not strings
    with pytest.raises(ParameterError, match=r'section \(has: 1, 3\)'):
        load_parameters(numbers)


def test_parameter_error_is_a_value_error():
    with pytest.raises(ValueError):
        NptsParameters(m=0.0)


def test_mass_matrix_positive_definite_for_random_valid_parameters():
    # det(M) = M m (M r^2 + m h^2 + Iy) > 0 and the leading minors are positive whenever the
    # masses and inertia are: check the model's matrix against that on random sets.
    rng = np.random.default_rng(3)
    for _ in range(50):
        p = PAPER_PARAMETERS.replace(M=rng.uniform(1, 500), m=rng.uniform(0.1, 10),
                                     Iy=rng.uniform(0.1, 200), f=rng.uniform(-2, 2),
                                     h=rng.uniform(0.1, 2), r=rng.uniform(0.1, 2))
        matrix = mass_matrix(p)
        expected_det = p.M * p.m * (p.M * p.r**2 + p.m * p.h**2 + p.Iy)
        assert np.linalg.det(matrix) == pytest.approx(expected_det, rel=1e-9)
        assert np.all(np.linalg.eigvalsh(matrix) > 0)
