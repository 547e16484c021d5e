"""`tli_experiment`: run the paper's experiments (30 rounds per method, resumable)."""

from __future__ import annotations

import argparse
import functools
import os
import pathlib
import signal
import sys

from tqdm import tqdm
import yaml

from tli_bringup.experiments import (feature_adaptation, output_adaptation, routine_adaptation,
                                     thinking_adaptation)
from tli_bringup.experiments.protocol import (RoundsFailed, run_rounds, summarise,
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
    parser.add_argument('--jobs', type=int, default=min(2, os.cpu_count() or 1),
                        help='rounds run in parallel worker processes, on the ROS domains '
                        'ROS_DOMAIN_ID + 1 .. + jobs (keep other runs off them)')
    parser.add_argument('--no-bags', dest='bags', action='store_false',
                        help="do not record each round's events to output/<experiment>/bags")
    parser.add_argument('--param', '-p', dest='params', action='append', default=[],
                        type=parse_param, metavar='NODE.NAME:=VALUE',
                        help="a node parameter over the experiment's own (repeatable), "
                        'e.g. learning_node.novelty_class_scales:=false; recorded in every '
                        'round file, so give such a run its own --output')
    args = parser.parse_args(argv)
    params = checked_params(parser, args.params)

    def terminated(signum, frame):    # `kill`, a supervisor stopping: as Ctrl-C (the pool ends)
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, terminated)
    failed = False
    for name in args.experiments:
        if name not in EXPERIMENTS:
            parser.error(f'unknown experiment {name!r}; known: {list(EXPERIMENTS)}')
        module = EXPERIMENTS[name]
        spec = module.SPEC
        methods = [m for m in args.methods.split(',') if m] or list(spec.methods)
        scenario = args.scenario or module.DEFAULT_SCENARIO
        out = pathlib.Path(args.output) / spec.name
        run_one = functools.partial(module.run_round, scenario=scenario, base_seed=args.seed,
                                    bag_dir=str(out / 'bags') if args.bags else '',
                                    params=params)
        bar = tqdm(total=args.rounds * len(methods), desc=spec.name, unit='round')

        def progress(method: str, index: int, resumed: bool) -> None:
            bar.set_postfix_str(f'{method} {index + 1}/{args.rounds}'
                                + (' (done earlier)' if resumed else ''))
            bar.update(1)

        try:
            results = run_rounds(spec, out, args.rounds, methods, run_one, progress,
                                 jobs=args.jobs, params=params)
        except KeyboardInterrupt:
            bar.close()
            print(f'{spec.name}: interrupted; the complete rounds are kept in {out}/rounds, '
                  'the same command resumes', file=sys.stderr, flush=True)
            return 130
        except ValueError as exc:   # rounds on record with other parameters, an unknown method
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
