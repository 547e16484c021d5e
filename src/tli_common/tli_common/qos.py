"""QoS profiles shared by every TLI node (defined once, here)."""

from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy)

# Sensor streams. Each episode is a single frame set, so a dropped frame would lose evidence:
# reliable, but best-effort subscribers (viewers) can still connect to these publishers. The
# depth covers a burst of episodes collected faster than perception processes them.
SENSOR_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=64,
    reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)

# Events (observations, plans, evidence, candidates, verifications): reliable with a deep queue.
EVENT_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=200,
    reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)

# State that late joiners need (O_t, thinking state): latched.
LATCHED_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=1,
    reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
