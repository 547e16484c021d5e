"""One parameter table declares a node's parameters: read-only unless dynamic, ranges as ROS
descriptors, an unset string array read as an empty tuple."""

import pytest
import rclpy
from rclpy.context import Context
from rclpy.parameter import Parameter

from tli_common.parameters import declare, Param, values

TABLE = (
    Param('seed', 0, 'seed of every random choice'),
    Param('batch', 40, 'episodes per plan', low=0),
    Param('alpha', 0.05, 'significance', low=1e-6, high=0.5, dynamic=True),
    Param('features', (), 'active features (unset: none)', array=True),
    Param('names', ('a', 'b'), 'names', array=True),
)


@pytest.fixture
def node():
    context = Context()
    rclpy.init(context=context)
    node = rclpy.create_node('param_table_node', context=context,
                             parameter_overrides=[Parameter('batch', value=7)])
    try:
        yield node
    finally:
        node.destroy_node()
        context.try_shutdown()


def test_the_table_declares_every_parameter_with_its_descriptor(node):
    declare(node, TABLE)
    assert values(node, TABLE) == {'seed': 0, 'batch': 7, 'alpha': 0.05, 'features': (),
                                   'names': ('a', 'b')}
    batch = node.describe_parameter('batch')
    assert batch.read_only and batch.description == 'episodes per plan'
    assert (batch.integer_range[0].from_value, batch.integer_range[0].to_value) == (0, 100_000)
    alpha = node.describe_parameter('alpha')
    assert not alpha.read_only
    assert alpha.floating_point_range[0].from_value == pytest.approx(1e-6)
    assert alpha.floating_point_range[0].to_value == pytest.approx(0.5)


def test_read_only_parameters_are_refused_and_ranges_hold(node):
    declare(node, TABLE)
    assert not node.set_parameters([Parameter('seed', value=3)])[0].successful
    assert not node.set_parameters([Parameter('alpha', value=0.9)])[0].successful
    assert node.set_parameters([Parameter('alpha', value=0.01)])[0].successful
    assert values(node, TABLE)['alpha'] == pytest.approx(0.01)


def test_a_range_on_a_non_number_is_a_configuration_error():
    with pytest.raises(TypeError, match="'name'"):
        Param('name', 'x', 'a name', low=0).descriptor()
