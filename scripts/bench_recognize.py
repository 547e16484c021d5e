"""Recognition through learning_node against the transport's own round trip (issue 14).

A server process runs learning_node, holding an active forest trained on 400 observations of
6 features (the default model type and size), and a bare `std_srvs/Trigger` service. The client
process times, in the same run and interleaved:

* ``bare``: a Trigger round trip (what the transport costs);
* ``recognize 1``: `Recognize(open_set=true)` of one observation;
* ``recognize 100``: `Recognize(open_set=true)` of 100 observations in one request.

    python scripts/bench_recognize.py --calls 500

It prints p50 and p99 of each [ms] and the ratio of the single-observation p50 to the bare p50.
"""

from __future__ import annotations

import argparse
import multiprocessing
import os
import statistics
import time

os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
os.environ.setdefault('ROS_DOMAIN_ID', str(150 + os.getpid() % 50))

FEATURES = {'shape': 4, 'size': 3, 'colour': 3, 'texture': 2, 'position': 2, 'weight': 1}


def _observations(n: int, seed: int):
    import numpy as np
    from tli_common.features import FeatureSet
    rng = np.random.default_rng(seed)
    return [FeatureSet(f'ep-{seed}-{i:06d}', i, {k: rng.normal(i % 4, 1.0, w)
                                                 for k, w in FEATURES.items()},
                       f'class_{i % 4}') for i in range(n)]


def serve(ready, stop) -> None:
    """The server process: learning_node with an active model, and a bare Trigger service."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from std_srvs.srv import Trigger
    from tli_learning.learner import construct_data, train_model
    from tli_common.threads import limit_blas_threads
    from tli_learning.learning_node import LearningNode

    limit_blas_threads()      # as learning_node's executable (run_node) does
    rclpy.init()
    learning = LearningNode()
    model = train_model(construct_data(_observations(400, 0), list(FEATURES)), seed=0,
                        novelty=learning._novelty(), **learning._hyper())
    learning.models.add(model)
    learning.models.set_active(model.model_id)
    bare = rclpy.create_node('bench_bare_server')
    bare.create_service(Trigger, '/bench/trigger',
                        lambda request, response: setattr(response, 'success', True) or response)
    executor = SingleThreadedExecutor()
    for node in (learning, bare):
        executor.add_node(node)
    ready.set()
    while not stop.is_set():
        executor.spin_once(timeout_sec=0.05)
    executor.shutdown()
    rclpy.try_shutdown()


def _call(executor, client, request):
    future = client.call_async(request)
    started = time.perf_counter()
    while not future.done():
        executor.spin_once(timeout_sec=0.01)
    elapsed = 1000 * (time.perf_counter() - started)
    return future.result(), elapsed


def _p(values, q):
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(q * len(ordered)))]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--calls', type=int, default=500, help='calls of each kind')
    args = parser.parse_args()

    ctx = multiprocessing.get_context('spawn')
    ready, stop = ctx.Event(), ctx.Event()
    server = ctx.Process(target=serve, args=(ready, stop), daemon=True)
    server.start()
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from std_srvs.srv import Trigger
    from tli_common import topics
    from tli_common.conversions import observation_to_msg
    from tli_msgs.srv import Recognize

    rclpy.init()
    node = rclpy.create_node('bench_recognize_client')
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    bare = node.create_client(Trigger, '/bench/trigger')
    recognize = node.create_client(Recognize, topics.RECOGNIZE)
    try:
        if not ready.wait(60.0):
            raise SystemExit('the server process did not start')
        for client in (bare, recognize):
            while not client.service_is_ready():
                executor.spin_once(timeout_sec=0.05)
        messages = [observation_to_msg(fs) for fs in _observations(args.calls + 100, 1)]
        requests = {
            'bare': lambda k: Trigger.Request(),
            'recognize 1': lambda k: Recognize.Request(observations=[messages[k]],
                                                       open_set=True),
            'recognize 100': lambda k: Recognize.Request(observations=messages[k:k + 100],
                                                         open_set=True),
        }
        clients = {'bare': bare, 'recognize 1': recognize, 'recognize 100': recognize}
        times: dict[str, list[float]] = {name: [] for name in requests}
        for k in range(args.calls + 20):            # the first 20 of each warm up
            for name, make in requests.items():
                answer, elapsed = _call(executor, clients[name], make(k % args.calls))
                if name != 'bare' and not answer.success:
                    raise SystemExit(f'{name}: {answer.message}')
                if k >= 20:
                    times[name].append(elapsed)
        print(f'{args.calls} calls of each kind, interleaved [ms]')
        print(f'{"":>14} | {"p50":>7} | {"p99":>7}')
        for name, values in times.items():
            print(f'{name:>14} | {statistics.median(values):7.3f} | {_p(values, 0.99):7.3f}')
        ratio = statistics.median(times['recognize 1']) / statistics.median(times['bare'])
        print(f'recognize 1 p50 / bare p50: {ratio:.2f}x')
    finally:
        stop.set()
        server.join(10.0)
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    main()
