"""The agent's signature on its actuator commands (shared/security/hwlink.py) and the pairing
token's key (shared/keys.py): pure."""

from __future__ import annotations

import pytest

from shared import keys
from shared.security.hwlink import SIGNATURE_BYTES, ActuatorSigner, ActuatorVerifier, signed_bytes


def test_a_signature_verifies_only_for_its_payload_robot_and_key():
    signer = ActuatorSigner("r1")
    payload = b"\x87some actuator command"
    sig = signer.sign(payload)
    assert len(sig) == SIGNATURE_BYTES
    verifier = ActuatorVerifier("r1", signer.key_id)
    assert verifier.verify(payload, sig)
    assert not verifier.verify(payload + b"x", sig)  # another payload
    assert not verifier.verify(payload, sig[:-1] + bytes([sig[-1] ^ 1]))  # a flipped bit
    assert not verifier.verify(payload, None) and not verifier.verify(payload, b"")
    assert not ActuatorVerifier("r2", signer.key_id).verify(payload, sig)  # for another robot
    assert not ActuatorVerifier("r1", ActuatorSigner("r1").key_id).verify(payload, sig)  # another agent


def test_every_run_has_a_key_of_its_own_in_its_token():
    a, b = ActuatorSigner("r1"), ActuatorSigner("r1")
    assert a.key_id != b.key_id and len(a.key_id) == 64
    assert a.token_key == f"stairpilot/r1/hw/agent/{a.key_id}"
    assert keys.pairing_key_id_of(a.token_key) == a.key_id
    assert signed_bytes("r1", b"p").startswith(b"stairpilot/hw/actuators/v1\x00r1\x00")


@pytest.mark.parametrize("key_expr", [
    "stairpilot/r1/hw/agent/*", "stairpilot/r1/hw/agent/" + "A" * 64, "stairpilot/r1/hw/agent/abc",
    "stairpilot/r1/hw/agentx/" + "a" * 64, "stairpilot/r1/alive", "other/r1/hw/agent/" + "a" * 64,
])
def test_what_is_not_a_pairing_token_has_no_key_id(key_expr):
    assert keys.pairing_key_id_of(key_expr) is None


def test_the_pairing_keys_are_robot_local():
    assert keys.any_agent_pairing("r1") == "stairpilot/r1/hw/agent/*"
    assert keys.agent_pairing("r1", "a" * 64).startswith(keys.hardware("r1")[:-2])  # under hw/: denied at the router
    with pytest.raises(ValueError):
        keys.agent_pairing("r1", "not-hex")
    with pytest.raises(ValueError):
        ActuatorVerifier("r1", "z" * 64)
