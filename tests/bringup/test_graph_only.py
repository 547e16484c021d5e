"""`tli_graph --only`: one host's share of the graph, with the parameters the whole graph gives."""

import subprocess

import pytest

from tli_bringup.graph import executable
from tli_bringup.graph_config import GraphConfig, node_parameters, only_nodes


def test_only_keeps_the_named_nodes_with_the_whole_graphs_parameters():
    whole = node_parameters(GraphConfig(scenario='feature_adaptation', seed=4, bag='/tmp/b'))
    part = only_nodes(whole, 'sim_node, thinking_node,recorder_node')
    assert set(part) == {'sim_node', 'thinking_node', 'recorder_node'}
    for name, values in part.items():
        assert values == whole[name]
    assert part['thinking_node']['seed'] == 4


def test_only_names_what_the_graph_does_not_run():
    whole = node_parameters(GraphConfig(scenario='feature_adaptation'))
    with pytest.raises(ValueError, match=r'no recorder_node \(it records with --bag\); it '
                                         r'runs learning_node, memory_node'):
        only_nodes(whole, 'memory_node,recorder_node')
    with pytest.raises(ValueError, match='names no node'):
        only_nodes(whole, ' , ')


def test_tli_graph_refuses_an_unknown_node_before_starting_any():
    done = subprocess.run([str(executable('tli_bringup', 'tli_graph')), '--only', 'mem_node'],
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 2
    assert 'this graph runs no mem_node; it runs' in done.stderr
    assert 'started' not in done.stdout
