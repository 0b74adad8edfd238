"""The rig description on the graph: the rig publishes it latched, every other node subscribes.

Decoding is defensive: a message that is not a valid description reaches the
callback as ``(None, reason)``, for the node to count and report; it is never
an exception in the executor.
"""

from __future__ import annotations

from typing import Callable

from std_msgs.msg import String

from ..errors import ConfigError
from ..rig_description import RigDescription, decode, encode
from ..topics import RIG_DESCRIPTION_TOPIC
from .qos import LATCHED_QOS

__all__ = ["publish_rig_description", "subscribe_rig_description"]


def publish_rig_description(node, description: RigDescription):
    """Publish ``description`` on ``/rig/description`` (transient local); returns the publisher (keep it)."""
    publisher = node.create_publisher(String, RIG_DESCRIPTION_TOPIC, LATCHED_QOS)
    publisher.publish(String(data=encode(description)))
    return publisher


def subscribe_rig_description(node, callback: Callable[[RigDescription | None, str | None], None]):
    """Subscribe ``/rig/description``; ``callback(description, None)`` or ``callback(None, reason)``."""

    def on_message(msg: String) -> None:
        try:
            description = decode(msg.data)
        except ConfigError as err:
            callback(None, str(err))
            return
        callback(description, None)

    return node.create_subscription(String, RIG_DESCRIPTION_TOPIC, on_message, LATCHED_QOS)
