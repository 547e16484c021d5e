"""recognition_node: a live stream of what the active model M_t makes of every observation.

Subscribes to perception's observations and to O_t (latched), and for each observation
publishes a `tli_msgs/Recognition` (label, confidence, explained or unknown, novelty score,
model id, O_t revision) on ``tli/recognition``. The recognising is learning's: observations go,
in batches, to learning_node's `Recognize` service with the model O_t names (one implementation
of the model and its open-set check); this node only queues, batches and publishes.

Nothing is lost silently: observations wait in a bounded queue (``max_pending``) while learning
is busy; beyond it the oldest are dropped, counted and logged. Observations that arrive before
O_t names any model are counted as unrecognised (there is nothing to recognise them with). A
malformed observation is rejected by name before it joins a batch, and a batch learning refuses
(e.g. an observation lacking one of M_t's inputs) is retried one observation at a time, so one
bad observation costs only its own recognition.
"""

from __future__ import annotations

from collections import deque
import time
from typing import Any

from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from tli_msgs.msg import LearningObjects, Observation, Recognition
from tli_msgs.srv import Recognize

from tli_common import topics
from tli_common.conversions import observation_from_msg
from tli_common.counted_log import CountedLog
from tli_common.node_main import run_node
from tli_common.parameters import assign, Param, ParameterTable
from tli_common.qos import EVENT_QOS, LATCHED_QOS


PARAMETERS = ParameterTable((
    Param('max_pending', 2000,
          'observations queued while learning is busy; beyond, the oldest are dropped (counted)',
          low=1, high=10_000_000, dynamic=True),
    Param('batch', 64, 'observations per Recognize request', low=1, high=100_000,
          dynamic=True),
    Param('request_timeout', 30.0,
          'how long a Recognize request may take before it is given up (its observations are '
          'retried) [s]', low=0.1, high=3600.0, dynamic=True),
))

# parameter -> the attribute that holds it (every one may change while running)
RUNTIME = {'max_pending': '_max_pending', 'batch': '_batch', 'request_timeout': '_timeout'}


class RecognitionNode(Node):
    """Recognises every observation with the model O_t names and publishes the outcome."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('recognition_node', **kwargs)
        settings = PARAMETERS.declare(self)
        assign(self, settings, RUNTIME)
        PARAMETERS.on_change(self, attributes=RUNTIME)
        self._pending: deque[Observation] = deque()
        self._objects: LearningObjects | None = None
        self._in_flight: tuple[Any, list[Observation], float, int] | None = None
        self._solo = 0              # observations still to be sent one at a time
        self.published = 0
        # what was not recognised, counted per kind (its info lines are logged via `due`)
        self._counted = CountedLog(self.get_logger().warning)
        self._client = self.create_client(Recognize, topics.RECOGNIZE)
        self._pub = self.create_publisher(Recognition, topics.RECOGNITIONS, EVENT_QOS)
        # durable, as memory's: observations published while the link to their publisher was
        # down are recognised once it is back
        self.create_subscription(Observation, topics.OBSERVATIONS, self._on_observation,
                                 EVENT_QOS)
        self.create_subscription(LearningObjects, topics.LEARNING_OBJECTS, self._on_objects,
                                 LATCHED_QOS)
        # steady clock: a paused simulation clock must not stall the stream
        self.create_timer(0.05, self._pump, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.get_logger().info('recognising every observation with the model O_t names')

    @property
    def rejected(self) -> int:
        """Malformed observations refused before batching."""
        return self._counted.counts.get('rejected', 0)

    @property
    def unmodelled(self) -> int:
        """Observations that came before O_t named any model."""
        return self._counted.counts.get('before any model', 0)

    @property
    def dropped(self) -> int:
        """Observations dropped from a full queue."""
        return self._counted.counts.get('dropped', 0)

    @property
    def failed(self) -> int:
        """Observations learning refused to recognise, one at a time."""
        return self._counted.counts.get('refused', 0)


    # --- input -------------------------------------------------------------------------------

    def _on_objects(self, msg: LearningObjects) -> None:
        if self._objects is None or msg.model.model_id != self._objects.model.model_id:
            self.get_logger().info(f'O_t revision {msg.revision}: recognising with '
                                   f'{msg.model.model_id or "no model yet"}')
        self._objects = msg

    def _on_observation(self, msg: Observation) -> None:
        try:
            observation_from_msg(msg)
        except ValueError as err:
            self._counted('rejected', f'observation {msg.episode_id!r} not recognised: {err}')
            return
        if self._objects is None or not self._objects.model.model_id:
            line = self._counted.due('before any model',
                                     'no model in O_t yet: observation not recognised')
            if line:
                self.get_logger().info(line)
            return
        self._pending.append(msg)
        while len(self._pending) > self._max_pending:
            self._pending.popleft()
            self._counted('dropped', f'queue full ({self._max_pending}): dropped the oldest '
                          'observation')

    # --- recognising -------------------------------------------------------------------------

    def _pump(self) -> None:
        now = time.monotonic()
        if self._in_flight is not None:
            future, batch, sent, revision = self._in_flight
            if not future.done() and now - sent < self._timeout:
                return
            self._in_flight = None
            if not future.done():
                self._client.remove_pending_request(future)
                self.get_logger().warning(f'Recognize took over {self._timeout:.0f} s: '
                                          f'{len(batch)} observation(s) queued again')
                self._pending.extendleft(reversed(batch))
                return
            self._answered(batch, future.result(), revision)
        if not self._pending or self._objects is None or not self._client.service_is_ready():
            return
        size = 1 if self._solo > 0 else self._batch
        batch = [self._pending.popleft() for _ in range(min(size, len(self._pending)))]
        self._solo = max(0, self._solo - len(batch))
        request = Recognize.Request(observations=batch, open_set=True,
                                    model_id=self._objects.model.model_id)
        self._in_flight = (self._client.call_async(request), batch, now,
                           int(self._objects.revision))

    def _answered(self, batch: list[Observation], response: Recognize.Response | None,
                  revision: int) -> None:
        if response is None or not response.success:
            message = response.message if response is not None else 'no response'
            if len(batch) > 1:   # find the one it refuses: again, one at a time
                self._solo += len(batch)
                self._pending.extendleft(reversed(batch))
                return
            # e.g. a model learning lacks
            self._counted('refused', f'observation {batch[0].episode_id!r} not recognised: '
                          f'{message}')
            return
        for i, obs in enumerate(batch):
            self._pub.publish(Recognition(
                header=obs.header, episode_id=obs.episode_id, label=response.labels[i],
                confidence=float(response.confidences[i]),
                explained=bool(response.explained[i]),
                novelty_score=float(response.novelty_scores[i]),
                novelty_threshold=float(response.novelty_threshold),
                model_id=response.model_id, revision=int(revision)))
            self.published += 1


def main(args: list[str] | None = None) -> None:
    run_node(RecognitionNode, args)


if __name__ == '__main__':
    main()
