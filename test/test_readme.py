"""README examples run as written."""

import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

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


def test_make_gives_each_run_its_own_ros_domain():
    """No fixed domain in the Makefile: each make run draws one in 100-200 (from its shell's
    PID), and a given ROS_DOMAIN_ID wins."""
    import os
    import shutil

    import pytest

    if shutil.which('make') is None:
        pytest.skip('no make on this machine')
    repo = Path(__file__).resolve().parents[1]
    env = {k: v for k, v in os.environ.items() if k not in ('ROS_DOMAIN_ID', 'MAKEFLAGS')}

    def domain(*extra: str, **more: str) -> int:
        run = subprocess.run(
            ['make', '-s', '--no-print-directory', '--eval',
             'domain-probe: ; @echo $$ROS_DOMAIN_ID $$ROS_AUTOMATIC_DISCOVERY_RANGE',
             'domain-probe', *extra], cwd=repo, env=env | more, capture_output=True,
            text=True, timeout=60, check=True)
        value, scope = run.stdout.split()
        assert scope == 'LOCALHOST'
        return int(value)

    drawn = [domain() for _ in range(4)]
    assert all(100 <= d <= 200 for d in drawn) and len(set(drawn)) > 1, drawn
    assert domain('ROS_DOMAIN_ID=42') == 42 and domain(ROS_DOMAIN_ID='43') == 43


def _live_block() -> list[list[str]]:
    """The commands of the README's 'Try it on the sample bag' block, continuations joined."""
    import shlex

    block = README.split('**Try it on the sample bag**', 1)[1].split('```sh\n', 1)[1]
    block = block.split('```', 1)[0].replace('\\\n', ' ')
    return [shlex.split(line) for line in block.splitlines()
            if line.strip() and not line.lstrip().startswith('#')]


def test_readme_live_block_is_the_demos_own_commands():
    """What the block runs is what replay --live publishes and the node reads: the floor
    IMU on /floor/imu (no remap), on the bag's /clock (use_sim_time)."""
    from npts_ros.msgs.topics import FLOOR_IMU_TOPIC

    node, replay, watch = _live_block()
    assert node[:4] == ['.venv/bin/python', '-m', 'npts_ros', 'estimator']
    assert 'use_sim_time:=true' in node and not any(':=' in a and '-r' == b
                                                    for b, a in zip(node, node[1:]))
    assert replay[3:6] == ['replay', 'bags/arterial_b70', '--live']
    assert replay[replay.index('--topics') + 1] == '/' + FLOOR_IMU_TOPIC.lstrip('/')
    assert watch[3] == 'watch'
    export = re.search(r'export (ROS_DOMAIN_ID=\d+ ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST)',
                       README)
    assert export, 'the live block says to share a domain on loopback'


@pytest.mark.ros
def test_readme_live_block_shows_predictions_in_watch(tmp_path):
    """The block as written (own domain, .venv/bin/python -> this interpreter): the node and
    replay --live run, and watch --once shows the neonate's predicted figures."""
    import os
    import random
    import signal
    import time

    import pytest

    pytest.importorskip('rclpy')
    node_cmd, replay_cmd, watch_cmd = [
        [sys.executable if a == '.venv/bin/python' else a for a in cmd]
        for cmd in _live_block()]
    repo = Path(__file__).resolve().parents[1]
    env = dict(os.environ, ROS_DOMAIN_ID=str(random.SystemRandom().randint(100, 200)),
               ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST', PYTHONUNBUFFERED='1')
    logs = [(tmp_path / f'{name}.log').open('w') for name in ('node', 'replay')]
    started = [subprocess.Popen(cmd, cwd=repo, env=env, stdout=log, stderr=subprocess.STDOUT)
               for cmd, log in zip((node_cmd, replay_cmd), logs)]
    try:
        deadline, view = time.monotonic() + 120.0, ''
        while time.monotonic() < deadline:
            run = subprocess.run(watch_cmd + ['--once', '--timeout', '30'], cwd=repo, env=env,
                                 capture_output=True, text=True, timeout=90)
            view = run.stdout
            if re.search(r'^neonate  a_w \d', view, re.M):
                break
            assert all(p.poll() is None for p in started), (tmp_path / 'node.log').read_text()
            time.sleep(1.0)
        line = next((ln for ln in view.splitlines() if ln.startswith('neonate ')), view)
        a_w = float(re.search(r'a_w (\S+) m/s\^2', line).group(1))
        assert 0.1 < a_w < 50.0, view                      # a prediction, not a placeholder
        assert 'model prediction, exposure index' in line and 'exposure judged' in view
    finally:
        for process in started:
            if process.poll() is None:
                process.send_signal(signal.SIGINT)
        for process in started:
            try:
                process.wait(timeout=30)
            except subprocess.TimeoutExpired:
                process.kill()
        for log in logs:
            log.close()
