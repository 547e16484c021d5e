"""`tli_experiment`: run the paper's experiments (30 rounds per method, resumable)."""

from __future__ import annotations

import argparse
import contextlib
import functools
import os
import pathlib
import signal
import sys

from tqdm import tqdm
import yaml

from tli_bringup.experiments import (feature_adaptation, output_adaptation, routine_adaptation,
                                     thinking_adaptation)
from tli_bringup.experiments.protocol import (RoundsFailed, RoundTask, run_rounds, summarise,
                                              write_outputs)

EXPERIMENTS = {
    'feature_adaptation': feature_adaptation,
    'output_adaptation': output_adaptation,
    'routine_adaptation': routine_adaptation,
    'thinking_adaptation': thinking_adaptation,
}


def parse_param(text: str) -> tuple[str, str, object]:
    """``NODE.NAME:=VALUE`` (as ``ros2 run ... -p``: the value read as YAML) -> its parts."""
    key, sep, raw = text.partition(':=')
    node, dot, name = key.partition('.')
    if not sep or not dot or not node or not name:
        raise argparse.ArgumentTypeError(f'{text!r} is not NODE.NAME:=VALUE '
                                         '(e.g. thinking_node.category_extensions:=2)')
    try:
        value = yaml.safe_load(raw)
    except yaml.YAMLError as exc:
        raise argparse.ArgumentTypeError(f'{text!r}: the value is not YAML ({exc})') from exc
    return node, name, value


def checked_params(parser: argparse.ArgumentParser,
                   items: list[tuple[str, str, object]]) -> dict[str, dict[str, object]]:
    """`parse_param`'s parts -> node -> parameter -> value; the parser's error (exit 2) when
    `check_params` finds a problem."""
    params: dict[str, dict[str, object]] = {}
    for node, name, value in items:
        params.setdefault(node, {})[name] = value
    problem = check_params(params)
    if problem:
        parser.error(problem)
    return params


def check_params(params: dict[str, dict[str, object]]) -> str:
    """'' when every node is one of the graph's and declares every parameter, else why not
    (before any round: a misspelt name would fail every round, or be ignored by the node)."""
    from tli_bringup.graph_config import ALL_NODES
    from tli_bringup.params import declared

    nodes = [n for _, _, n in ALL_NODES]
    for node, values in params.items():
        if node not in nodes:
            return f'--param: no node {node!r}; the graph has {nodes}'
        known = declared(node)
        unknown = sorted(set(values) - set(known))
        if unknown:
            return f'--param: {node} has no parameter(s) {unknown}'
        for name, value in values.items():
            default = known[name][0]
            if default is not None and type(value) is not type(default):
                return (f'--param: {node}.{name} is a {type(default).__name__} '
                        f'(default {default!r}), not {value!r}')
    return ''


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument('experiments', nargs='*', default=list(EXPERIMENTS),
                        help=f'which experiments to run (default: all of {list(EXPERIMENTS)})')
    parser.add_argument('--rounds', type=int, default=30)
    parser.add_argument('--methods', default='', help='comma-separated subset of the methods')
    parser.add_argument('--output', default='output', help='parent folder of the results')
    parser.add_argument('--scenario', default='', help='another scenario file for the world')
    parser.add_argument('--seed', type=int, default=1000, help='base seed (round i: seed+i)')
    parser.add_argument('--jobs', type=int, default=None,
                        help='rounds run in parallel worker processes, on the ROS domains '
                        'ROS_DOMAIN_ID + 1 .. + jobs (keep other runs off them; default: '
                        f'{min(2, os.cpu_count() or 1)})')
    ray = parser.add_argument_group('Ray', 'every round a Ray task, on this machine or a '
                                    'cluster (docs/ray.md)')
    ray.add_argument('--ray', nargs='?', const='', default=None, metavar='ADDRESS',
                     help="run the rounds on Ray: without ADDRESS (or 'local') a local Ray "
                     "instance; else the cluster at ADDRESS ('auto', HOST:PORT, "
                     'ray://HOST:PORT)')
    ray.add_argument('--ray-cpus', type=float, default=1.0, metavar='N',
                     help="CPUs a round's task asks Ray for")
    ray.add_argument('--ray-domains', type=int, default=16, metavar='N',
                     help='ROS domains ROS_DOMAIN_ID + 1 .. + N that rounds on one machine '
                     'share out among themselves')
    ray.add_argument('--ray-max-bag-mb', type=float, default=512.0, metavar='MB',
                     help="a round's bag larger than this stays on its worker (the round file "
                     'says where)')
    ray.add_argument('--ray-keep-bags', action='store_true',
                     help="leave every round's bag on its worker (the round file says where)")
    parser.add_argument('--no-bags', dest='bags', action='store_false',
                        help="do not record each round's events to output/<experiment>/bags")
    parser.add_argument('--param', '-p', dest='params', action='append', default=[],
                        type=parse_param, metavar='NODE.NAME:=VALUE',
                        help="a node parameter over the experiment's own (repeatable), "
                        'e.g. learning_node.novelty_class_scales:=false; recorded in every '
                        'round file, so give such a run its own --output')
    args = parser.parse_args(argv)
    params = checked_params(parser, args.params)
    if args.ray is not None and args.jobs is not None:
        parser.error('--jobs and --ray exclude each other: Ray places the rounds itself')
    jobs = args.jobs if args.jobs is not None else min(2, os.cpu_count() or 1)
    ray_options = None
    if args.ray is not None:
        from tli_bringup.experiments.cluster import RayOptions

        if args.ray_cpus <= 0 or args.ray_domains < 1 or args.ray_max_bag_mb < 0:
            parser.error('--ray-cpus must be > 0, --ray-domains >= 1, --ray-max-bag-mb >= 0')
        ray_options = RayOptions(address='' if args.ray == 'local' else args.ray,
                                 cpus=args.ray_cpus, max_bag_mb=args.ray_max_bag_mb,
                                 keep_bags=args.ray_keep_bags, domains=args.ray_domains)

    def terminated(signum, frame):    # `kill`, a supervisor stopping: as Ctrl-C (the pool ends)
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, terminated)
    for name in args.experiments:
        if name not in EXPERIMENTS:
            parser.error(f'unknown experiment {name!r}; known: {list(EXPERIMENTS)}')
    with contextlib.ExitStack() as stack:
        if ray_options is not None:
            from tli_bringup.experiments.cluster import session

            try:
                stack.enter_context(session(ray_options, lambda text: print(text, flush=True)))
            except ConnectionError as exc:    # no Ray cluster at the address
                print(f'tli_experiment: {exc}', file=sys.stderr, flush=True)
                return 2
        return _run(args, params, jobs, ray_options)


def _run(args, params, jobs, ray_options) -> int:
    """Every experiment of `args` in turn: its missing rounds, then its tables."""
    failed = False
    for name in args.experiments:
        module = EXPERIMENTS[name]
        spec = module.SPEC
        methods = [m for m in args.methods.split(',') if m] or list(spec.methods)
        scenario = args.scenario or module.DEFAULT_SCENARIO
        out = pathlib.Path(args.output) / spec.name
        run_one = RoundTask(name, scenario, args.seed,
                            str(out / 'bags') if args.bags else '', params)
        bar = tqdm(total=args.rounds * len(methods), desc=spec.name, unit='round')

        def progress(method: str, index: int, resumed: bool) -> None:
            bar.set_postfix_str(f'{method} {index + 1}/{args.rounds}'
                                + (' (done earlier)' if resumed else ''))
            bar.update(1)

        remote = None
        if ray_options is not None:
            from tli_bringup.experiments.cluster import run_rounds_ray

            remote = functools.partial(run_rounds_ray, run_one, options=ray_options)
        try:
            results = run_rounds(spec, out, args.rounds, methods, run_one, progress,
                                 jobs=jobs, params=params, remote=remote)
        except KeyboardInterrupt:
            bar.close()
            print(f'{spec.name}: interrupted; the complete rounds are kept in {out}/rounds, '
                  'the same command resumes', file=sys.stderr, flush=True)
            return 130
        except ValueError as exc:   # rounds on record with other parameters, an unknown method,
            #                         a Ray cluster without the CPUs a round asks for
            bar.close()
            print(f'{spec.name}: {exc}', file=sys.stderr, flush=True)
            return 2
        except RoundsFailed as exc:
            bar.close()
            print(f'{spec.name}: {exc}; the complete rounds are kept in {out}/rounds, the '
                  'same command runs the failed ones again', file=sys.stderr, flush=True)
            failed = True
            continue
        bar.close()
        summary = summarise(spec, results)
        written = write_outputs(spec, out, summary, results)
        extra = getattr(module, 'write_extra', None)
        for path in written + (extra(out, results) if extra else []):
            print(f'wrote {path}')
        print((out / 'results.md').read_text())
    return 1 if failed else 0


if __name__ == '__main__':
    sys.exit(main())
