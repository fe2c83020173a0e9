"""rmw_zenoh's wire format, as its design document states it (pure, no zenoh).

Source: ros2/rmw_zenoh ``docs/design.md`` (the rolling branch, 2025; the same
format as the rmw_zenoh_cpp 0.2 releases for Jazzy), sections named below, and
``rmw_zenoh_cpp/src/detail/liveliness_utils.cpp`` where the document defers to
the code (the QoS chunk: "see the ``qos_to_keyexpr`` function"). docs/ros2.md
lists what was checked against what.

* Data key ("Topic and Service name mapping to Zenoh key expressions"):
  ``<domain_id>/<fully_qualified_name>/<type_name>/<type_hash>`` with the
  leading '/' of the name dropped, e.g.
  ``0/chatter/std_msgs::msg::dds_::String_/RIHS01_df66…``.
* Attachment of every sample ("Publishers"): int64 sequence number LE, int64
  source timestamp (ns since the UNIX epoch) LE, one byte 16, the 16-byte GID.
* Liveliness tokens ("Graph Cache"): ``@ros2_lv/<domain_id>/<session_id>/
  <node_id>/<node_id|entity_id>/<NN|MP|MS|SS|SC>/<enclave>/<namespace>/
  <node_name>[/<topic>/<type_name>/<type_hash>/<qos>]`` with every '/' inside
  a name replaced by '%' ("mangled"), '%' alone for the root namespace.
"""

from __future__ import annotations

import enum
import hashlib
import random
import re
import struct
from dataclasses import dataclass

from shared.ros2.names import NAMESPACE_RULE, NODE_NAME_RULE, fully_qualified, is_namespace, is_node_name

__all__ = [
    "ADMIN_SPACE",
    "GID_SIZE",
    "ATTACHMENT_SIZE",
    "EntityKind",
    "Reliability",
    "Durability",
    "History",
    "Qos",
    "DEFAULT_QOS",
    "SENSOR_QOS",
    "AttachmentError",
    "Attachment",
    "Gid",
    "dds_type_name",
    "mangle",
    "demangle",
    "data_key",
    "qos_keyexpr",
    "node_token",
    "entity_token",
    "graph_subscription_key",
]

ADMIN_SPACE = "@ros2_lv"  # design.md, "Graph Cache": a hermetic namespace, never matched by '*' or '**'
GID_SIZE = 16  # RMW_GID_STORAGE_SIZE; design.md "Publishers": "currently always 16"
_ATTACHMENT = struct.Struct("<qqB")  # int64 seq LE, int64 source timestamp ns LE, GID length byte
ATTACHMENT_SIZE = _ATTACHMENT.size + GID_SIZE  # 33 bytes
_SLASH_REPLACEMENT = "%"
_INT64 = (-(2**63), 2**63 - 1)
_ZID = re.compile(r"[0-9a-f]{1,32}")  # a zenoh session id as its str(): lowercase hex


class EntityKind(str, enum.Enum):
    """The ``<entity_kind>`` chunk of a liveliness token (design.md, "Graph Cache")."""

    NODE = "NN"
    PUBLISHER = "MP"
    SUBSCRIPTION = "MS"
    SERVICE_SERVER = "SS"
    SERVICE_CLIENT = "SC"


# rmw/types.h enum values: what qos_to_keyexpr writes as decimal numbers.
class Reliability(enum.IntEnum):
    SYSTEM_DEFAULT = 0
    RELIABLE = 1
    BEST_EFFORT = 2


class Durability(enum.IntEnum):
    SYSTEM_DEFAULT = 0
    TRANSIENT_LOCAL = 1
    VOLATILE = 2


class History(enum.IntEnum):
    SYSTEM_DEFAULT = 0
    KEEP_LAST = 1
    KEEP_ALL = 2


@dataclass(frozen=True)
class Qos:
    """The QoS an entity announces in its token. Deadline, lifespan and
    liveliness are always rmw_zenoh's defaults (infinite, infinite, automatic):
    rmw_zenoh implements none of the others (design.md, "Quality of Service")."""

    reliability: Reliability = Reliability.RELIABLE
    durability: Durability = Durability.VOLATILE
    history: History = History.KEEP_LAST
    depth: int = 42  # rmw_zenoh's default depth (qos.cpp: "we set the depth to 42")

    def __post_init__(self) -> None:
        if self.history is History.KEEP_LAST and not 1 <= self.depth <= 2**31 - 1:
            raise ValueError(f"QoS depth {self.depth} must be at least 1 with KEEP_LAST")


# rmw_zenoh_cpp's QoS::default_qos(): the values qos_to_keyexpr leaves out
DEFAULT_QOS = Qos()
# a latest-wins sensor stream (rclcpp's SensorDataQoS: best effort, keep last 5)
SENSOR_QOS = Qos(reliability=Reliability.BEST_EFFORT, depth=5)


def qos_keyexpr(qos: Qos) -> str:
    """The compact QoS chunk, as ``qos_to_keyexpr`` in liveliness_utils.cpp writes it:
    ``<reliability>:<durability>:<history>,<depth>:<deadline s>,<ns>:<lifespan s>,<ns>:
    <liveliness>,<lease s>,<ns>``, each part empty where it equals rmw_zenoh's default.
    KEEP_LAST depth 7, the rest default: ``::,7:,:,:,,`` (design.md's talker)."""

    def part(value: int, default: int) -> str:
        return "" if value == default else str(int(value))

    d = DEFAULT_QOS
    return (
        f"{part(qos.reliability, d.reliability)}:"
        f"{part(qos.durability, d.durability)}:"
        f"{part(qos.history, d.history)},{part(qos.depth, d.depth)}:"
        ",:"  # deadline: infinite (default)
        ",:"  # lifespan: infinite (default)
        ",,"  # liveliness AUTOMATIC, lease infinite (defaults)
    )


# ---------------------------------------------------------------- names and keys


def dds_type_name(typename: str) -> str:
    """``geometry_msgs/msg/Twist`` -> ``geometry_msgs::msg::dds_::Twist_`` (the CDR type name)."""
    parts = typename.split("/")
    if len(parts) != 3 or parts[1] not in ("msg", "srv") or not all(parts):
        raise ValueError(f"type name {typename!r} is not 'package/msg/Name'")
    pkg, kind, name = parts
    return f"{pkg}::{kind}::dds_::{name}_"


def mangle(name: str) -> str:
    """'/' -> '%' (liveliness_utils.cpp ``mangle_name``); ``/`` alone becomes ``%``."""
    return name.replace("/", _SLASH_REPLACEMENT)


def demangle(chunk: str) -> str:
    return chunk.replace(_SLASH_REPLACEMENT, "/")


def _check_domain(domain_id: int) -> None:
    if isinstance(domain_id, bool) or not isinstance(domain_id, int) or domain_id < 0:
        raise ValueError(f"domain id {domain_id!r} must be a whole number >= 0")


def _check_type_hash(type_hash: str) -> None:
    # RIHS01_ + 64 hex digits; anything else must still be one key chunk
    if not type_hash or any(c in type_hash for c in "/*$?#"):
        raise ValueError(f"type hash {type_hash!r} is not one key expression chunk")


def data_key(domain_id: int, topic: str, typename: str, type_hash: str, namespace: str = "/") -> str:
    """The key a publisher puts on and a subscription declares (design.md,
    "Topic and Service name mapping to Zenoh key expressions"):
    ``data_key(0, "/chatter", "std_msgs/msg/String", h)`` ->
    ``0/chatter/std_msgs::msg::dds_::String_/<h>``. A relative topic name is
    resolved in ``namespace`` first."""
    _check_domain(domain_id)
    _check_type_hash(type_hash)
    fqn = fully_qualified(topic, namespace)
    return f"{domain_id}/{fqn.strip('/')}/{dds_type_name(typename)}/{type_hash}"


def _node_chunks(
    domain_id: int, zid: str, node_id: int, entity_id: int, kind: EntityKind, namespace: str, node_name: str,
    enclave: str,
) -> list[str]:
    _check_domain(domain_id)
    if not isinstance(zid, str) or not _ZID.fullmatch(zid):
        raise ValueError(f"session id {zid!r} is not a zenoh id (1-32 lowercase hex digits)")
    for what, n in (("node id", node_id), ("entity id", entity_id)):
        if isinstance(n, bool) or not isinstance(n, int) or n < 0:
            raise ValueError(f"{what} {n!r} must be a whole number >= 0")
    if not is_namespace(namespace):
        raise ValueError(f"namespace {namespace!r} is not {NAMESPACE_RULE}")
    if not is_node_name(node_name):
        raise ValueError(f"node name {node_name!r} is not {NODE_NAME_RULE}")
    if not is_namespace(enclave):
        raise ValueError(f"enclave {enclave!r} is not {NAMESPACE_RULE}")
    return [
        ADMIN_SPACE, str(domain_id), zid, str(node_id), str(entity_id), kind.value,
        mangle(enclave), mangle(namespace), mangle(node_name),
    ]


def node_token(domain_id: int, zid: str, node_id: int, node_name: str, namespace: str = "/", enclave: str = "/") -> str:
    """A node's liveliness token (design.md, "Graph Cache"); the node id appears
    twice: ``@ros2_lv/0/<zid>/0/0/NN/%/%/listener``."""
    return "/".join(_node_chunks(domain_id, zid, node_id, node_id, EntityKind.NODE, namespace, node_name, enclave))


def entity_token(
    kind: EntityKind,
    domain_id: int,
    zid: str,
    node_id: int,
    entity_id: int,
    node_name: str,
    topic: str,
    typename: str,
    type_hash: str,
    qos: Qos = DEFAULT_QOS,
    namespace: str = "/",
    enclave: str = "/",
) -> str:
    """A publisher's (MP), subscription's (MS), service's (SS) or client's (SC)
    liveliness token (design.md, "Graph Cache"): the node's chunks, then the
    mangled fully qualified topic name, the DDS type name, the type hash and
    the QoS chunk."""
    if kind is EntityKind.NODE:
        raise ValueError("a node's token has no topic: use node_token")
    _check_type_hash(type_hash)
    chunks = _node_chunks(domain_id, zid, node_id, entity_id, kind, namespace, node_name, enclave)
    chunks += [mangle(fully_qualified(topic, namespace)), dds_type_name(typename), type_hash, qos_keyexpr(qos)]
    return "/".join(chunks)


def graph_subscription_key(domain_id: int) -> str:
    """What rmw_zenoh subscribes to (and queries) to learn the graph of a domain."""
    _check_domain(domain_id)
    return f"{ADMIN_SPACE}/{domain_id}/**"


# ---------------------------------------------------------------- GIDs and attachments


@dataclass(frozen=True)
class Gid:
    """A 16-byte entity GID. rmw_zenoh_cpp makes it from the XXH3-128 hash of
    the entity's liveliness token; no receiver recomputes it (it is carried in
    the attachment and reported as the sample's publisher GID), so any 16 bytes
    unique per publisher will do. Make one from explicit bytes, a seeded
    generator, or a token (BLAKE2b-128 of it: stable across restarts)."""

    value: bytes

    def __post_init__(self) -> None:
        if not isinstance(self.value, bytes) or len(self.value) != GID_SIZE:
            raise ValueError(f"a GID is exactly {GID_SIZE} bytes, not {self.value!r}")

    @classmethod
    def random(cls, rng: random.Random) -> Gid:
        """From a generator the caller seeded (tests: ``random.Random(7)``)."""
        return cls(rng.randbytes(GID_SIZE))

    @classmethod
    def for_token(cls, token: str) -> Gid:
        return cls(hashlib.blake2b(token.encode("utf-8"), digest_size=GID_SIZE).digest())

    def __str__(self) -> str:  # as `ros2 topic info -v` prints a GID
        return ".".join(f"{b:02x}" for b in self.value)


class AttachmentError(ValueError):
    """An attachment that is not rmw_zenoh's 33 bytes; the text says what is wrong."""


@dataclass(frozen=True)
class Attachment:
    """The attachment rmw_zenoh puts on every sample (design.md, "Publishers")."""

    sequence_number: int  # rmw_zenoh_cpp's publisher counts from 1
    source_timestamp_ns: int  # ns since the UNIX epoch, at publishing
    gid: Gid

    def __post_init__(self) -> None:
        for what, v in (("sequence number", self.sequence_number), ("source timestamp", self.source_timestamp_ns)):
            if isinstance(v, bool) or not isinstance(v, int) or not _INT64[0] <= v <= _INT64[1]:
                raise AttachmentError(f"attachment {what} {v!r} is not an int64")

    def encode(self) -> bytes:
        return _ATTACHMENT.pack(self.sequence_number, self.source_timestamp_ns, GID_SIZE) + self.gid.value

    @classmethod
    def decode(cls, data: bytes | bytearray | memoryview) -> Attachment:
        data = bytes(data)
        if len(data) != ATTACHMENT_SIZE:
            raise AttachmentError(f"attachment of {len(data)} bytes; rmw_zenoh's has {ATTACHMENT_SIZE}")
        seq, stamp, gid_len = _ATTACHMENT.unpack_from(data)
        if gid_len != GID_SIZE:
            raise AttachmentError(f"attachment GID length byte is {gid_len}; rmw_zenoh's is {GID_SIZE}")
        return cls(seq, stamp, Gid(data[_ATTACHMENT.size :]))
