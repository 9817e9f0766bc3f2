"""README examples run as written."""

import re
import subprocess
import sys
from pathlib import Path

import numpy as np

README = (Path(__file__).resolve().parents[1] / 'README.md').read_text()


def test_psd_subscriber_example_decodes_the_node_message(capsys):
    from npts_ros.estimator import Estimator
    from npts_ros.node.messages import psd_message, psd_snapshot
    from npts_ros.physics.params import PAPER_PARAMETERS

    code = re.search(r'```python\n(import numpy as np\nimport rclpy.*?)```', README, re.S)
    callback = code.group(1).split('\n\nrclpy.init()')[0]   # everything but the spinning
    namespace: dict = {}
    exec(callback, namespace)   # noqa: S102 - the README's own code
    rng = np.random.default_rng(0)
    n = 6000
    stamps = 1_700_000_000_000_000_000 + np.arange(n, dtype=np.int64) * 2_500_000
    force = np.column_stack([0.1 * rng.standard_normal(n), 0.1 * rng.standard_normal(n),
                             9.8 + rng.standard_normal(n)])
    estimator = Estimator(PAPER_PARAMETERS)
    estimator.process(stamps, force, 0.01 * rng.standard_normal((n, 3)))
    namespace['on_psd'](psd_message(psd_snapshot(estimator, window='hann',
                                                 detrend='constant')))
    # white floor heave: the neonate's spectrum peaks at the mattress/heave mode near 8 Hz
    peak = float(re.search(r'neonate PSD peak ([0-9.]+) Hz', capsys.readouterr().out).group(1))
    assert 7.0 < peak < 9.0


def test_every_tool_named_in_the_readme_answers_help():
    tools = sorted(set(re.findall(r'python -m npts_ros (\w+)', README)))
    assert {'estimator', 'replay', 'synth', 'modes', 'fit'} <= set(tools)
    for tool in tools:
        result = subprocess.run([sys.executable, '-m', 'npts_ros', tool, '--help'],
                                capture_output=True, text=True, timeout=60)
        assert result.returncode == 0, (tool, result.stderr)


def test_readme_first_hour_commands_and_references():
    assert 'make demo' in README and 'make test' in README
    assert 'python -m npts_ros watch' in README
    root = Path(__file__).resolve().parents[1]
    for layout in re.findall(r'config/(foxglove_\w+\.json)', README):
        assert (root / 'config' / layout).is_file(), layout
    for doc in ('README.md', 'architecture.md', 'model.md', 'input_stage.md', 'iso2631.md'):
        assert f'](docs/{doc})' in README


def test_readme_own_imu_replay_command_runs(tmp_path):
    line = re.search(r'`\.venv/bin/python -m npts_ros replay my_drive -o my_report\s+'
                     r'(--imu-topic \S+ --exposure \d+)`', README).group(1)
    args = line.replace('/imu/data', '/floor/imu').split()
    bag = Path(__file__).resolve().parents[1] / 'bags' / 'arterial_b70'
    result = subprocess.run([sys.executable, '-m', 'npts_ros', 'replay', str(bag), '-o',
                             str(tmp_path / 'my_report'), *args], capture_output=True,
                            text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    assert (tmp_path / 'my_report' / 'report.html').is_file()
