"""
``ros2 run npts_ros estimator`` compatibility without the ros2 CLI (no PyPI package has it).

The package is built with colcon (colcon-core + colcon-ros from PyPI) into a temporary
workspace; then the lookup ``ros2 run`` performs (ros2run.api.get_executable_path: the
ament index's package prefix, then the executables in ``<prefix>/lib/<package>``) must find
``estimator``, and starting that file must bring the node onto the graph, where it
publishes /diagnostics, and stop cleanly on SIGINT.
"""

from __future__ import annotations

import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

rclpy = pytest.importorskip('rclpy')
ament_packages = pytest.importorskip('ament_index_python.packages')

from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
TIMEOUT_S = 120.0


def _colcon_build(tmp: Path) -> Path:
    result = subprocess.run(
        [sys.executable, '-m', 'colcon', '--log-base', str(tmp / 'log'), 'build',
         '--base-paths', str(REPO), '--build-base', str(tmp / 'build'),
         '--install-base', str(tmp / 'install')],
        cwd=tmp, capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    return tmp / 'install' / 'npts_ros'


def _executables(prefix: str, package: str) -> dict[str, Path]:
    """What ros2run lists: executable files in <prefix>/lib/<package>."""
    base = Path(prefix) / 'lib' / package
    return {path.name: path for path in sorted(base.iterdir())
            if path.is_file() and os.access(path, os.X_OK)}


@pytest.mark.ros
@pytest.mark.slow
def test_colcon_build_and_the_ros2_run_lookup_start_the_node(tmp_path, monkeypatch):
    install = _colcon_build(tmp_path)
    monkeypatch.setenv('AMENT_PREFIX_PATH', str(install))
    prefix = ament_packages.get_package_prefix('npts_ros')
    assert Path(prefix) == install
    executables = _executables(prefix, 'npts_ros')
    assert {'estimator', 'replay', 'synth', 'modes', 'fit'} <= set(executables)

    site = install / 'lib' / f'python{sys.version_info.major}.{sys.version_info.minor}' / \
        'site-packages'
    domain = random.SystemRandom().randint(100, 200)
    # The launchers start `python3` from the PATH, as ros2 run does in a sourced ROS
    # environment; here the environment is the test's own interpreter.
    path = os.pathsep.join([str(Path(sys.executable).parent), os.environ.get('PATH', '')])
    env = dict(os.environ, AMENT_PREFIX_PATH=str(install), ROS_DOMAIN_ID=str(domain),
               ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST', PATH=path,
               PYTHONPATH=os.pathsep.join([str(site), os.environ.get('PYTHONPATH', '')]))
    where = subprocess.run([sys.executable, '-c', 'import npts_ros; print(npts_ros.__file__)'],
                           env=env, cwd=tmp_path, capture_output=True, text=True,
                           timeout=TIMEOUT_S)
    assert Path(where.stdout.strip()).is_relative_to(install), where.stdout + where.stderr

    log = (tmp_path / 'estimator.log').open('w+')
    proc = subprocess.Popen([str(executables['estimator']), '--ros-args', '-p',
                             'diagnostics.period_s:=0.2'],
                            env=env, cwd=tmp_path, stdout=log, stderr=subprocess.STDOUT)
    context = rclpy.context.Context()
    rclpy.init(context=context, domain_id=domain)
    probe = rclpy.create_node('ros2_run_probe', context=context)
    received: list[DiagnosticArray] = []
    probe.create_subscription(DiagnosticArray, '/diagnostics', received.append, 10)
    executor = rclpy.executors.SingleThreadedExecutor(context=context)
    executor.add_node(probe)
    try:
        deadline = time.monotonic() + TIMEOUT_S
        while not (received and 'estimator' in probe.get_node_names()):
            assert time.monotonic() < deadline and proc.poll() is None, \
                (tmp_path / 'estimator.log').read_text()
            executor.spin_once(timeout_sec=0.1)
        assert any(s.name == 'estimator: input' for s in received[-1].status)
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=TIMEOUT_S) == 0
        output = (tmp_path / 'estimator.log').read_text()
        assert 'Traceback' not in output, output
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        log.close()
        executor.shutdown()
        probe.destroy_node()
        rclpy.try_shutdown(context=context)
