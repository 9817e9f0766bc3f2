"""The bundled 3-D sample bag is exactly what bags/README.md says made it."""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from npts_ros.bag.reader import BagReader

BAG = Path(__file__).resolve().parents[1] / 'bags' / 'corner_pothole_b30'
COMMAND = ['synth', '--duration', '20', '--rate', '400', '--road-class', 'B', '--speed-kmh',
           '30', '--seed', '2026', '--with-measured', '--corner', '3', '10', '25',
           '--pothole', '0.04', '0.6', '15', 'right']


def test_3d_sample_bag_is_reproducible_from_its_readme(tmp_path):
    readme = (BAG.parent / 'README.md').read_text().replace('\\\n        ', '')
    assert 'synth -o bags/corner_pothole_b30 ' + ' '.join(COMMAND[1:]) in readme
    makefile = (BAG.parents[1] / 'Makefile').read_text().replace('\\\n\t\t', '')
    assert 'synth -o bags/corner_pothole_b30 ' + ' '.join(COMMAND[1:]) in makefile
    assert sum(f.stat().st_size for f in BAG.iterdir()) < 2e6
    out = tmp_path / 'again'
    subprocess.run([sys.executable, '-m', 'npts_ros', *COMMAND[:1], '-o', str(out),
                    *COMMAND[1:]], check=True, capture_output=True, timeout=300)
    topics = ['floor/imu', 'npts/imu', 'neonate/imu']
    with BagReader(BAG) as shipped, BagReader(out) as made:
        a, b = shipped.read_imu_topics(topics), made.read_imu_topics(topics)
    assert len(a) == 3
    for topic in a:
        assert len(a[topic]) == 8000
        np.testing.assert_array_equal(a[topic].header_stamp_ns, b[topic].header_stamp_ns)
        np.testing.assert_array_equal(a[topic].linear_acceleration, b[topic].linear_acceleration)
        np.testing.assert_array_equal(a[topic].angular_velocity, b[topic].angular_velocity)
    floor = a[[t for t in a if 'floor' in t][0]]
    turn = slice(7 * 400, 11 * 400)               # the steady part of the left turn
    lateral = (30 / 3.6) ** 2 / 25
    assert np.mean(floor.linear_acceleration[turn, 1]) > lateral   # plus g sin(roll)
    assert np.mean(floor.angular_velocity[turn, 2]) == pytest.approx(30 / 3.6 / 25, rel=0.02)
