"""The README's "Use it on your robot" flow, with the nodes and parameters robot.launch.py gives.

robot.launch.py is expanded (with the launch stand-in) in namespace robot1; its nodes are
created with exactly the parameters and remappings it names. Our simulator stands in for the
user's robot: it only sets up scenes and publishes the camera (its Episode topic is ignored,
perception's `episode_source` is `service`). As the README says: capture an episode per scene
(`tli/perception/capture`), publish its label (`tli/feedback/label`), then `Adapt`: the robot
adopts the world's useful feature from the episodes memory holds, and `tli/recognition` streams
what it makes of a new episode with the new model.
"""

import re

import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from std_srvs.srv import Trigger
from tli_msgs.msg import LabelFeedback, Recognition
from tli_msgs.srv import PlaceObject

from launch_standin import expand, fake_launch, LAUNCH, load
from tli_bringup.driver import WorldDriver
from tli_bringup.graph import destroy, node_classes
from tli_common import topics
from tli_common.qos import EVENT_QOS
from tli_sim.scenario import load_scenario
from tli_sim.sim_node import SimNode

EPISODES = 40


def _robot_nodes(context):
    with fake_launch():
        launched = expand(load(LAUNCH / 'robot.launch.py'),
                          {'namespace': 'robot1', 'initial_features': '[shape, size]'})
    nodes = []
    for namespace, spec in launched:
        assert namespace == 'robot1'
        params = [Parameter(k, value=v) for entry in spec.parameters if isinstance(entry, dict)
                  for k, v in entry.items()]
        remaps = [a for old, new in spec.remappings for a in ('-r', f'{old}:={new}')]
        nodes.append(node_classes()[spec.name](
            context=context, parameter_overrides=params,
            **({'cli_args': ['--ros-args', *remaps]} if remaps else {})))
    return nodes


def test_capture_label_adapt_and_recognise_as_the_readme_says(capfd):
    world = load_scenario('feature_adaptation')
    context = Context()
    rclpy.init(context=context, args=['--ros-args', '-r', '__ns:=/robot1'])
    executor = SingleThreadedExecutor(context=context)
    nodes = _robot_nodes(context)
    assert {n.get_name() for n in nodes} == {'perception_node', 'memory_node', 'learning_node',
                                             'recognition_node', 'thinking_node'}
    assert all(n.get_namespace() == '/robot1' for n in nodes)
    camera = SimNode(context=context, parameter_overrides=[Parameter('seed', value=5)])
    driver = WorldDriver(spin_once=lambda t: executor.spin_once(timeout_sec=t), context=context)
    nodes += [camera, driver]
    for node in nodes:
        executor.add_node(node)
    recognitions: list[Recognition] = []
    driver.create_subscription(Recognition, topics.RECOGNITIONS, recognitions.append, EVENT_QOS)
    capture = driver.create_client(Trigger, topics.CAPTURE)
    scene = driver.create_client(PlaceObject, topics.PLACE_OBJECT)
    labels = driver.create_publisher(LabelFeedback, topics.LABELS, EVENT_QOS)
    try:
        driver.wait_for_subscribers([(topics.COLOR_IMAGE, 1), (topics.LABELS, 1)], 30.0)
        driver.settle()

        def episode() -> tuple[str, str]:
            """One capture: (perception's episode id, the world's episode id)."""
            driver.spin_until(capture.service_is_ready, 30.0, 'the capture service')
            answer = capture.call_async(Trigger.Request())
            driver.settle(0.1)                      # the call waits for the next frame set
            placed = driver.call(scene, PlaceObject.Request(provide_label=False))
            driver.spin_until(answer.done, 30.0, 'the capture answer')
            assert answer.result().success, answer.result().message
            return answer.result().message, placed.episode_id

        captured = []
        for _ in range(EPISODES):
            ours, theirs = episode()
            assert ours.startswith('stamp-')
            category = driver.truth([theirs])[0]      # the teacher knows what it put there
            labels.publish(LabelFeedback(episode_id=ours, label=category))
            captured.append(ours)
        driver.wait_in_memory(captured, labelled=True, timeout=60.0)

        result = driver.adapt(max_cycles=4)
        final = driver.objects[-1]
        added = set(final.input_features) - {'shape', 'size'}
        assert added and added <= set(world.evaluation.useful_features), added
        assert result.accepted_updates == len(added)

        ours, _ = episode()                           # what the robot makes of a new one
        driver.spin_until(lambda: any(r.episode_id == ours for r in recognitions), 30.0,
                          'its recognition')
        seen = next(r for r in recognitions if r.episode_id == ours)
        assert seen.revision == final.revision and seen.model_id == final.model.model_id
        # a robot's log speaks of what it has: no figure of a check it did not make
        log = capfd.readouterr().err
        assert 'repeated splits' in log, log
        assert not re.findall(r'\bnan\b', log), [line for line in log.splitlines()
                                                  if re.search(r'\bnan\b', line)][:5]
    finally:
        destroy(executor, nodes)
        executor.shutdown()
        rclpy.try_shutdown(context=context)
