"""What one Evaluate cycle moves through the nodes as K_t grows (memory_node + learning_node).

Memory is filled with N labelled observations (6 features each, straight into its store), then
the cycle's evidence path is timed through the real services, as thinking's port runs it:

* ``all labelled``: the old path, a Recall of every labelled observation (grows with K_t);
* ``window, first``: the situation's ids and labels alone (`without_features`) for the latest
  `--window` observations, their features once, and learning's Learn with 5-fold CV on them
  (learning recalls ids and labels, then only the features it does not hold);
* ``window, again``: the next cycle with the same situation: ids and labels, then Learn (no
  features move: thinking's and learning's caches hold them);
* ``moved``: the data movement alone of such a next cycle (ids and labels to thinking, and
  Learn with a nearest-neighbours fit and no cross-validation, so that what is left is
  learning's recall and ConstructData).

    python scripts/bench_evidence_path.py --sizes 1000 10000 100000
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
os.environ.setdefault('ROS_DOMAIN_ID', str(150 + os.getpid() % 50))

import numpy as np  # noqa: E402
import rclpy  # noqa: E402
from rclpy.context import Context  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from tli_common import topics  # noqa: E402
from tli_common.cache import FeatureCache  # noqa: E402
from tli_common.conversions import observation_from_msg, observation_to_msg  # noqa: E402
from tli_common.features import FeatureSet  # noqa: E402
from tli_common.threads import limit_blas_threads  # noqa: E402
from tli_learning.learning_node import LearningNode  # noqa: E402
from tli_memory.memory_node import ingest, MemoryNode  # noqa: E402
from tli_msgs.msg import LabelFeedback  # noqa: E402
from tli_msgs.srv import Learn, Recall  # noqa: E402

FEATURES = {'shape': 4, 'size': 3, 'colour': 3, 'texture': 2, 'position': 2, 'weight': 1}


def fill(memory: MemoryNode, n: int, seed: int = 0) -> list[str]:
    rng = np.random.default_rng(seed)
    ids = []
    for i in range(n):
        label = f'class_{i % 4}'
        fs = FeatureSet(f'ep-{i:07d}', i, {k: rng.normal(i % 4, 1.0, w)
                                           for k, w in FEATURES.items()})
        ingest(memory.store, observation_to_msg(fs))
        ingest(memory.store, LabelFeedback(episode_id=fs.episode_id, label=label))
        ids.append(fs.episode_id)
    return ids


class Client:
    def __init__(self, context: Context, executor) -> None:
        self.node = rclpy.create_node('bench_client', context=context)
        executor.add_node(self.node)
        self.executor = executor
        self.recall = self.node.create_client(Recall, topics.RECALL)
        self.learn = self.node.create_client(Learn, topics.LEARN)
        self.cache = FeatureCache()

    def call(self, client, request, timeout: float = 120.0):
        deadline = time.monotonic() + timeout
        while not client.service_is_ready():
            self.executor.spin_once(timeout_sec=0.01)
        future = client.call_async(request)
        while not future.done():
            if time.monotonic() > deadline:
                raise TimeoutError(client.srv_name)
            self.executor.spin_once(timeout_sec=0.01)
        return future.result()

    def all_labelled(self) -> int:
        r = self.call(self.recall, Recall.Request(kind=Recall.Request.KIND_OBSERVATIONS,
                                                  labelled_only=True))
        return len([observation_from_msg(m, label) for m, label in zip(r.observations,
                                                                         r.labels)])

    def window_cycle(self, window: int, fit: bool = True) -> int:
        r = self.call(self.recall, Recall.Request(
            kind=Recall.Request.KIND_OBSERVATIONS, labelled_only=True, max_results=window,
            without_features=True))
        labels = dict(zip(r.episode_ids, r.labels))
        fetch = self.cache.missing(labels)
        if fetch:
            f = self.call(self.recall, Recall.Request(kind=Recall.Request.KIND_OBSERVATIONS,
                                                      episode_ids=fetch))
            self.cache.add(observation_from_msg(m) for m in f.observations)
        sets = self.cache.get(list(labels), labels)
        answer = self.call(self.learn, Learn.Request(
            features=['shape', 'size'], train_episode_ids=[s.episode_id for s in sets],
            cv_folds=5 if fit else 0, model_type='' if fit else 'knn', candidate_id='bench',
            predictions_only=not fit))
        assert answer.success, answer.message
        return len(fetch)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--sizes', type=int, nargs='+', default=[1000, 10000, 100000])
    parser.add_argument('--window', type=int, default=500)
    parser.add_argument('--repeats', type=int, default=3)
    args = parser.parse_args()
    print(f'one Evaluate cycle through memory_node and learning_node, situation window '
          f'{args.window}; median of {args.repeats} [ms]')
    print(f'{"K_t":>8} | {"all labelled":>12} | {"window, first":>13} | {"window, again":>13} '
          f'| {"moved":>6}')
    limit_blas_threads()      # as the nodes' executables (run_node) do
    for n in args.sizes:
        context = Context()
        rclpy.init(context=context)
        executor = SingleThreadedExecutor(context=context)
        memory = MemoryNode(context=context)
        learning = LearningNode(context=context, parameter_overrides=[
            Parameter('n_estimators', value=25)])
        for node in (memory, learning):
            executor.add_node(node)
        client = Client(context, executor)
        try:
            fill(memory, n)
            timed = {}
            for name, run in (('all', client.all_labelled),
                              ('first', lambda: client.window_cycle(args.window)),
                              ('again', lambda: client.window_cycle(args.window)),
                              ('moved', lambda: client.window_cycle(args.window, fit=False))):
                values = []
                for k in range(args.repeats if name != 'first' else 1):
                    started = time.perf_counter()
                    run()
                    values.append(1000 * (time.perf_counter() - started))
                timed[name] = statistics.median(values)
            print(f'{n:>8} | {timed["all"]:>12.0f} | {timed["first"]:>13.0f} | '
                  f'{timed["again"]:>13.0f} | {timed["moved"]:>6.1f}')
        finally:
            for node in (client.node, learning, memory):
                executor.remove_node(node)
                node.destroy_node()
            executor.shutdown()
            rclpy.try_shutdown(context=context)


if __name__ == '__main__':
    main()
