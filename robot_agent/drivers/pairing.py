"""Which agent a driver obeys: the first live pairing token of its robot (pure, no zenoh, no clock).

An agent declares ``stairpilot/<id>/hw/agent/<key id>`` (liveliness) and signs
every actuator command with that key (shared.security.hwlink). The driver's
edge feeds every PUT and DELETE of those tokens to :meth:`AgentPairing.token`
(a liveliness subscriber with history, so tokens that were there first count)
and every command's payload and attachment to :meth:`AgentPairing.admit`:

* unpaired, the driver pairs with the oldest live token it knows (the first
  agent to appear; a later one is only a candidate);
* paired, it takes a command only when the attachment is that agent's
  signature over the payload, and (:meth:`advance`) only when its ``seq`` is
  above the last one it took: a recorded or replayed command does nothing;
* when the paired token goes (a DELETE: a killed agent's goes within
  milliseconds), the pairing is *lost*: the gate stops the tracks at once and
  holds the flippers, and the driver pairs with the next live token, if any,
  whose commands start a fresh seq.
"""

from __future__ import annotations

from shared import keys
from shared.security.hwlink import ActuatorVerifier


class AgentPairing:
    """One robot's pairing state (see the module doc). ``notes`` collects what a log should say."""

    def __init__(self, robot_id: str) -> None:
        self.robot_id = keys.check_robot_id(robot_id)
        self._live: dict[str, None] = {}  # key ids of live tokens, oldest first
        self._verifier: ActuatorVerifier | None = None
        self._last_seq: int | None = None
        self.lost = 0  # pairings lost (the paired token went)
        self.unsigned = 0  # commands refused: no pairing, no or a wrong signature
        self.stale = 0  # commands refused: a seq not above the last taken

    @property
    def key_id(self) -> str | None:
        """The paired agent's key id, None when unpaired."""
        return self._verifier.key_id if self._verifier is not None else None

    def token(self, key_expr: str, alive: bool) -> tuple[bool, str]:
        """A pairing token appeared (``alive``) or went. Returns (the pairing was lost, a note or "")."""
        key_id = keys.pairing_key_id_of(key_expr)
        if key_id is None or keys.robot_id_of(key_expr) != self.robot_id:
            return False, ""
        lost = False
        note = ""
        if alive:
            self._live.setdefault(key_id, None)
        else:
            self._live.pop(key_id, None)
            if key_id == self.key_id:
                self._verifier, self._last_seq, lost = None, None, True
                self.lost += 1
                note = f"paired agent {key_id[:12]} is gone: tracks stopped, flippers held"
        if self._verifier is None and self._live:
            first = next(iter(self._live))
            try:
                self._verifier = ActuatorVerifier(self.robot_id, first)
            except ValueError:  # not a public key at all: forget it
                self._live.pop(first, None)
                return lost, note
            note = (note + "; " if note else "") + f"paired with agent {first[:12]}"
        return lost, note

    def admit(self, payload: bytes, attachment: bytes | None) -> str | None:
        """None when the paired agent signed ``payload``, else why the command is refused."""
        verifier = self._verifier
        if verifier is None:
            self.unsigned += 1
            return "no agent is paired (no live pairing token): actuator command refused"
        if not verifier.verify(payload, attachment):
            self.unsigned += 1
            return f"not signed by the paired agent {verifier.key_id[:12]}: actuator command refused"
        return None

    def advance(self, seq: int) -> str | None:
        """None (and ``seq`` recorded) when it is above the last seq taken from this agent."""
        if self._last_seq is not None and seq <= self._last_seq:
            self.stale += 1
            return f"seq {seq} is not above {self._last_seq}, the last taken: a replay or a duplicate"
        self._last_seq = seq
        return None


__all__ = ["AgentPairing"]
