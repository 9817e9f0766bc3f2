"""The bundled sample bag is exactly what bags/README.md says made it."""

import subprocess
import sys
from pathlib import Path

import numpy as np

from npts_ros.bag.reader import BagReader

BAG = Path(__file__).resolve().parents[1] / 'bags' / 'arterial_b70'
COMMAND = ['synth', '--duration', '60', '--rate', '400', '--road-class', 'B', '--speed-kmh',
           '70', '--seed', '2026', '--with-measured', '--brake', '30', '8', '-15']


def test_sample_bag_is_reproducible_from_its_readme(tmp_path):
    readme = (BAG.parent / 'README.md').read_text().replace('\\\n        ', '')
    assert 'synth -o bags/arterial_b70 ' + ' '.join(COMMAND[1:]) in readme
    out = tmp_path / 'again'
    subprocess.run([sys.executable, '-m', 'npts_ros', *COMMAND[:1], '-o', str(out),
                    *COMMAND[1:]], check=True, capture_output=True, timeout=300)
    topics = ['floor/imu', 'npts/imu', 'neonate/imu']
    with BagReader(BAG) as shipped, BagReader(out) as made:
        a, b = shipped.read_imu_topics(topics), made.read_imu_topics(topics)
    for topic in a:
        assert len(a[topic]) == 24000
        np.testing.assert_array_equal(a[topic].header_stamp_ns, b[topic].header_stamp_ns)
        np.testing.assert_array_equal(a[topic].linear_acceleration, b[topic].linear_acceleration)
        np.testing.assert_array_equal(a[topic].angular_velocity, b[topic].angular_velocity)
