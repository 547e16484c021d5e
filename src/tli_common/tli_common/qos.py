"""QoS profiles shared by every TLI node (defined once, here)."""

from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy)

# Sensor streams. Each episode is a single frame set, so a dropped frame would lose evidence:
# reliable, but best-effort subscribers (viewers) can still connect to these publishers. The
# depth covers a burst of episodes collected faster than perception processes them.
SENSOR_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=64,
    reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)

# Events (observations, labels, plans, evidence, candidates, verifications, executions): what
# their writers offer and what the readers that keep them (memory, the recorder) ask for.
# Reliable with a queue deep enough for a burst of several thousand (a reliable KEEP_LAST writer
# overwrites what a slow reader has not acknowledged once its history is full: the depth is
# what a burst may outrun; the middleware allocates the history as it fills,
# `scripts/bench_recorder.py` measures it). Durable (TRANSIENT_LOCAL): a keeping reader that
# matches a writer late gets the writer's history (up to the depth) - memory restarted after a
# crash, a subscription the far side of a lossy link discovered after the first events, a link
# down longer than the DDS lease (the reader then resumes after the last sample it had: Fast
# DDS keeps that record when a writer is lost by lease). A TRANSIENT_LOCAL reader does not
# match a VOLATILE writer: whoever publishes these topics offers this profile.
EVENT_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=10000,
    reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)

# A reader of events that wants only what happens from now on (drivers, thinking, perception,
# the recognition stream, the live view): volatile, so a late joiner is not flooded with a
# writer's history; it matches EVENT_QOS writers and volatile ones alike.
EVENT_LIVE_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=10000,
    reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)

# State that late joiners need (O_t, thinking state): latched.
LATCHED_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=1,
    reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)

# The writer of that state: a reliable KEEP_LAST writer replaces a sample that a reader has not
# acknowledged yet once its history is full, so a depth-1 writer loses every state that a lossy
# link delays past the next one. This depth is the states a link may hold unacknowledged; a
# late joiner gets them too, and a depth-1 reader (LATCHED_QOS) keeps the newest.
LATCHED_WRITER_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=20,
    reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)

# A reader of that state that must see every change, not only the latest (the recorder, the
# live view): the same durability, with room for a burst (a depth-1 reader keeps only the last
# of two states that arrive before its callback runs).
LATCHED_READER_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=1000,
    reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
