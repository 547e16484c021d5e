"""Test-wide setup: DDS stays on loopback and every test run gets its own ROS domain."""

import os
import pathlib
import sys

# Tests that start processes of their own (experiment workers, a second graph) put them on the
# next few domains up, so each pytest-xdist worker (gw0, gw1, ...) gets a block of ten.
_WORKER_DOMAINS = 10
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
if 'TLI_TEST_DOMAIN_ID' in os.environ:
    _base = int(os.environ['TLI_TEST_DOMAIN_ID'])
elif 'PYTEST_XDIST_TESTRUNUID' in os.environ:
    # One base for the whole run (its workers share the run id), distinct between runs.
    _base = 120 + int(os.environ['PYTEST_XDIST_TESTRUNUID'][:8], 16) % 60
else:
    # Distinct per test run (process), inside the range Fast DDS accepts.
    _base = 120 + os.getpid() % 100
_worker = os.environ.get('PYTEST_XDIST_WORKER', 'gw0')
_index = int(_worker[2:]) if _worker.startswith('gw') and _worker[2:].isdigit() else 0
os.environ['ROS_DOMAIN_ID'] = str((_base + _WORKER_DOMAINS * _index) % 230)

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
