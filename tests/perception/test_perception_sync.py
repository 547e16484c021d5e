"""The stamp synchronizer, without ROS."""

import pytest

from tli_perception.sync import StampSynchronizer

REQUIRED = ('color', 'depth', 'info')


def feed(sync, stream, stamp):
    return sync.add(stream, stamp, f'{stream}@{stamp}')


def test_complete_set_is_emitted_once():
    sync = StampSynchronizer(REQUIRED)
    assert feed(sync, 'color', 10) == []
    assert feed(sync, 'depth', 10) == []
    (synced,) = feed(sync, 'info', 10)
    assert synced.stamp_ns == 10 and synced.missing == ()
    assert dict(synced.messages) == {'color': 'color@10', 'depth': 'depth@10', 'info': 'info@10'}
    assert feed(sync, 'color', 10) == [] and feed(sync, 'info', 10) == []
    assert sync.late == 2 and sync.emitted == 1 and sync.pending == 0


def test_other_stamps_do_not_mix():
    sync = StampSynchronizer(REQUIRED)
    feed(sync, 'color', 1)
    feed(sync, 'depth', 2)
    assert feed(sync, 'info', 1) == []
    assert sync.pending == 2


def test_out_of_order_arrival():
    sync = StampSynchronizer(REQUIRED)
    out = []
    for stream, stamp in [('color', 2), ('depth', 1), ('info', 2), ('color', 1),
                          ('info', 1), ('depth', 2)]:
        out += feed(sync, stream, stamp)
    assert [s.stamp_ns for s in out] == [1, 2]
    for synced in out:
        assert all(m.endswith(f'@{synced.stamp_ns}') for m in synced.messages.values())


def test_latest_message_of_a_stream_wins():
    sync = StampSynchronizer(REQUIRED)
    feed(sync, 'color', 5)
    sync.add('color', 5, 'newer')
    feed(sync, 'depth', 5)
    (synced,) = feed(sync, 'info', 5)
    assert synced.messages['color'] == 'newer'


def test_bounded_buffer_drops_the_oldest():
    sync = StampSynchronizer(REQUIRED, max_pending=3)
    for stamp in range(1, 6):
        feed(sync, 'color', stamp)
    assert sync.pending == 3 and sync.dropped == 2
    # The dropped stamps 1 and 2 never come back, even when their data turn up late.
    feed(sync, 'depth', 1)
    assert feed(sync, 'info', 1) == []
    assert sync.late == 2
    feed(sync, 'depth', 5)
    assert [s.stamp_ns for s in feed(sync, 'info', 5)] == [5]


def test_message_older_than_a_full_buffer_is_dropped():
    sync = StampSynchronizer(REQUIRED, max_pending=2)
    feed(sync, 'color', 10)
    feed(sync, 'color', 11)
    feed(sync, 'color', 3)
    assert sync.dropped == 1 and sync.pending == 2
    feed(sync, 'depth', 10)
    assert [s.stamp_ns for s in feed(sync, 'info', 10)] == [10]


def test_optional_stream_present_in_time():
    sync = StampSynchronizer(REQUIRED, optional=('weight',), grace_messages=3)
    feed(sync, 'color', 7)
    feed(sync, 'depth', 7)
    assert feed(sync, 'info', 7) == []
    assert sync.waiting() == [7]
    (synced,) = feed(sync, 'weight', 7)
    assert synced.missing == () and synced.messages['weight'] == 'weight@7'


def test_optional_stream_arriving_first():
    sync = StampSynchronizer(REQUIRED, optional=('episode', 'weight'))
    feed(sync, 'episode', 7)
    feed(sync, 'weight', 7)
    feed(sync, 'color', 7)
    feed(sync, 'depth', 7)
    (synced,) = feed(sync, 'info', 7)
    assert set(synced.messages) == set(REQUIRED) | {'episode', 'weight'}


def test_optional_stream_grace_counts_messages():
    sync = StampSynchronizer(REQUIRED, optional=('weight',), grace_messages=2)
    for stream in REQUIRED:
        feed(sync, stream, 7)
    assert feed(sync, 'color', 8) == []
    (synced,) = feed(sync, 'depth', 8)
    assert synced.stamp_ns == 7 and synced.missing == ('weight',)
    assert 'weight' not in synced.messages
    assert feed(sync, 'weight', 7) == [] and sync.late == 1


def test_zero_grace_emits_without_waiting():
    sync = StampSynchronizer(REQUIRED, optional=('weight',), grace_messages=0)
    feed(sync, 'color', 1)
    feed(sync, 'depth', 1)
    (synced,) = feed(sync, 'info', 1)
    assert synced.missing == ('weight',)


def test_disabled_stream_is_not_waited_for_and_rejected():
    sync = StampSynchronizer(REQUIRED)
    for stream in REQUIRED[:-1]:
        feed(sync, stream, 1)
    assert len(feed(sync, 'info', 1)) == 1
    with pytest.raises(ValueError, match='unknown stream'):
        feed(sync, 'weight', 1)


def test_eviction_emits_a_set_that_only_lacks_optional_streams():
    sync = StampSynchronizer(REQUIRED, optional=('weight',), max_pending=2, grace_messages=100)
    for stream in REQUIRED:
        feed(sync, stream, 1)
    feed(sync, 'color', 2)
    (synced,) = feed(sync, 'color', 3)
    assert synced.stamp_ns == 1 and synced.missing == ('weight',)
    assert sync.dropped == 0


def test_release_and_flush_end_the_grace():
    sync = StampSynchronizer(REQUIRED, optional=('weight',), grace_messages=100)
    for stamp in (1, 2, 3):
        for stream in REQUIRED:
            feed(sync, stream, stamp)
    assert sync.waiting() == [1, 2, 3]
    assert [s.stamp_ns for s in sync.release([2, 99])] == [2]
    assert [s.stamp_ns for s in sync.flush()] == [1, 3]
    assert sync.waiting() == [] and sync.pending == 0


def test_deterministic_for_the_same_arrival_order():
    arrivals = [('color', 3), ('weight', 1), ('depth', 3), ('color', 1), ('info', 3),
                ('depth', 1), ('info', 1), ('color', 2), ('depth', 2), ('info', 2)]

    def run():
        sync = StampSynchronizer(REQUIRED, optional=('weight',), grace_messages=2)
        return [(s.stamp_ns, s.missing) for a in arrivals for s in feed(sync, *a)], sync.waiting()

    assert run() == run() == ([(1, ()), (3, ('weight',))], [2])


@pytest.mark.parametrize('kwargs', [
    {'required': ()},
    {'required': ('a', 'a')},
    {'required': ('a',), 'optional': ('a',)},
    {'required': ('a',), 'max_pending': 0},
    {'required': ('a',), 'grace_messages': -1},
])
def test_bad_configuration_raises(kwargs):
    with pytest.raises(ValueError):
        StampSynchronizer(**kwargs)


def test_slop_joins_nearby_stamps_under_the_first_required_streams_stamp():
    sync = StampSynchronizer(REQUIRED, slop_ns=5)
    assert feed(sync, 'depth', 103) == []            # depth first, 3 ns after the colour
    assert feed(sync, 'color', 100) == []
    (synced,) = feed(sync, 'info', 101)
    assert synced.stamp_ns == 100                    # the colour image's stamp
    assert dict(synced.messages) == {'color': 'color@100', 'depth': 'depth@103',
                                     'info': 'info@101'}
    assert feed(sync, 'depth', 104) == [] and sync.late == 1   # within the slop of a done set
    feed(sync, 'color', 200)
    feed(sync, 'depth', 210)                          # beyond the slop: a set of its own
    assert sync.pending == 2


def test_slop_takes_the_nearest_set_that_lacks_the_stream():
    sync = StampSynchronizer(REQUIRED, slop_ns=10)
    feed(sync, 'color', 100)
    feed(sync, 'color', 108)
    feed(sync, 'depth', 107)                          # nearer to 108
    (synced,) = feed(sync, 'info', 108)
    assert synced.stamp_ns == 108 and synced.messages['depth'] == 'depth@107'
    with pytest.raises(ValueError, match='slop_ns'):
        StampSynchronizer(REQUIRED, slop_ns=-1)


def test_the_wall_clock_net_waits_while_messages_still_come():
    """A set waiting for its scale reading is released by a timer tick only after a whole
    period in which nothing arrived: a receiver that falls behind (its messages still queued)
    keeps the readings, a stream that went silent does not hold a set back for ever."""
    sync = StampSynchronizer(REQUIRED, optional=('weight',), grace_messages=100)
    for stream in REQUIRED:
        feed(sync, stream, 1)
    assert sync.quiet_tick() == []                # the messages of set 1 came in this period
    feed(sync, 'color', 2)                        # a slow period, but not a silent one
    assert sync.quiet_tick() == []
    (synced,) = feed(sync, 'weight', 1)
    assert synced.stamp_ns == 1 and synced.missing == ()
    for stream in REQUIRED[1:]:
        feed(sync, stream, 2)
    assert sync.quiet_tick() == []                # set 2 only now waits for its reading
    (released,) = sync.quiet_tick()               # a whole period without any message
    assert released.stamp_ns == 2 and released.missing == ('weight',)
    assert sync.quiet_tick() == [] and sync.waiting() == []


def test_a_dropped_set_counts_the_streams_it_lacked():
    sync = StampSynchronizer(required=('color', 'depth', 'info'), max_pending=2)
    for stamp in (1, 2, 3, 4):
        sync.add('color', stamp, 'c')
        sync.add('info', stamp, 'i')
    assert sync.dropped == 2 and sync.missing == {'depth': 2}
