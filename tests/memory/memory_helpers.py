"""Helpers of the memory tests: the messages memory takes, and a probe node that publishes
them and asks memory."""

from tli_msgs.msg import (Evidence, Feature, LabelFeedback, LearningObjects,
                          LearningPlan, Observation)
from tli_msgs.srv import Recall

from tli_common import topics
from tli_common.qos import EVENT_QOS, LATCHED_QOS


def observation(episode_id: str, features: list[tuple[str, list[float]]] | None = None,
                stamp_sec: int = 1) -> Observation:
    msg = Observation(episode_id=episode_id)
    msg.header.stamp.sec = stamp_sec
    for name, values in features if features is not None else [('f0', [1.0, 2.0]), ('f1', [3.0])]:
        msg.features.append(Feature(name=name, values=values))
    return msg


class Probe:
    """Publishers and the Recall client of a test node, matched with the memory node."""

    def __init__(self, graph):
        self.graph = graph
        node = graph.node('memory_probe')
        self.observations = node.create_publisher(Observation, topics.OBSERVATIONS, EVENT_QOS)
        self.labels = node.create_publisher(LabelFeedback, topics.LABELS, EVENT_QOS)
        self.plans = node.create_publisher(LearningPlan, topics.PLANS, EVENT_QOS)
        self.evidence = node.create_publisher(Evidence, topics.EVIDENCE, EVENT_QOS)
        self.objects = node.create_publisher(LearningObjects, topics.LEARNING_OBJECTS, LATCHED_QOS)
        self.recall = node.create_client(Recall, topics.RECALL)
        publishers = [self.observations, self.labels, self.plans, self.evidence, self.objects]
        assert graph.spin_until(lambda: all(p.get_subscription_count() > 0 for p in publishers))

    def label(self, episode_id: str, label: str) -> None:
        self.labels.publish(LabelFeedback(episode_id=episode_id, label=label))

    def ask(self, **fields) -> Recall.Response:
        return self.graph.call(self.recall, Recall.Request(**fields))


def routine_execution(execution_id: str, routine: str, goal: str, kind: int = 0):
    from tli_msgs.msg import ExecutedStep, RoutineExecution

    return RoutineExecution(execution_id=execution_id, routine=routine, goal=goal,
                            steps=[ExecutedStep(action='press:a', kind=kind, outcome='done')],
                            goal_reached=True, in_time=True, success=True, duration=1.0)
