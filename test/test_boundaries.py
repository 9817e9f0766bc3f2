"""The numerical core imports without rclpy or any ROS message package (STYLE.md rule 1)."""

import pkgutil
import subprocess
import sys

import npts_ros

ROS_ONLY = {'npts_ros.node', 'npts_ros.tools.live'}


def test_core_modules_import_with_rclpy_unavailable():
    modules = sorted(info.name for info in pkgutil.walk_packages(npts_ros.__path__, 'npts_ros.')
                     if not info.name.startswith(tuple(ROS_ONLY)) and info.name != 'npts_ros.__main__')
    assert 'npts_ros.physics.model' in modules and 'npts_ros.physics.stepper' in modules
    blocker = ('import sys\n'
               'for name in ("rclpy", "sensor_msgs", "geometry_msgs", "std_msgs", '
               '"diagnostic_msgs", "rosgraph_msgs", "builtin_interfaces"):\n'
               '    sys.modules[name] = None\n'
               'import importlib\n'
               f'for name in {modules!r}:\n'
               '    importlib.import_module(name)\n')
    result = subprocess.run([sys.executable, '-c', blocker], capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
