"""Shared plain-Python helpers of TLI: QoS profiles, message <-> core conversion, rosbag2
recording."""
