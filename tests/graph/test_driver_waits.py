"""The driver's wait for an action server: what the graph shows when rcl's check says no."""

import pytest
from rclpy.action import ActionClient, ActionServer
from tli_msgs.action import Adapt

from tli_bringup.driver import DriverError, GraphDriver

ACTION = 'tli_test/adapt'


def _client(ros_graph) -> tuple[GraphDriver, ActionClient]:
    driver = GraphDriver('tli_test_driver', context=ros_graph.context,
                         spin_once=lambda t: ros_graph.executor.spin_once(timeout_sec=t))
    ros_graph.executor.add_node(driver)
    ros_graph.nodes.append(driver)
    return driver, ActionClient(driver, Adapt, ACTION)


def test_a_missing_action_server_is_named_part_by_part(ros_graph):
    driver, client = _client(ros_graph)
    with pytest.raises(DriverError, match='send_goal: 0 server') as err:
        driver.wait_for_action_server(client, 'the test server', timeout=0.5)
    assert 'status: 0 publisher' in str(err.value)


def test_a_server_the_graph_shows_gets_the_goal_though_rcl_says_no(ros_graph, capfd):
    def execute(goal):
        goal.succeed()
        return Adapt.Result(success=True)

    ActionServer(ros_graph.node('server_host'), Adapt, ACTION, execute)
    driver, client = _client(ros_graph)
    assert ros_graph.spin_until(client.server_is_ready, 20.0)
    assert driver.action_endpoints(client)[0]
    client.server_is_ready = lambda: False       # rcl's domain-wide count check disagrees
    driver.wait_for_action_server(client, 'the test server', timeout=0.3)
    assert 'not ready by the rcl check' in capfd.readouterr().err
    sent = client.send_goal_async(Adapt.Goal())
    assert ros_graph.spin_until(sent.done, 10.0) and sent.result().accepted
