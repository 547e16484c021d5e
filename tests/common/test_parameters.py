"""One parameter table declares a node's parameters: read-only unless dynamic, ranges as ROS
descriptors, choices and checks validated when set, old names still working with a warning."""

import pytest
import rclpy
from rclpy.context import Context
from rclpy.parameter import Parameter

from tli_common.parameters import Param, ParameterTable

TABLE = ParameterTable((
    Param('seed', 0, 'seed of every random choice'),
    Param('batch', 40, 'episodes per plan', low=0),
    Param('alpha', 0.05, 'significance', low=1e-6, high=0.5, dynamic=True),
    Param('features', (), 'active features (unset: none)', array=True),
    Param('names', ('a', 'b'), 'names', array=True),
    Param('mode', 'fast', 'how', choices=('fast', 'slow'), dynamic=True),
    Param('verify.repeats', 5, 'repeated splits', low=1, dynamic=True,
          renamed_from=('verify_repeats',)),
))


def _node(overrides=()):
    context = Context()
    rclpy.init(context=context)
    node = rclpy.create_node('param_table_node', context=context,
                             parameter_overrides=list(overrides))
    return node, context


@pytest.fixture
def node():
    node, context = _node([Parameter('batch', value=7)])
    try:
        yield node
    finally:
        node.destroy_node()
        context.try_shutdown()


def test_the_table_declares_every_parameter_with_its_descriptor(node):
    assert TABLE.declare(node) == {'seed': 0, 'batch': 7, 'alpha': 0.05, 'features': (),
                                   'names': ('a', 'b'), 'mode': 'fast', 'verify.repeats': 5}
    batch = node.describe_parameter('batch')
    assert batch.read_only
    assert batch.description == 'episodes per plan (read-only: set at start)'
    assert (batch.integer_range[0].from_value, batch.integer_range[0].to_value) == (0, 100_000)
    alpha = node.describe_parameter('alpha')
    assert not alpha.read_only
    assert alpha.floating_point_range[0].from_value == pytest.approx(1e-6)
    assert alpha.floating_point_range[0].to_value == pytest.approx(0.5)
    assert 'one of fast, slow' in node.describe_parameter('mode').description


def test_set_at_run_time_is_validated_and_applied(node):
    TABLE.declare(node)
    applied = []
    TABLE.on_change(node, applied.append,
                    check=lambda v: 'alpha too high for slow' if v['mode'] == 'slow'
                    and v['alpha'] > 0.1 else '')
    assert not node.set_parameters([Parameter('seed', value=3)])[0].successful   # read-only
    assert not node.set_parameters([Parameter('alpha', value=0.9)])[0].successful  # range
    refused = node.set_parameters([Parameter('mode', value='medium')])[0]
    assert not refused.successful and 'one of' in refused.reason
    assert node.set_parameters([Parameter('alpha', value=0.2)])[0].successful
    refused = node.set_parameters([Parameter('mode', value='slow')])[0]
    assert not refused.successful and refused.reason == 'alpha too high for slow'
    assert node.set_parameters([Parameter('alpha', value=0.01)])[0].successful
    assert applied == [{'alpha': pytest.approx(0.2)}, {'alpha': pytest.approx(0.01)}]
    assert TABLE.values(node)['mode'] == 'fast'


def test_an_old_name_still_works_at_start_and_at_run_time():
    node, context = _node([Parameter('verify_repeats', value=9)])
    try:
        assert TABLE.declare(node)['verify.repeats'] == 9
        applied = []
        TABLE.on_change(node, applied.append)
        assert node.set_parameters([Parameter('verify_repeats', value=4)])[0].successful
        assert TABLE.values(node)['verify.repeats'] == 4
        assert applied == [{'verify.repeats': 4}]
    finally:
        node.destroy_node()
        context.try_shutdown()


def test_a_bad_value_at_start_and_a_range_on_a_non_number_are_errors():
    node, context = _node([Parameter('mode', value='medium')])
    try:
        with pytest.raises(ValueError, match='mode must be one of'):
            TABLE.declare(node)
    finally:
        node.destroy_node()
        context.try_shutdown()
    with pytest.raises(TypeError, match="'name'"):
        Param('name', 'x', 'a name', low=0).descriptor()
