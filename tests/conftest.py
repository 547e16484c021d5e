"""Test-wide setup: DDS stays on loopback and every test run gets its own ROS domain."""

import os
import pathlib
import sys

os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
if 'TLI_TEST_DOMAIN_ID' in os.environ:
    os.environ['ROS_DOMAIN_ID'] = os.environ['TLI_TEST_DOMAIN_ID']
else:
    # Distinct per test run (process), inside the range Fast DDS accepts.
    os.environ['ROS_DOMAIN_ID'] = str(120 + os.getpid() % 100)

sys.path.insert(0, str(pathlib.Path(__file__).parent))

import pytest  # noqa: E402

from rosgraph import RosGraph  # noqa: E402


@pytest.fixture
def ros_graph():
    """A fresh rclpy context with a single-threaded executor; nodes are destroyed afterwards."""
    graph = RosGraph()
    try:
        yield graph
    finally:
        graph.close()
