"""Thinking is never told the answer, checked on what it sends: in an open world with the
shipped anomalies and a new kind that looks like a known one, every request thinking sends is
recorded; none of its requests to the world names an object or an anomaly (it may ask for new
episodes and for other views of episodes it was given), and it calls no service that knows the
world's truth."""

from __future__ import annotations

import types

from tli_bringup.graph import composed_graph
from tli_bringup.graph_config import GraphConfig
from tli_common import ros_async
from tli_sim.scenario import load_scenario
from tli_thinking import ros_port

SCENARIO = 'output_adaptation_lookalike'
# the services thinking may call: memory, learning, the world's episodes, routine proposals
ALLOWED = {'Recall', 'Learn', 'Recognize', 'PlaceObject', 'ProposeRoutine'}


def test_thinking_asks_the_world_for_no_object_and_no_anomaly(monkeypatch):
    sent: list[tuple[str, object]] = []
    issued: set[str] = set()     # episodes the world presented at thinking's request

    async def recorded(node, client, request, *args, **kwargs):
        sent.append((client.srv_type.__name__, request))
        response = await ros_async.call(node, client, request, *args, **kwargs)
        if client.srv_type.__name__ == 'PlaceObject' and response.success:
            issued.add(response.episode_id)
        return response

    spy = types.SimpleNamespace(**{n: getattr(ros_async, n) for n in dir(ros_async)
                                   if not n.startswith('__')})
    spy.call = recorded
    monkeypatch.setattr(ros_port, 'ros_async', spy)

    world = load_scenario(SCENARIO)
    given: set[str] = set()
    with composed_graph(GraphConfig(scenario=SCENARIO, seed=1003, lean=True),
                        quiet=True) as driver:
        driver.wait_for_graph()
        train = driver.present(world.protocol.train_per_round, labelled=True)
        driver.wait_in_memory(train, labelled=True)
        driver.adapt()
        stream = driver.present(world.protocol.evidence_batch, labelled=False)
        driver.wait_in_memory(stream, labelled=False)
        driver.adapt()
        given = set(train) | set(stream)

    kinds = {kind for kind, _ in sent}
    assert kinds <= ALLOWED, f'thinking called {sorted(kinds - ALLOWED)}'
    places = [request for kind, request in sent if kind == 'PlaceObject']
    assert places, 'thinking collected no evidence from the world: nothing was checked'
    assert any(p.revisit_episode_id for p in places) and any(
        not p.revisit_episode_id for p in places), 'expected new episodes and other views'
    for request in places:
        assert request.object_name == '', f'thinking asked for {request.object_name!r}'
        assert request.anomaly == '', f'thinking asked for the anomaly {request.anomaly!r}'
    # another view is asked of an episode the world presented, never of a made-up one
    revisits = {p.revisit_episode_id for p in places if p.revisit_episode_id}
    assert revisits <= given | issued, f'other views of {sorted(revisits - given - issued)}'
