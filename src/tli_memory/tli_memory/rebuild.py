"""Rebuild the memory journal (the durable K_t) from bags.

    python -m tli_memory.rebuild --store FILE BAG [BAG ...] [--append] [--namespace NS]

A BAG is anything `tli_common.bag_reader` reads: a rosbag2 directory (MCAP or sqlite3, split or
not, with or without metadata.yaml) or a single .mcap / .db3 file.

Every message on a topic memory ingests (tli_common.topics.MEMORY_INPUTS, resolved in the
namespace the graph ran in: ``/robot1/tli/observations`` with ``--namespace /robot1``) is
appended as its raw CDR bytes in bag time order (over all bags); a memory node started with
``store:=FILE`` replays them exactly like messages it had received. An existing non-empty
journal is refused unless --append is given.
"""

from __future__ import annotations

import argparse
import contextlib
import heapq
import pathlib
import sys
import time

from tli_common import topics
from tli_common.bag_reader import BagError, BagReader
from tli_memory.journal import Journal


def bag_rows(bags: list[pathlib.Path], namespace: str = '/'):
    """(timestamp [ns], topic, msgtype, data) of memory's topics (in `namespace`) over all bags,
    in time order."""
    with contextlib.ExitStack() as stack:
        streams = []
        for index, path in enumerate(bags):
            reader = stack.enter_context(BagReader(path))
            connections = [c for c in reader.connections
                           if topics.MEMORY_INPUTS.get(topics.relative(c.topic, namespace))
                           == c.msgtype]
            if connections:
                # (time, bag index, order in the bag) keeps equal timestamps in a stable order
                streams.append(((timestamp, index, n, c.topic, c.msgtype, bytes(data))
                                for n, (c, timestamp, data)
                                in enumerate(reader.messages(connections=connections))))
        for timestamp, _, _, topic, msgtype, data in heapq.merge(*streams):
            yield timestamp, topic, msgtype, data


def rebuild(store: str | pathlib.Path, bags: list[str | pathlib.Path],
            append: bool = False, namespace: str = '/') -> int:
    """Append memory's messages of ``bags`` to the journal ``store``; returns how many."""
    paths = [pathlib.Path(b) for b in bags]
    for path in paths:
        if not path.exists():
            raise FileNotFoundError(f'bag {path} does not exist')
    with Journal(store) as journal:
        if len(journal) and not append:
            raise ValueError(f'journal {store} already holds {len(journal)} message(s); give '
                             f'--append to add to it, or a new path')
        batch, total = [], 0
        for timestamp, topic, msgtype, data in bag_rows(paths, namespace):
            batch.append((topic, msgtype, data, timestamp))
            if len(batch) >= 10_000:
                total += journal.append_many(batch)
                batch = []
        total += journal.append_many(batch)
    return total


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--store', required=True, help='journal file to write (memory `store`)')
    parser.add_argument('--append', action='store_true',
                        help='add to an existing non-empty journal')
    parser.add_argument('--namespace', default='/',
                        help='namespace the recorded graph ran in (default: /)')
    parser.add_argument('bags', nargs='+',
                        help='rosbag2 directories (MCAP or sqlite3) or .mcap / .db3 files')
    args = parser.parse_args(argv)
    started = time.perf_counter()
    try:
        count = rebuild(args.store, args.bags, args.append, args.namespace)
    except (BagError, ValueError, FileNotFoundError) as err:
        print(f'rebuild: {err}', file=sys.stderr)
        return 2
    print(f'rebuild: {count} message(s) from {len(args.bags)} bag(s) appended to {args.store} '
          f'in {time.perf_counter() - started:.1f} s')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
