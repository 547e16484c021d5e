"""Fuzzed interfaces (hypothesis): generated messages for every topic, service and action of
the simulated graph (separate processes); no node crashes, good records still get through.
The long run is `scripts/fuzz_graph.py --n 10000`."""

import importlib
import os

from hypothesis import given, HealthCheck, settings, strategies as st
from rclpy.serialization import serialize_message

from tli_bringup.fuzz import fuzz_graph, message_strategy

TYPES = sorted(
    f'{pkg}/{kind}/{name}'
    for pkg, kind in (('tli_msgs', 'msg'), ('sensor_msgs', 'msg'), ('geometry_msgs', 'msg'))
    for name in (['Image', 'CameraInfo'] if pkg == 'sensor_msgs' else
                 ['WrenchStamped'] if pkg == 'geometry_msgs' else
                 [n for n in dir(importlib.import_module('tli_msgs.msg'))
                  if n[0].isupper() and not n.startswith('Metaclass')]))


def _cls(name):
    pkg, kind, cls = name.split('/')
    return getattr(importlib.import_module(f'{pkg}.{kind}'), cls)


@settings(max_examples=60, deadline=None, suppress_health_check=list(HealthCheck))
@given(st.sampled_from(TYPES).flatmap(lambda t: st.tuples(st.just(t),
                                                         message_strategy(_cls(t)))))
def test_every_generated_message_is_a_valid_message_of_its_type(example):
    """What the fuzzer sends is always sendable: the malformation is in the content."""
    name, msg = example
    assert isinstance(msg, _cls(name))
    assert serialize_message(msg)


def test_a_fuzzed_graph_keeps_running_and_loses_no_good_record(tmp_path):
    domain = (int(os.environ['ROS_DOMAIN_ID']) + 2) % 230
    report = fuzz_graph(150, seed=7, workdir=tmp_path, domain=domain)
    assert report.endpoints >= 20                 # topics, services and actions of the graph
    assert sum(report.calls.values()) == 150
    assert set(report.calls) == {'topic', 'service', 'action'}
    assert report.crashed == [], report.crashed
    assert report.good_lost == 0
    assert report.rejections_logged > 0           # the bad ones were refused, and said so
    assert not report.client_errors
