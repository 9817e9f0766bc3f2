"""Import boundaries: the core needs no ROS, the node and the codec need no bag libraries.

Each check imports the modules in a fresh interpreter where the forbidden packages are
blocked (``sys.modules[name] = None`` makes their import fail).
"""

import pkgutil
import subprocess
import sys

import pytest

import npts_ros

ROS_ONLY = ('npts_ros.node', 'npts_ros.tools.live_player', 'npts_ros.tools.recorder')
ROS_PACKAGES = ('rclpy', 'sensor_msgs', 'geometry_msgs', 'std_msgs', 'diagnostic_msgs',
                'rosgraph_msgs', 'builtin_interfaces')
BAG_PACKAGES = ('rosbags', 'mcap', 'mcap_ros2')


def import_blocked(modules, blocked):
    """Import ``modules`` in a subprocess with ``blocked`` packages unavailable."""
    code = ('import importlib, sys\n'
            f'for name in {tuple(blocked)!r}:\n'
            '    sys.modules[name] = None\n'
            f'for name in {list(modules)!r}:\n'
            '    importlib.import_module(name)\n')
    return subprocess.run([sys.executable, '-c', code], capture_output=True, text=True)


def all_modules():
    return sorted(info.name for info in pkgutil.walk_packages(npts_ros.__path__, 'npts_ros.')
                  if info.name != 'npts_ros.__main__')


def test_core_modules_import_with_rclpy_unavailable():
    modules = [name for name in all_modules() if not name.startswith(ROS_ONLY)]
    assert {'npts_ros.physics.model', 'npts_ros.physics.stepper', 'npts_ros.msgs.cdr',
            'npts_ros.tools.live'} <= set(modules)
    result = import_blocked(modules, ROS_PACKAGES)
    assert result.returncode == 0, result.stderr


def test_codec_and_imu_import_without_bag_libraries():
    modules = [name for name in all_modules() if name.startswith(('npts_ros.msgs',
                                                                   'npts_ros.imu'))]
    assert 'npts_ros.msgs.topics' in modules and 'npts_ros.imu.samples' in modules
    result = import_blocked(modules, BAG_PACKAGES + ROS_PACKAGES)
    assert result.returncode == 0, result.stderr


def test_node_imports_without_bag_libraries():
    pytest.importorskip('rclpy')
    result = import_blocked(['npts_ros.node.estimator_node', 'npts_ros.node.messages'],
                            BAG_PACKAGES)
    assert result.returncode == 0, result.stderr
