"""The agent's signature on its actuator commands: how a driver obeys only its own agent.

Nothing on the robot's loopback link is authenticated by zenoh: a sample's
``source_info``, its attachment and a liveliness token's key are whatever the
sender wrote (checked with zenoh-python 1.10.2: a second session can copy
another's ``source_info`` verbatim). So the agent signs:

* at start it makes an Ed25519 key pair (in memory only, new every run) and
  declares the liveliness token ``stairpilot/<id>/hw/agent/<public key, hex>``
  (:func:`shared.keys.agent_pairing`; under ``hw/``, so never past the router);
* every actuator command goes with the attachment ``signature(DOMAIN ‖ robot id
  ‖ 0x00 ‖ payload)``, 64 bytes;
* a driver pairs with the first live pairing token of its robot and takes a
  command only when its signature verifies under that key and its ``seq`` is
  above the last it took (robot_agent/drivers/pairing.py); it stops the tracks
  when that token goes.

A process that starts after the agent cannot forge a command (it lacks the
private key) nor replay one (the seq); docs/security.md says what is left.
Cost (measured here): about 45 µs to sign, 115 µs to verify, per command.
"""

from __future__ import annotations

from cryptography.exceptions import InvalidSignature
from cryptography.hazmat.primitives import serialization
from cryptography.hazmat.primitives.asymmetric.ed25519 import Ed25519PrivateKey, Ed25519PublicKey

from shared import keys

DOMAIN = b"stairpilot/hw/actuators/v1\x00"  # what a signature is for: no other message verifies
SIGNATURE_BYTES = 64


def signed_bytes(robot_id: str, payload: bytes) -> bytes:
    """What the signature covers: the domain, the robot id and the payload (so a command for one
    robot is no command for another, even from one agent)."""
    return DOMAIN + robot_id.encode("ascii") + b"\x00" + bytes(payload)


class ActuatorSigner:
    """The agent's side: a fresh key pair per run; ``sign(payload)`` is the attachment."""

    def __init__(self, robot_id: str, private_key: Ed25519PrivateKey | None = None) -> None:
        self.robot_id = keys.check_robot_id(robot_id)
        self._key = private_key or Ed25519PrivateKey.generate()
        raw = self._key.public_key().public_bytes(serialization.Encoding.Raw, serialization.PublicFormat.Raw)
        self.key_id = raw.hex()
        self.token_key = keys.agent_pairing(robot_id, self.key_id)

    def sign(self, payload: bytes) -> bytes:
        return self._key.sign(signed_bytes(self.robot_id, payload))


class ActuatorVerifier:
    """The driver's side, for one paired agent's key id (64 hex digits)."""

    def __init__(self, robot_id: str, key_id: str) -> None:
        keys.agent_pairing(robot_id, key_id)  # ValueError for a bad id
        self.robot_id, self.key_id = robot_id, key_id
        self._key = Ed25519PublicKey.from_public_bytes(bytes.fromhex(key_id))

    def verify(self, payload: bytes, signature: bytes | None) -> bool:
        if signature is None or len(signature) != SIGNATURE_BYTES:
            return False
        try:
            self._key.verify(bytes(signature), signed_bytes(self.robot_id, payload))
        except InvalidSignature:
            return False
        return True


__all__ = ["DOMAIN", "SIGNATURE_BYTES", "ActuatorSigner", "ActuatorVerifier", "signed_bytes"]
