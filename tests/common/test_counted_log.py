"""Counted log lines (no ROS): the first few of each kind, then every n-th, always counted."""

import pytest

from tli_common.counted_log import CountedLog


def test_first_then_every_nth_with_the_count():
    lines = []
    log = CountedLog(lines.append, first=3, every=10)
    logged = [log('bad', 'x') for _ in range(25)] + [log('late', 'y')]
    assert logged.count(True) == 3 + 2 + 1           # 1-3, 10, 20; and the other kind
    assert lines[0] == 'x (1 bad so far)'
    assert lines[3] == 'x (10 bad so far; the ones between are counted, not logged)'
    assert log.counts == {'bad': 25, 'late': 1}


def test_due_counts_and_leaves_the_logging_to_the_caller():
    lines = []
    log = CountedLog(lines.append, first=1, every=2)
    assert log.due('k', 'a') == 'a (1 k so far)'
    assert log.due('k', 'a') == 'a (2 k so far; the ones between are counted, not logged)'
    assert log.due('k', 'a') is None
    assert lines == [] and log.counts['k'] == 3
    with pytest.raises(ValueError):
        CountedLog(lines.append, every=0)
