"""Taking what a subscription holds in one callback, instead of an executor round per message.

An rclpy executor spends more on one round (wait set, task, dispatch) than a recorder or memory
spends on a message; under a burst a node that takes one message per round falls behind, and a
reliable KEEP_LAST publisher overwrites what it has not acknowledged. `drain` takes, after the
message a callback got, up to `limit` more straight from the middleware (the executor's own
take call, on the subscription's handle).
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

from rclpy.exceptions import InvalidHandle

DRAIN = 1000            # messages taken per callback at most (the other callbacks' turn then)


def drain(subscription: Any, limit: int = DRAIN) -> Iterator[tuple[Any, dict | None]]:
    """(message, message info) of up to `limit` messages waiting on `subscription` (raw bytes
    for a raw subscription); nothing once it is destroyed."""
    try:
        with subscription.handle:
            for _ in range(limit):
                taken = subscription.handle.take_message(subscription.msg_type,
                                                         subscription.raw)
                if taken is None:
                    return
                yield taken[0], taken[1] if len(taken) > 1 else None
    except InvalidHandle:      # shutting down: the subscription is gone
        return
