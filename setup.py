"""ament_python package definition for npts_ros."""

from glob import glob

from setuptools import find_packages, setup

package_name = 'npts_ros'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'test.*', 'bench']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.yaml') + glob('config/*.json')),
        ('share/' + package_name + '/bags', glob('bags/*.md')),
        ('share/' + package_name + '/bags/arterial_b70', glob('bags/arterial_b70/*')),
        # What `ros2 run npts_ros <tool>` finds (lib/<package>/<executable>); kept off the
        # PATH of a virtual environment, where the single `npts` command serves instead.
        ('lib/' + package_name, sorted(glob('scripts/*'))),
    ],
    python_requires='>=3.10',
    install_requires=[
        'setuptools',
        'numpy>=1.24',
        'scipy>=1.10',
        'pyyaml>=6',
        'rosbags>=0.10',
        'mcap>=1.1',
        'matplotlib>=3.7',
        'tqdm>=4.60',
        'dask>=2024.1',
        'distributed>=2024.1',
        'pyarrow>=14',
    ],
    extras_require={
        'ros': [
            'ros-jazzy-rclpy[fastrtps]',
            'ros-jazzy-sensor-msgs',
            'ros-jazzy-geometry-msgs',
            'ros-jazzy-std-msgs',
            'ros-jazzy-diagnostic-msgs',
        ],
        'test': ['pytest', 'mcap-ros2-support', 'colcon-core', 'colcon-ros', 'psutil'],
    },
    zip_safe=True,
    maintainer='npts_ros maintainers',
    maintainer_email='npts-ros@example.org',
    description='NPTS pitch-plane vibration estimator for neonatal transport (ROS 2 Jazzy).',
    license='Apache-2.0',
    entry_points={
        'console_scripts': ['npts = npts_ros.cli:main'],
    },
)
