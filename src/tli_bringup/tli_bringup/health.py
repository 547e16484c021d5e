"""`tli_health`: is the graph up? Asks the nodes' ``~/ready`` handshake (`tli_common.readiness`).

    tli_health [--nodes sim_node perception_node memory_node] [--namespace /robot1]
               [--timeout 10]
    ros2 run tli_bringup health

Exit 0 when every node answers success within the timeout (a container's HEALTHCHECK, a launch
file's or a supervisor's check), else 1 with what each node still waits for.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
import sys
import time

DEFAULT_NODES = ('sim_node', 'perception_node', 'memory_node')


def check(nodes: Sequence[str], namespace: str, timeout: float) -> tuple[bool, list[str]]:
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from std_srvs.srv import Trigger

    from tli_common.topics import resolve

    rclpy.init()
    node = rclpy.create_node('tli_health')
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    report, healthy = [], True
    deadline = time.monotonic() + timeout
    try:
        for name in nodes:
            service = resolve(f'{name}/ready', namespace or '/')
            client = node.create_client(Trigger, service)
            answer = None
            while time.monotonic() < deadline:
                if client.service_is_ready():
                    # a request sent before the reply path matched gets no answer: asked
                    # again after a second
                    future = client.call_async(Trigger.Request())
                    patience = min(deadline, time.monotonic() + 1.0)
                    while not future.done() and time.monotonic() < patience:
                        executor.spin_once(timeout_sec=0.05)
                    if not future.done():
                        client.remove_pending_request(future)
                        continue
                    answer = future.result()
                    if answer is not None and answer.success:
                        break
                executor.spin_once(timeout_sec=0.1)
            ok = answer is not None and answer.success
            healthy = healthy and ok
            state = 'ready' if ok else ('not ready' if answer is not None else 'no answer')
            report.append(f'{service}: {state}')
            if answer is not None and not ok:
                report += [f'    {line}' for line in answer.message.splitlines()]
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return healthy, report


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog='tli_health', description=__doc__.split('\n')[0])
    parser.add_argument('--nodes', nargs='+', default=list(DEFAULT_NODES))
    parser.add_argument('--namespace', default='')
    parser.add_argument('--timeout', type=float, default=10.0)
    args = parser.parse_args(sys.argv[1:] if argv is None else argv)
    healthy, report = check(args.nodes, args.namespace, args.timeout)
    print('\n'.join(report))
    return 0 if healthy else 1


if __name__ == '__main__':
    sys.exit(main())
