"""`tli_experiment --param NODE.NAME:=VALUE`: parsed as ROS does, checked before any round,
applied over the experiment's own parameters, and refused by the graph when nobody reads it."""

import argparse

import pytest
from tli_bringup.experiments.runner import check_params, main, parse_param
from tli_bringup.graph import compose
from tli_bringup.graph_config import GraphConfig, node_parameters


def test_a_param_is_node_name_and_a_yaml_value():
    assert parse_param('thinking_node.category_extensions:=2') == \
        ('thinking_node', 'category_extensions', 2)
    assert parse_param('learning_node.novelty_class_scales:=false') == \
        ('learning_node', 'novelty_class_scales', False)
    assert parse_param('thinking_node.control_sources:=[a, b]') == \
        ('thinking_node', 'control_sources', ['a', 'b'])
    for bad in ('thinking_node.category_extensions=2', 'category_extensions:=2',
                '.x:=1', 'thinking_node.:=1', 'thinking_node.x:=[1'):
        with pytest.raises(argparse.ArgumentTypeError):
            parse_param(bad)


def test_unknown_nodes_parameters_and_wrong_types_are_refused_before_any_round(tmp_path,
                                                                             capsys):
    assert check_params({'thinking_node': {'category_extensions': 2},
                         'learning_node': {'novelty_class_scales': False}}) == ''
    assert 'no node' in check_params({'thinking': {'seed': 1}})
    assert "no parameter(s) ['category_extension']" in \
        check_params({'thinking_node': {'category_extension': 2}})
    assert 'is a int' in check_params({'thinking_node': {'category_extensions': 2.5}})
    assert 'is a bool' in check_params({'learning_node': {'novelty_class_scales': 1}})
    with pytest.raises(SystemExit):
        main(['thinking_adaptation', '--rounds', '1', '--output', str(tmp_path),
              '-p', 'thinking_node.category_extension:=2'])
    assert 'category_extension' in capsys.readouterr().err
    assert not any(tmp_path.iterdir())     # nothing ran


def test_the_run_parameters_win_and_a_node_the_graph_lacks_is_an_error():
    config = GraphConfig(scenario='output_adaptation',
                         params={'thinking_node': {'category_extensions': 2, 'seed': 9}})
    params = node_parameters(config)
    assert params['thinking_node']['category_extensions'] == 2
    assert params['thinking_node']['seed'] == 9           # over the run's own seed
    with pytest.raises(ValueError, match="no node 'routine_node'"):
        node_parameters(GraphConfig(scenario='output_adaptation',
                                    params={'routine_node': {'seed': 1}}))


def test_compose_refuses_a_parameter_the_node_does_not_declare(ros_graph):
    with pytest.raises(ValueError, match=r"memory_node has no parameter\(s\) \['stor'\]"):
        compose(ros_graph.context, ros_graph.executor, {'memory_node': {'stor': 'x'}})
    nodes = compose(ros_graph.context, ros_graph.executor,
                    {'memory_node': {'use_sim_time': True}})
    assert nodes[0].get_parameter('use_sim_time').value is True
    for node in nodes:
        ros_graph.executor.remove_node(node)
        node.destroy_node()
