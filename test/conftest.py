"""pytest fixtures: a ROS loop of node processes per test (see ros_harness.py)."""
from __future__ import annotations

import os

import pytest

# Every process of the suite keeps DDS discovery on this machine.
os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')


@pytest.fixture
def ros_loop(tmp_path):
    from ros_harness import RosLoop
    loop = RosLoop(tmp_path / 'logs')
    yield loop
    loop.close()
