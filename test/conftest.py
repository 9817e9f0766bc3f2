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


@pytest.fixture(scope='session')
def fleet_batch(tmp_path_factory):
    """The fleet test archive, and one batch over it on a 2-worker local cluster (built once).

    Returns (archive, OUT, rows by name, the batch's printed output).
    """
    import contextlib
    import io

    from fleet_archive import build_archive, write_metadata
    from npts_ros.cli import main
    from npts_ros.fleet.table import read_table

    root = tmp_path_factory.mktemp('fleet')
    archive = build_archive(root)
    metadata = write_metadata(root / 'metadata.csv')
    out = root / 'out'
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        status = main(['batch', str(archive), '-o', str(out), '--workers', '2', '--quiet',
                       '--metadata', str(metadata)])
    assert status == 0, printed.getvalue()
    rows = {row['name']: row for row in read_table(out / 'transports.parquet')}
    return archive, out, rows, printed.getvalue()
