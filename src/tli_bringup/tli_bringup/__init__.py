"""Runs the TLI graph (separate processes or composed), records the bag, demo and experiments."""
