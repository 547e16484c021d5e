"""StreamReport: what perception says about its streams, one line per period."""

from tli_perception.stream_report import StreamReport


def make() -> StreamReport:
    return StreamReport({'color': '/c', 'depth': '/d', 'camera_info': '/i', 'weight': '/w'},
                        required=('color', 'depth', 'camera_info'))


def test_status_names_what_is_awaited_and_why_and_only_when_it_changes():
    report = make()
    line = report.status({'color': 0, 'depth': 1})
    assert line == ('waiting for color /c (no publisher), depth /d (1 publisher, nothing '
                    'received), camera_info /i (no publisher)')
    assert report.status({'color': 0, 'depth': 1}) is None        # unchanged: said once
    report.received('depth')
    assert report.status({'color': 0, 'depth': 1}).endswith('; have depth')
    for stream in ('color', 'camera_info'):
        report.received(stream)
    assert report.status({}) == 'receiving color /c, depth /d, camera_info /i'


def test_a_quiet_period_says_nothing_and_a_lossy_one_one_line():
    report = make()
    for _ in range(30):
        for stream in ('color', 'depth', 'camera_info'):
            report.received(stream)
        report.observed()
    assert report.summary(5.0) == (None, [])
    report.received('color', lost_before=4)       # 4 whole sets vanished ...
    report.received('depth', lost_before=4)
    report.received('camera_info', lost_before=4)
    report.incomplete_sets(2)                     # ... and 2 came without a message
    report.fell_behind()
    line, lossy = report.summary(5.0)
    assert line.startswith('last 5 s: 4 frame set(s) lost before perception (messages '
                           "missing by the publishers' sequence numbers: camera_info 4, "
                           'color 4, depth 4); 1 set(s) dropped on purpose'), line
    assert lossy == ['camera_info', 'color', 'depth']
    assert report.sets_lost == 4 and report.lost('color') == 4
    report.incomplete_sets(2)                     # the same total again: nothing new
    assert report.summary(5.0) == (None, [])
    report.incomplete_sets(5)
    line, lossy = report.summary(5.0)
    assert line.startswith('last 5 s: 3 frame set(s) lost before perception;') and not lossy
    assert report.sets_lost == 7


def test_a_stream_that_delivers_nothing_while_the_others_flow_is_starved():
    report = make()
    publishers = {'color': 1, 'depth': 1, 'camera_info': 1}
    for _ in range(9):
        report.received('camera_info')
    assert report.starved(publishers) == []          # too early to tell
    report.received('camera_info')
    report.received('depth')
    assert report.starved(publishers) == ['color']
    assert report.starved({'depth': 1, 'camera_info': 1}) == []   # no publisher: not lost


def test_sets_that_never_completed_name_the_stream_they_lacked():
    report = make()
    report.incomplete_sets(3, {'depth': 3})
    line, lossy = report.summary(1.0)
    assert line.startswith('last 1 s: 3 frame set(s) lost before perception (sets that never '
                           'completed, without: depth 3)'), line
    assert lossy == ['depth']
    report.incomplete_sets(3, {'depth': 3})       # nothing new
    assert report.summary(1.0) == (None, [])
