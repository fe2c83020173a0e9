"""The keys that send commands, and what the console does with each answer (a mixin of ConsoleApp).

Each key first asks :func:`console.model.local_refusal` (one clear message, nothing
sent, when the state does not allow it); otherwise the command runs in a worker
thread — a query may wait a second — and its :class:`CommandResult` comes back as
a :class:`CommandFinished` message for the result line and the event log. Abort
is never refused here and never waits behind another command.
"""

from __future__ import annotations

from collections.abc import Callable

import zenoh

from console import format as fmt
from console import slope
from console.journal import Category
from console.manual import DRIVE_KEYS
from console.model import SentStairs, local_refusal
from console.screens.confirm import StartConfirm
from console.ui_messages import CommandFinished
from console.validate import StairsForm
from shared.client import StairpilotClient
from shared.command_result import CommandResult, Outcome
from shared.messages import ArmMode, Phase

OUTCOME_KIND = {Outcome.ACCEPTED: "accepted", Outcome.REFUSED: "refused"}
# Commands whose lines belong with the phases and holds in the log (the "phases and holds" filter):
# they stop or restart the robot, and who sent them matters afterwards.
SAFETY_LOG_COMMANDS = frozenset({"abort", "pause", "resume", "reset"})


class CommandActions:
    """Mixed into ConsoleApp: uses its link, view, manual drive and result line."""

    def _command(self, tag: str, call: Callable[[StairpilotClient], CommandResult], *, check: bool = True,
                 carries: StairsForm | None = None) -> None:
        v = self._snapshot()
        why = local_refusal(tag, v) if check else ""
        if why:
            self._result("local", f"{why} (not sent)")
            return
        client = self.link.client
        if client is None:
            self._result("local", f"{tag}: no robot selected (not sent)")
            return
        if tag in self.in_flight and tag != "abort":
            self._result("local", f"{tag}: already sent, waiting for the robot's answer")
            return
        self.in_flight[tag] = carries
        if tag in SAFETY_LOG_COMMANDS:
            self._result("pending", f"{tag.upper() if tag == 'abort' else tag}: sent by you ({self.operator}) to "
                                    f"{client.robot_id}, waiting for its answer", Category.HOLD)
        else:
            self._result("pending", f"{tag}: sent to {client.robot_id}, waiting for its answer")

        def send() -> None:  # a worker thread: block on the query, post the result back
            try:
                result = call(client)
            except Exception as exc:  # a closed session, a bug: report it, never die silently
                result = CommandResult(tag, "", Outcome.NOT_SENT, text=f"{type(exc).__name__}: {exc}", attempts=0)
            try:
                self.post_message(CommandFinished(result, client.robot_id))
            except RuntimeError:
                pass  # the app has exited

        self.run_worker(send, thread=True, group=f"command-{tag}", exit_on_error=False)

    def on_command_finished(self, message: CommandFinished) -> None:
        r = message.result
        carried = self.in_flight.pop(r.command, None)
        if message.robot_id != self.link.robot_id:
            self._log(f"{message.robot_id}: {r.describe()} (robot no longer selected)")
            return
        kind = OUTCOME_KIND.get(r.outcome, "failed")
        text = r.describe()
        category = Category.HOLD if r.command in SAFETY_LOG_COMMANDS else None
        if r.command == "set_stairs" and carried is not None:
            plan = r.ack.plan if r.ack is not None else None
            if r.outcome in (Outcome.ACCEPTED, Outcome.REFUSED):
                self.sent = SentStairs(carried.incline_rad, carried.pitch_m, carried.steps, r.accepted, plan, r.text)
        elif r.command == "arm" and r.accepted:
            self.just_armed_s = self.clock()
            self._result(kind, text)
            self._ask_start()
            return
        elif r.command == "abort":
            if r.accepted:
                self.notes.on_own_abort()
            text = (f"ABORT accepted (sent by you, {self.operator}): {r.text}" if r.accepted
                    else f"ABORT NOT CONFIRMED (sent by you, {self.operator}; {r.describe()}): press F9 again, "
                         "or stop the robot by other means")
        elif r.command == "reset" and r.accepted:
            text += " · nothing moves: arm and start again to climb"
        elif r.command == "manual_override":
            self.manual.release()
        self._result(kind, text, category)
        self._refresh_if_up()

    def action_abort(self) -> None:
        while len(self.screen_stack) > 1:  # back to the main view, where SAFE HOLD will show
            self.pop_screen()
        self.manual.release()
        if self.link.client is None:
            self._result("local", "ABORT: no robot selected: nothing to abort")
            return
        self._command("abort", lambda c: c.abort(), check=False)

    def action_send_stairs(self) -> None:
        form = self.form
        self._command("set_stairs", lambda c: c.set_stairs(form.incline_rad, form.pitch_m, form.steps), carries=form)

    def action_arm(self) -> None:
        v = self._snapshot()
        if v.phase is Phase.ARMED and v.in_control and not self.observer:
            self._ask_start()
            return
        direction = v.direction
        self._command("arm", lambda c: c.arm(direction))

    def action_arm_recovery(self, mode: str) -> None:
        """[g] continue / [b] retreat: after the reset of a hold on the flight, arm that recovery;
        the start is confirmed in the same dialog as a climb's."""
        which = ArmMode(mode)
        why = local_refusal(f"arm_{which.value}", self._snapshot())
        if why:
            self._result("local", f"{why} (not sent)")
            return
        self._command("arm", (lambda c: c.arm_continue()) if which is ArmMode.CONTINUE else (lambda c: c.arm_retreat()),
                      check=False)

    def _ask_start(self) -> None:
        if isinstance(self.screen, StartConfirm):
            return
        v = self._snapshot()
        s, direction = v.sent, v.direction
        tel = v.telemetry
        if tel is not None and tel.direction is not None:
            direction = tel.direction
        what = fmt.stairs_summary(s.incline_rad, s.pitch_m, s.steps) if s is not None else "the stairs set"
        question = f"Start {fmt.direction_label(direction)} of {what}?"
        detail = (f"Robot {v.robot_id}. It moves as soon as you press Enter. "
                  f"Armed, it disarms by itself after {self.robot.supervisor.auto_disarm:.0f} s.")
        self.push_screen(StartConfirm(question, detail), self._start_answer)

    def _start_answer(self, start: bool | None) -> None:
        if start:
            self._command("start", lambda c: c.start())
        elif start is False and self._snapshot().phase is Phase.ARMED:
            self._result("info", f"start cancelled: the robot stays ARMED (it disarms by itself after "
                                 f"{self.robot.supervisor.auto_disarm:.0f} s); [a] to start, [D] to disarm now")

    def action_control(self) -> None:
        if self.view.in_control:
            self._command("release_control", lambda c: c.release_control())
        else:
            self._command("take_control", lambda c: c.take_control())

    def action_disarm(self) -> None:
        """Armed, not started: back to idle now (the robot would disarm by itself after its auto-disarm)."""
        self._command("disarm", lambda c: c.disarm())

    def action_pause(self) -> None:
        self._command("pause", lambda c: c.pause())

    def action_resume(self) -> None:
        self._command("resume", lambda c: c.resume())

    def action_reset(self) -> None:
        self._command("reset", lambda c: c.reset())

    def action_manual(self) -> None:
        on = self.view.phase is not Phase.MANUAL
        self.manual.release()
        if on:
            self.set_focus(None)  # the drive keys must reach the screen, not a form field
        self._command("manual_override", lambda c: c.manual_override(on))

    def action_drive(self, key: str) -> None:
        v = self._snapshot()
        why = local_refusal("drive", v)
        if why:
            self._result("local", why)
            return
        now = self.clock()
        turning = DRIVE_KEYS[key][0].yaw != 0
        new_run = self.manual.key != key or not self.manual.deadman.held(now)  # not a key repeat
        if turning and new_run and v.telemetry is not None:
            warning = slope.turn_warning(v.telemetry, v.level_tolerance_rad, self.robot.failures.heading_limit)
            if warning:
                self._result("warning", warning, Category.HOLD)
        self.manual.press(key, now)
        client = self.link.client
        if client is not None:
            try:
                self._send_setpoint(client, now)  # at once, not at the next tick
            except (zenoh.ZError, RuntimeError):
                pass
        self._refresh_if_up(now)
