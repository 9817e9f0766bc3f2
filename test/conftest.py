"""Shared pytest fixtures; every ROS process a test starts stays on loopback."""

import os
import random

import pytest

# Set before anything imports rclpy: discovery on loopback only, a domain per test run.
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.setdefault('ROS_DOMAIN_ID', str(random.Random(os.getpid()).randint(100, 200)))


@pytest.fixture
def paper_params():
    """The paper's parameters (Tables I and III)."""
    from npts_ros.physics.params import PAPER_PARAMETERS
    return PAPER_PARAMETERS
