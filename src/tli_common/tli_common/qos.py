"""QoS profiles shared by every TLI node (defined once, here)."""

from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy)

# Sensor streams. Each episode is a single frame set, so a dropped frame would lose evidence:
# reliable, but best-effort subscribers (viewers) can still connect to these publishers. The
# depth covers a burst of episodes collected faster than perception processes them.
SENSOR_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=64,
    reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)

# Events (observations, plans, evidence, candidates, verifications): reliable with a queue deep
# enough for a burst of several thousand (a reliable KEEP_LAST writer overwrites what a slow
# reader has not acknowledged once its history is full: the depth is what a burst may outrun;
# the middleware allocates the history as it fills, `scripts/bench_recorder.py` measures it).
EVENT_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=10000,
    reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)

# State that late joiners need (O_t, thinking state): latched.
LATCHED_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=1,
    reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)

# A reader of that state that must see every change, not only the latest (the recorder, the
# live view): the same durability, with room for a burst (a depth-1 reader keeps only the last
# of two states that arrive before its callback runs).
LATCHED_READER_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=1000,
    reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
