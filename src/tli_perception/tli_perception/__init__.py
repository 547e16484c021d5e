"""Perception node: turns camera, depth and scale data into named candidate features."""
