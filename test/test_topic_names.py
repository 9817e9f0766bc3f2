"""
Topic names checked without rclpy (npts_ros.msgs.topics.topic_name_problem) against rclpy's
own rules: rcl's validation of the name as given, its expansion for a node, and rmw's
validation of the fully qualified result (issue 25, item 9).
"""

from __future__ import annotations

import random

import pytest

from npts_ros.msgs.topics import MAX_TOPIC_NAME_LENGTH, topic_name_problem

CASES = ['floor/imu', '/floor/imu', 'bad//name', '/bad//topic', 'floor/imu/', '/', '',
         '7imu', 'imu/7th', 'imu_7', '~/imu', '~imu', 'a~b', 'imu-data', 'imu.data',
         'imu data', '{node}/imu', '{node', 'node}', '{no/de}', '{7n}', 'ümu', 'a' * 300,
         'a' * (MAX_TOPIC_NAME_LENGTH - 1), '_imu', 'IMU/Data_2']


def _rclpy_accepts(name: str) -> bool:
    rclpy = pytest.importorskip('rclpy')
    from rclpy.expand_topic_name import expand_topic_name
    from rclpy.validate_full_topic_name import validate_full_topic_name
    from rclpy.validate_topic_name import validate_topic_name
    try:
        validate_topic_name(name)
        validate_full_topic_name(expand_topic_name(name, 'estimator', '/'))
    except (rclpy.exceptions.InvalidTopicNameException, ValueError):
        return False
    return True


@pytest.mark.parametrize('name', CASES)
def test_topic_names_are_judged_as_rclpy_judges_them(name):
    problem = topic_name_problem(name)
    assert (problem is None) == _rclpy_accepts(name), (name, problem)
    if problem is not None:
        assert '\n' not in problem


def test_random_names_are_judged_as_rclpy_judges_them():
    rng = random.Random(9)
    for _ in range(3000):
        name = ''.join(rng.choice('ab_/~7-. ') for _ in range(rng.randint(0, 8)))
        assert (topic_name_problem(name) is None) == _rclpy_accepts(name), name
