"""The graph driver's service helpers: answers in request order, a bounded number in flight."""

import pytest
from std_srvs.srv import SetBool

from tli_bringup.driver import DriverError, GraphDriver


def _driver(ros_graph) -> GraphDriver:
    driver = GraphDriver('call_many_driver', context=ros_graph.context,
                         spin_once=lambda t: ros_graph.executor.spin_once(timeout_sec=t))
    ros_graph.executor.add_node(driver)
    ros_graph.nodes.append(driver)
    return driver


def test_call_many_answers_in_order_with_a_bounded_window(ros_graph):
    server = ros_graph.node('call_many_server')
    in_flight, seen = [0], []

    def answer(request, response):
        seen.append(len(seen))
        response.success = True
        response.message = 'yes' if request.data else 'no'
        return response

    server.create_service(SetBool, '/call_many_test', answer)
    driver = _driver(ros_graph)
    client = driver.create_client(SetBool, '/call_many_test')
    pattern = [i % 3 == 0 for i in range(25)]
    sent = []
    original = client.call_async

    def counting(request):
        in_flight[0] = max(in_flight[0], sum(not f.done() for f in sent) + 1)
        future = original(request)
        sent.append(future)
        return future

    client.call_async = counting
    answers = driver.call_many(client, [SetBool.Request(data=d) for d in pattern], window=4)
    assert [a.message for a in answers] == ['yes' if d else 'no' for d in pattern]
    assert len(seen) == 25
    assert 1 < in_flight[0] <= 4      # requests overlap, never more than the window
    assert driver.call_many(client, []) == []


def test_call_many_raises_on_a_failed_answer(ros_graph):
    server = ros_graph.node('call_many_refuser')

    def answer(request, response):
        response.success = bool(request.data)
        response.message = 'refused'
        return response

    server.create_service(SetBool, '/call_many_refused', answer)
    driver = _driver(ros_graph)
    client = driver.create_client(SetBool, '/call_many_refused')
    with pytest.raises(DriverError, match='/call_many_refused: refused'):
        driver.call_many(client, [SetBool.Request(data=True), SetBool.Request(data=False)])
