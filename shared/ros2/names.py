"""ROS 2 names: what a topic, node or namespace name may look like, and the
fully qualified name of a topic (design.ros2.org, "Topic and Service name mapping").

Only plain names are accepted: no ``~`` (private) and no ``{}`` substitutions,
which a driver with no ROS underneath has nobody to expand.
"""

from __future__ import annotations

import re

__all__ = [
    "NAME_RULE",
    "NODE_NAME_RULE",
    "NAMESPACE_RULE",
    "is_topic_name",
    "is_node_name",
    "is_namespace",
    "fully_qualified",
]

# one token: a letter or '_' first, then letters, digits, '_'
_TOKEN = r"[A-Za-z_][A-Za-z0-9_]*"
_TOPIC = re.compile(rf"/?{_TOKEN}(?:/{_TOKEN})*")
_NODE = re.compile(_TOKEN)
_NAMESPACE = re.compile(rf"/|(?:/{_TOKEN})+")

NAME_RULE = "a ROS 2 topic name: tokens of letters, digits and '_' (not starting with a digit) joined by '/'"
NODE_NAME_RULE = "a ROS 2 node name: letters, digits and '_', not starting with a digit"
NAMESPACE_RULE = "'/' or an absolute ROS 2 namespace such as '/robot1'"


def is_topic_name(name: str) -> bool:
    """Absolute (``/imu/data``) or relative (``cmd_vel``) topic name."""
    return isinstance(name, str) and _TOPIC.fullmatch(name) is not None


def is_node_name(name: str) -> bool:
    return isinstance(name, str) and _NODE.fullmatch(name) is not None


def is_namespace(ns: str) -> bool:
    return isinstance(ns, str) and _NAMESPACE.fullmatch(ns) is not None


def fully_qualified(name: str, namespace: str = "/") -> str:
    """``cmd_vel`` in ``/robot1`` -> ``/robot1/cmd_vel``; an absolute name stays as it is."""
    if not is_topic_name(name):
        raise ValueError(f"topic name {name!r} is not {NAME_RULE}")
    if not is_namespace(namespace):
        raise ValueError(f"namespace {namespace!r} is not {NAMESPACE_RULE}")
    if name.startswith("/"):
        return name
    return f"{namespace.rstrip('/')}/{name}"
