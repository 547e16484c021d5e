"""`tli_bag`: look into any bag, and recover an MCAP bag whose writer died.

    tli_bag info BAG         # files, duration, messages per topic (as `ros2 bag info`)
    tli_bag recover BAG      # rebuild index and metadata.yaml of a truncated MCAP bag
    ros2 run tli_bringup bag info BAG

`info` reads every bag `tli_common.bag_reader` reads: a rosbag2 directory (MCAP or sqlite3,
split or not, with or without metadata.yaml), a single .mcap or .db3 file. Counts, start, end
and the storage id come from the files themselves; where metadata.yaml disagrees, or a file is
unindexed or torn, a ``Notes:`` section says so.

Our recorder's bags need no recovery (they are valid at every moment, `tli_common.bag_writer`);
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

INDENT = ' ' * 19          # as ros2 bag info: the longest field name and a space


def _time(ns: int) -> str:
    """A time as `ros2 bag info` prints it (local time, then seconds since the epoch)."""
    seconds, fraction = divmod(int(ns), 1_000_000_000)
    stamp = datetime.datetime.fromtimestamp(seconds).astimezone()
    return (f'{stamp:%b} {stamp.day:2d} {stamp:%Y %H:%M:%S}.{fraction:09d} '
            f'({seconds}.{fraction:09d})')


def _size(size: int) -> str:
    value, units = float(size), ('B', 'KiB', 'MiB', 'GiB', 'TiB')
    index = 0
    while value >= 1024 and index < len(units) - 1:
        value /= 1024
        index += 1
    return f'{value:.0f} {units[index]}' if index == 0 else f'{value:.1f} {units[index]}'


def _lines(first: str, lines: list[str]) -> list[str]:
    """A field of several lines, continued under its first value."""
    if not lines:
        return [first]
    return [first + lines[0]] + [' ' * max(len(first), len(INDENT)) + line
                                 for line in lines[1:]]


def info(bag: pathlib.Path) -> str:
    """What `ros2 bag info` shows, read from the files, and the notes on what disagrees."""
    from tli_common.bag_reader import BagReader

    with BagReader(bag) as reader:
        topics = sorted((c for c in reader.connections if not c.is_service_event),
                        key=lambda c: (c.topic, c.msgtype))
        services = sorted((c for c in reader.connections if c.is_service_event),
                          key=lambda c: c.topic)
        events = sum(c.count for c in services)
        start, end = reader.start_ns, reader.end_ns
        out = _lines('Files:             ', [str(f.path.relative_to(bag)) if bag.is_dir()
                                             else f.path.name for f in reader.files])
        out += [f'Bag size:          {_size(reader.size)}',
                f'Storage id:        {reader.storage_id}',
                f'ROS Distro:        {reader.ros_distro}',
                f'Duration:          {reader.duration_ns // 1_000_000_000}.'
                f'{reader.duration_ns % 1_000_000_000:09d}s',
                f'Start:             {_time(start) if start is not None else "(no messages)"}',
                f'End:               {_time(end) if end is not None else "(no messages)"}',
                f'Messages:          {reader.message_count - events}']
        out += _lines('Topic information: ', [
            f'Topic: {c.topic} | Type: {c.msgtype or "(none)"} | Count: {c.count} | '
            f'Serialization Format: {c.serialization_format}' for c in topics])
        out.append(f'Service:           {len(services)}')
        out += _lines('Service information: ', [
            f'Service: {c.topic[:-len("/_service_event")]} | Type: {c.msgtype[:-len("_Event")]}'
            f' | Event Count: {c.count} | Serialization Format: {c.serialization_format}'
            for c in services])
        if reader.notes:
            out += _lines('Notes:             ', reader.notes)
    return '\n'.join(line.rstrip() for line in out)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog='tli_bag', description=__doc__.split('\n')[0])
    commands = parser.add_subparsers(dest='command', required=True)
    for name, text in (('info', 'files, duration and messages per topic'),
                       ('recover', 'rebuild index and metadata of a truncated MCAP bag')):
        commands.add_parser(name, help=text).add_argument('bag', type=pathlib.Path)
    args = parser.parse_args(sys.argv[1:] if argv is None else argv)
    import yaml

    from tli_common.bag_recovery import recover
    from tli_common.bag_reader import BagError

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
    except (BagError, OSError, ValueError, KeyError, yaml.YAMLError) as err:
        print(f'tli_bag: {err}', file=sys.stderr)
        return 2


if __name__ == '__main__':
    sys.exit(main())
