"""Lost messages counted from publication sequence numbers."""

from tli_common.sequence import SequenceGaps


def info(seq):
    return {'publication_sequence_number': seq, 'received_timestamp': 1}


def test_gaps_of_one_publisher_are_lost_messages_per_stream():
    gaps = SequenceGaps()
    assert [gaps.see('color', info(s)) for s in (1, 2, 5, 6, 10)] == [0, 0, 2, 0, 3]
    assert gaps.see('depth', info(7)) == 0 and gaps.see('depth', info(9)) == 1
    assert gaps.lost == {'color': 5, 'depth': 1} and gaps.total == 6


def test_a_restarted_publisher_several_publishers_and_no_numbers_count_nothing():
    gaps = SequenceGaps()
    for s in (1, 2, 3):
        gaps.see('color', info(s))
    assert gaps.see('color', info(1)) == 0            # restarted: starts over
    assert gaps.see('color', info(3)) == 1
    assert gaps.see('color', info(9), publishers=2) == 0      # interleaved numbers
    assert gaps.see('color', info(12)) == 0           # the first again after that
    assert gaps.see('color', None) == 0 and gaps.see('color', {}) == 0
    assert gaps.see('color', info(None)) == 0
    assert gaps.total == 1


def test_publisher_counts_are_asked_at_most_once_per_max_age_per_topic():
    from tli_common.sequence import PublisherCounts

    asked = []
    now = [0.0]
    counts = PublisherCounts(lambda topic: asked.append(topic) or len(asked), max_age=1.0,
                             clock=lambda: now[0])
    assert [counts('a'), counts('a'), counts('b')] == [1, 1, 2]
    now[0] = 0.9
    assert counts('a') == 1 and asked == ['a', 'b']
    now[0] = 1.5
    assert counts('a') == 3 and asked == ['a', 'b', 'a']
