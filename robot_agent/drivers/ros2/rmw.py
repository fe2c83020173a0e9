"""A ROS 2 node over zenoh as rmw_zenoh_cpp makes one, with no ROS underneath.

The formats are :mod:`shared.ros2.rmw_zenoh`'s (pure); this module declares
them on an open zenoh session:

* :class:`RmwNode`: the node's liveliness token (``NN``), held while it lives,
  so ``ros2 node list`` shows it;
* :meth:`RmwNode.publisher`: a publisher on the topic's data key with its
  ``MP`` token; every :meth:`RmwPublisher.put` carries rmw_zenoh's 33-byte
  attachment (sequence number from 1, source timestamp, the publisher's GID);
* :meth:`RmwNode.subscription`: a subscriber on the data key with its ``MS``
  token; the callback gets the zenoh sample (payload = CDR bytes).

Callbacks run on zenoh's threads: they must only hand over (docs/zenoh.md).
Node and entity ids are one counter per node object (rmw_zenoh_cpp counts per
context; only uniqueness within the session matters). GIDs are
:meth:`Gid.for_token` of the entity's token: stable across restarts.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from typing import Any

import zenoh

from shared.ros2.rmw_zenoh import (
    DEFAULT_QOS,
    Attachment,
    EntityKind,
    Gid,
    Qos,
    data_key,
    entity_token,
    node_token,
)
from shared.ros2.types import type_hash

__all__ = ["RmwNode", "RmwPublisher", "RmwSubscription"]


class RmwPublisher:
    """One ROS 2 publisher: its data key, token, GID and sequence counter."""

    def __init__(self, session: zenoh.Session, key: str, token: str, *, typename: str, topic: str,
                 congestion_control: zenoh.CongestionControl, priority: zenoh.Priority, express: bool,
                 clock_ns: Callable[[], int]) -> None:
        self.key, self.token, self.typename, self.topic = key, token, typename, topic
        self.gid = Gid.for_token(token)
        self._clock_ns = clock_ns
        self._lock = threading.Lock()  # the sequence number and the put go together
        self.sequence_number = 0  # of the last sample put; rmw_zenoh_cpp's first is 1
        self._pub = session.declare_publisher(key, congestion_control=congestion_control, priority=priority,
                                              express=express)
        self._token = session.liveliness().declare_token(token)

    def put(self, cdr: bytes) -> int:
        """Publish CDR bytes with the attachment; returns the sample's sequence number."""
        with self._lock:
            self.sequence_number += 1
            attachment = Attachment(self.sequence_number, self._clock_ns(), self.gid).encode()
            self._pub.put(cdr, attachment=attachment)
            return self.sequence_number

    def close(self) -> None:
        for entity in (self._token, self._pub):
            try:
                entity.undeclare()
            except zenoh.ZError:
                pass  # the session closed first


class RmwSubscription:
    """One ROS 2 subscription: a subscriber on the data key and its token."""

    def __init__(self, session: zenoh.Session, key: str, token: str, callback: Callable[[zenoh.Sample], Any],
                 *, typename: str, topic: str) -> None:
        self.key, self.token, self.typename, self.topic = key, token, typename, topic
        self._sub = session.declare_subscriber(key, callback)
        self._token = session.liveliness().declare_token(token)

    def close(self) -> None:
        for entity in (self._token, self._sub):
            try:
                entity.undeclare()
            except zenoh.ZError:
                pass


class RmwNode:
    """A ROS 2 node on ``session``: its token at once, then publishers and subscriptions.

    ``domain_id``, ``namespace`` and ``node_name`` as the ROS graph shows them; topic
    names may be relative (resolved in ``namespace``). Close it (or the session) to
    take every token away.
    """

    def __init__(self, session: zenoh.Session, domain_id: int, node_name: str, namespace: str = "/",
                 *, enclave: str = "/", clock_ns: Callable[[], int] = time.time_ns) -> None:
        self.session = session
        self.domain_id, self.node_name, self.namespace, self.enclave = domain_id, node_name, namespace, enclave
        self.zid = str(session.info.zid())
        self.node_id = 0
        self._next_entity = 1
        self._clock_ns = clock_ns
        self.token = node_token(domain_id, self.zid, self.node_id, node_name, namespace, enclave)
        self._token = session.liveliness().declare_token(self.token)
        self._entities: list[RmwPublisher | RmwSubscription] = []

    def _entity(self, kind: EntityKind, topic: str, typename: str, qos: Qos) -> tuple[str, str]:
        h = type_hash(typename)
        key = data_key(self.domain_id, topic, typename, h, self.namespace)
        token = entity_token(kind, self.domain_id, self.zid, self.node_id, self._next_entity, self.node_name,
                             topic, typename, h, qos, self.namespace, self.enclave)
        self._next_entity += 1
        return key, token

    def publisher(self, topic: str, typename: str, qos: Qos = DEFAULT_QOS, *,
                  congestion_control: zenoh.CongestionControl = zenoh.CongestionControl.DROP,
                  priority: zenoh.Priority = zenoh.Priority.DATA, express: bool = False) -> RmwPublisher:
        key, token = self._entity(EntityKind.PUBLISHER, topic, typename, qos)
        pub = RmwPublisher(self.session, key, token, typename=typename, topic=topic,
                           congestion_control=congestion_control, priority=priority, express=express,
                           clock_ns=self._clock_ns)
        self._entities.append(pub)
        return pub

    def subscription(self, topic: str, typename: str, callback: Callable[[zenoh.Sample], Any],
                     qos: Qos = DEFAULT_QOS) -> RmwSubscription:
        key, token = self._entity(EntityKind.SUBSCRIPTION, topic, typename, qos)
        sub = RmwSubscription(self.session, key, token, callback, typename=typename, topic=topic)
        self._entities.append(sub)
        return sub

    def tokens(self) -> list[str]:
        """Every token this node holds: its own, then its entities' in declaration order."""
        return [self.token, *(e.token for e in self._entities)]

    def close(self) -> None:
        for entity in reversed(self._entities):
            entity.close()
        self._entities.clear()
        try:
            self._token.undeclare()
        except zenoh.ZError:
            pass
