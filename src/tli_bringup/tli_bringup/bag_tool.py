"""`tli_bag`: look into a rosbag2 MCAP bag and recover one whose writer died.

    tli_bag info BAG         # files, duration, messages per topic (as `ros2 bag info`)
    tli_bag recover BAG      # rebuild index and metadata.yaml of a truncated bag
    ros2 run tli_bringup bag info BAG

Our recorder's bags need no recovery (they are valid at every moment, `tli_common.bag`);
`recover` is for bags other writers left behind: a file without footer or with a torn last
record is rewritten with everything readable (the original is kept as ``<file>.orig``) and
metadata.yaml is rebuilt from what the files hold. Exit status 0, or 2 with a message for a
path that is no bag.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
import datetime
import pathlib
import sys


def _time(ns: int) -> str:
    stamp = datetime.datetime.fromtimestamp(ns / 1e9, tz=datetime.timezone.utc)
    return f'{stamp:%b %d %Y %H:%M:%S.%f} ({ns / 1e9:.9f})'


def info(bag: pathlib.Path) -> str:
    import yaml
    from rosbags.rosbag2 import Reader

    with Reader(bag) as reader:
        meta = yaml.safe_load((bag / 'metadata.yaml').read_text())
        paths = [bag / name for name in meta['rosbag2_bagfile_information'][
            'relative_file_paths']]
        lines = [f'Files:             {", ".join(p.name for p in paths)}',
                 f'Bag size:          {sum(p.stat().st_size for p in paths)} B',
                 'Storage id:        mcap',
                 f'Duration:          {reader.duration / 1e9:.9f}s',
                 f'Start:             {_time(reader.start_time)}',
                 f'End:               {_time(reader.end_time)}',
                 f'Messages:          {reader.message_count}',
                 'Topic information:']
        width = max((len(c.topic) for c in reader.connections), default=0)
        for c in sorted(reader.connections, key=lambda c: c.topic):
            lines.append(f'  Topic: {c.topic:<{width}} | Type: {c.msgtype} | Count: '
                         f'{c.msgcount} | Serialization Format: '
                         f'{c.ext.serialization_format}')
    return '\n'.join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog='tli_bag', description=__doc__.split('\n')[0])
    commands = parser.add_subparsers(dest='command', required=True)
    for name, text in (('info', 'files, duration and messages per topic'),
                       ('recover', 'rebuild index and metadata of a truncated bag')):
        commands.add_parser(name, help=text).add_argument('bag', type=pathlib.Path)
    args = parser.parse_args(sys.argv[1:] if argv is None else argv)
    from rosbags.rosbag2 import ReaderError
    import yaml

    from tli_common.bag import recover

    try:
        if args.command == 'info':
            print(info(args.bag))
            return 0
        for result in recover(args.bag):
            state = 'indexed, left as it is'
            if result.rewritten:
                read = f'up to: {result.error}' if result.error else 'whole'
                state = (f'index rebuilt (read {read}; original kept as '
                         f'{result.path.name}.orig)')
            print(f'{result.path.name}: {result.messages} message(s), {state}')
        print(f'{args.bag / "metadata.yaml" if args.bag.is_dir() else "metadata.yaml"}: '
              'rebuilt')
        return 0
    except (OSError, ReaderError, ValueError, KeyError, yaml.YAMLError) as err:
        print(f'tli_bag: {err}', file=sys.stderr)
        return 2


if __name__ == '__main__':
    sys.exit(main())
