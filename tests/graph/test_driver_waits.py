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


def test_a_wait_on_a_missing_service_is_said_with_its_likely_cause(ros_graph, capfd,
                                                                     monkeypatch):
    from std_srvs.srv import Trigger

    from tli_common import ros_async
    monkeypatch.setattr(ros_async, 'SAY_AFTER', 0.3)
    driver, _ = _client(ros_graph)
    client = driver.create_client(Trigger, 'tli_test/nobody_serves')
    with pytest.raises(DriverError, match='no node on the graph serves it'):
        driver.call(client, Trigger.Request(), timeout=1.0)
    said = capfd.readouterr().err
    assert 'waiting 0 s for service tli_test/nobody_serves: no node on the graph serves it' \
        in said or 'waiting 1 s for service tli_test/nobody_serves' in said, said
    assert 'ROS_DOMAIN_ID' in said and 'ROS_AUTOMATIC_DISCOVERY_RANGE' in said


def test_a_silent_server_is_named_and_a_read_is_sent_again(ros_graph, capfd, monkeypatch):
    """A server that drops the first request (as a lossy link or a cut does): a read is sent
    again and answered; the wait is said naming the node that serves it."""
    from std_srvs.srv import Trigger

    from tli_common import ros_async
    monkeypatch.setattr(ros_async, 'SAY_AFTER', 0.3)
    from rclpy.task import Future

    host = ros_graph.node('silent_host')
    asked = []
    never = Future()

    async def serve(request, response):
        asked.append(1)
        if len(asked) == 1:
            await never      # no answer ever (a lost request, as far as the caller sees)
        response.success = True
        return response
    from rclpy.callback_groups import ReentrantCallbackGroup
    host.create_service(Trigger, 'tli_test/silent', serve,
                        callback_group=ReentrantCallbackGroup())
    driver, _ = _client(ros_graph)
    client = driver.create_client(Trigger, 'tli_test/silent')
    assert ros_graph.spin_until(client.service_is_ready, 20.0)
    answer = driver.call(client, Trigger.Request(), timeout=10.0, repeat_after=1.0)
    assert answer.success and len(asked) == 2
    said = capfd.readouterr().err
    assert '/silent_host is matched but has not answered' in said, said
    with pytest.raises(DriverError, match='silent_host is matched but has not answered'):
        asked.clear()
        driver.call(client, Trigger.Request(), timeout=0.8)   # not a read: sent once
    assert len(asked) == 1


def test_a_refusal_is_an_answer_not_a_reason_to_ask_again(ros_graph):
    from std_srvs.srv import Trigger

    host = ros_graph.node('refusing_host')
    asked = []

    def serve(request, response):
        asked.append(1)
        response.success, response.message = False, 'refused: no'
        return response
    host.create_service(Trigger, 'tli_test/refusing', serve)
    driver, _ = _client(ros_graph)
    client = driver.create_client(Trigger, 'tli_test/refusing')
    assert ros_graph.spin_until(client.service_is_ready, 20.0)
    with pytest.raises(DriverError, match='refused: no'):
        driver.call(client, Trigger.Request(), timeout=10.0, repeat_after=0.5)
    assert len(asked) == 1
