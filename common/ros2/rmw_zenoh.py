"""rmw_zenoh's wire names: key expressions, liveliness tokens, attachments, GIDs.

What a ROS 2 node over rmw_zenoh_cpp expects, as ros2/rmw_zenoh's
``docs/design.md`` describes it (the version with Zenoh 1.x, the type hash in
every key and the 33-byte binary attachment: rmw_zenoh_cpp 0.2.4 and later in
Jazzy, 0.6 and later in Kilted and Rolling):

* data key ``<domain_id>/<fully qualified name without the leading slash>/<DDS type name>/<RIHS01 hash>``,
  e.g. ``0/fdrio/odom/nav_msgs::msg::dds_::Odometry_/RIHS01_3cc9…``;
* liveliness token of a node
  ``@ros2_lv/<domain>/<zid>/<node_id>/<node_id>/NN/<enclave>/<namespace>/<node>`` and of a publisher
  (``MP``) or subscription (``MS``)
  ``@ros2_lv/<domain>/<zid>/<node_id>/<entity_id>/<kind>/<enclave>/<namespace>/<node>/<topic>/<type>/<hash>/<qos>``,
  names mangled (``/`` -> ``%``, an empty namespace or enclave is ``%``);
* QoS in the token as ``qos_to_keyexpr`` writes it: each field empty where it
  equals rmw_zenoh's default (reliable, volatile, keep last, depth 42,
  infinite deadline, lifespan and lease, automatic liveliness);
* every sample carries an attachment: int64 sequence number (from 1), int64
  source timestamp (ns since the epoch), both little endian, one byte 16,
  then the publisher's 16-byte GID;
* the GID is rmw_zenoh's: XXH3-128 of the entity's liveliness token, low
  64 bits then high 64 bits, little endian (``liveliness_utils.cpp``), so
  ``ros2 topic info --verbose`` and the samples agree on who sent them.

Nothing here touches the network: ``fdrio.bus`` declares what these strings name.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass, field

import xxhash

from .typesupport import dds_type_name, type_hash

ADMIN_SPACE = "@ros2_lv"
PUBLISHER = "MP"
SUBSCRIPTION = "MS"
#: rmw_zenoh's depth when none is given (and the value its QoS rendering leaves empty)
DEFAULT_DEPTH = 42
_ATTACHMENT = struct.Struct("<qqB16s")
GID_SIZE = 16


class AttachmentError(ValueError):
    """A sample's attachment is not rmw_zenoh's (the reason says why)."""


def mangle(name: str) -> str:
    """A ROS name as one key chunk: every ``/`` becomes ``%`` (``/`` alone gives ``%``)."""
    return name.replace("/", "%") if name else "%"


def qos_key(depth: int = 10, transient_local: bool = False) -> str:
    """A reliable, keep-last QoS in the token's compact form (``::,10:,:,:,,`` for depth 10)."""
    durability = "1" if transient_local else ""  # RMW_QOS_POLICY_DURABILITY_TRANSIENT_LOCAL
    depth_text = "" if depth == DEFAULT_DEPTH else str(depth)
    return f":{durability}:,{depth_text}:,:,:,,"


def topic_key(domain: int, topic: str, typename: str) -> str:
    """The data key expression of a topic (module docstring)."""
    return f"{domain}/{topic.strip('/')}/{dds_type_name(typename)}/{type_hash(typename)}"


def gid(token: str) -> bytes:
    """rmw_zenoh's GID of the entity whose liveliness token is ``token``."""
    return xxhash.xxh3_128_intdigest(token.encode()).to_bytes(GID_SIZE, "little")


def encode_attachment(sequence: int, timestamp_ns: int, source_gid: bytes) -> bytes:
    """The 33-byte attachment of one sample."""
    if len(source_gid) != GID_SIZE:
        raise ValueError(f"a GID has {GID_SIZE} bytes, got {len(source_gid)}")
    return _ATTACHMENT.pack(sequence, timestamp_ns, GID_SIZE, source_gid)


def decode_attachment(data: bytes | None) -> tuple[int, int, bytes]:
    """(sequence number, source timestamp in ns, GID) of an attachment; :class:`AttachmentError` otherwise."""
    if data is None:
        raise AttachmentError("the sample has no attachment")
    if len(data) != _ATTACHMENT.size:
        raise AttachmentError(f"attachment of {len(data)} bytes, rmw_zenoh's has {_ATTACHMENT.size}")
    sequence, timestamp, size, source_gid = _ATTACHMENT.unpack(data)
    if size != GID_SIZE:
        raise AttachmentError(f"attachment announces a {size}-byte GID, rmw_zenoh's is {GID_SIZE}")
    return sequence, timestamp, source_gid


@dataclass
class Endpoint:
    """One publisher or subscription of a node: its data key, liveliness token and GID."""

    key: str
    token: str
    typename: str
    gid: bytes
    _sequence: int = field(default=0, repr=False)

    def attachment(self, timestamp_ns: int) -> bytes:
        """The next sample's attachment (sequence numbers count from 1, as rmw_zenoh's)."""
        self._sequence += 1
        return encode_attachment(self._sequence, timestamp_ns, self.gid)


class Node:
    """A ROS 2 node as rmw_zenoh announces it, in the Zenoh session whose id is ``zid``."""

    def __init__(self, zid: str, name: str, *, domain: int = 0, namespace: str = "/", enclave: str = "/") -> None:
        if domain < 0:
            raise ValueError(f"ROS_DOMAIN_ID must be >= 0, got {domain}")
        if not name or "/" in name:
            raise ValueError(f"node name {name!r} must be a non-empty name without '/'")
        self.domain, self.name = domain, name
        self._node_id = 0
        self._last_entity = 0
        self._prefix = f"{ADMIN_SPACE}/{domain}/{zid}/{self._node_id}"
        self._names = f"{mangle(enclave)}/{mangle(namespace)}/{name}"
        #: the node's own token (``NN``)
        self.token = f"{self._prefix}/{self._node_id}/NN/{self._names}"

    def publisher(self, topic: str, typename: str, *, depth: int = 10, transient_local: bool = False) -> Endpoint:
        return self._endpoint(PUBLISHER, topic, typename, qos_key(depth, transient_local))

    def subscription(self, topic: str, typename: str, *, depth: int = 10) -> Endpoint:
        return self._endpoint(SUBSCRIPTION, topic, typename, qos_key(depth))

    def _endpoint(self, kind: str, topic: str, typename: str, qos: str) -> Endpoint:
        if not topic.startswith("/"):
            raise ValueError(f"topic {topic!r} must be a fully qualified name (start with '/')")
        self._last_entity += 1
        token = (
            f"{self._prefix}/{self._last_entity}/{kind}/{self._names}/{mangle(topic)}/"
            f"{dds_type_name(typename)}/{type_hash(typename)}/{qos}"
        )
        return Endpoint(topic_key(self.domain, topic, typename), token, typename, gid(token))
