"""The stairs form: a stair profile or free values; inclination (°), pitch (mm), steps, direction.

Each field is validated as typed; a field's failure text stands next to it.
Every change posts :class:`StairsFields.Changed` with the whole form in SI (or
the errors); Enter in a field posts :class:`StairsFields.Submitted` (send the
stairs). Picking a profile from the list (profiles/stairs/) fills the fields
and posts :class:`StairsFields.PresetChosen`; editing a field afterwards makes
the form free values again.
"""

from __future__ import annotations

from collections.abc import Callable

from rich.text import Text
from textual import on
from textual.app import ComposeResult
from textual.containers import Horizontal, Vertical
from textual.message import Message
from textual.validation import ValidationResult, Validator
from textual.widgets import Input, Label, RadioButton, RadioSet, Select

from console.presets import Preset, matching
from console.validate import (
    FieldResult,
    StairsForm,
    check_form,
    check_incline,
    check_pitch,
    check_steps,
    numbers_of,
)
from console.widgets.panel import Panel
from shared.messages import Direction
from shared.profiles import RobotProfile


class FieldValidator(Validator):
    """A console.validate check as a Textual validator (its message is the failure text)."""

    def __init__(self, check: Callable[[str], FieldResult]) -> None:
        super().__init__()
        self.check = check

    def validate(self, value: str) -> ValidationResult:
        result = self.check(value)
        return self.success() if result.ok else self.failure(result.error)


class StairsFields(Vertical):
    """The stairs and the direction to climb them, as typed by the operator."""

    class Changed(Message):
        """``form``: valid values (SI) or None with ``errors``; ``numbers``: the fields as plain numbers."""

        def __init__(self, form: StairsForm | None, errors: dict[str, str], numbers: StairsForm | None) -> None:
            super().__init__()
            self.form = form
            self.errors = errors
            self.numbers = numbers

    class Submitted(Message):
        pass

    class PresetChosen(Message):
        """The operator picked a stair profile: the fields now hold its values (nothing sent)."""

        def __init__(self, preset: Preset) -> None:
            super().__init__()
            self.preset = preset

    FIELDS = (("incline", "incline θs", "°"), ("pitch", "pitch p", "mm"), ("steps", "steps n", ""))

    def __init__(self, robot: RobotProfile, initial: dict[str, str] | None = None,
                 presets: list[Preset] | None = None, **kwargs) -> None:
        super().__init__(**kwargs)
        self.robot = robot
        self.initial = initial or {}
        self.presets = presets or []
        self.checks: dict[str, Callable[[str], FieldResult]] = {
            "incline": lambda s: check_incline(s, robot),
            "pitch": lambda s: check_pitch(s, robot),
            "steps": check_steps,
        }

    def compose(self) -> ComposeResult:
        with Horizontal(classes="form-row"):
            yield Label("stairs", classes="form-label")
            start = matching(self.presets, {n: self.initial.get(n, "") for n, _l, _u in self.FIELDS})
            yield Select([(p.label, p.name) for p in self.presets], prompt="free values (or pick a profile)",
                         value=start.name if start is not None else Select.NULL, compact=True, id="preset")
        for name, label, unit in self.FIELDS:
            with Horizontal(classes="form-row"):
                yield Label(label, classes="form-label")
                yield Input(self.initial.get(name, ""), id=name, classes="form-input",
                            validators=[FieldValidator(self.checks[name])], placeholder=_PLACEHOLDERS[name])
                yield Label(unit, classes="form-unit")
                yield Panel("", id=f"{name}-error", classes="form-error")
        with Horizontal(classes="form-row"):
            yield Label("direction", classes="form-label")
            with RadioSet(id="direction"):
                descend = self.initial.get("direction", "ascend") == "descend"
                yield RadioButton("ascend", value=not descend, id="dir-ascend")
                yield RadioButton("descend", value=descend, id="dir-descend")

    def on_mount(self) -> None:
        self._post_changed()

    def toggle_direction(self) -> None:
        """Ascend ⇄ descend (the [d] key: no need to reach the radio buttons)."""
        target = "#dir-ascend" if self.direction is Direction.DESCEND else "#dir-descend"
        self.query_one(target, RadioButton).value = True

    @property
    def direction(self) -> Direction:
        return Direction.DESCEND if self.query_one("#dir-descend", RadioButton).value else Direction.ASCEND

    def texts(self) -> dict[str, str]:
        return {name: self.query_one(f"#{name}", Input).value for name, _l, _u in self.FIELDS}

    def fill(self, preset: Preset) -> None:
        """Put a preset's values in the fields (as if typed; nothing is sent). Each field's
        Changed arrives after all three are set, so none of them looks like a hand edit."""
        for name, text in preset.texts().items():
            self.query_one(f"#{name}", Input).value = text

    @property
    def preset(self) -> str | None:
        """The name of the stair profile picked, None for free values."""
        value = self.query_one("#preset", Select).value
        return None if value is Select.NULL else str(value)

    def _post_changed(self) -> None:
        t = self.texts()
        form, errors = check_form(t["incline"], t["pitch"], t["steps"], self.direction.value, self.robot)
        for name, _l, _u in self.FIELDS:
            # an empty field is not yet a mistake: a quiet hint, not a red error
            empty = name in errors and not t[name].strip()
            shown = Text(errors[name], style="grey50") if empty else errors.get(name, "")
            self.query_one(f"#{name}-error", Panel).put(shown)
        self.post_message(self.Changed(form, errors, numbers_of(t["incline"], t["pitch"], t["steps"],
                                                                self.direction.value)))

    @on(Input.Changed)
    def _input_changed(self, event: Input.Changed) -> None:
        event.stop()
        select = self.query_one("#preset", Select)
        if select.value is not Select.NULL and matching(self.presets, self.texts()) is None:
            select.clear()  # edited by hand: free values now
        self._post_changed()

    @on(Select.Changed, "#preset")
    def _preset_changed(self, event: Select.Changed) -> None:
        event.stop()
        chosen = next((p for p in self.presets if p.name == event.value), None)
        if chosen is None:
            return
        if matching(self.presets, self.texts()) != chosen:
            self.fill(chosen)
        self.post_message(self.PresetChosen(chosen))

    @on(RadioSet.Changed)
    def _direction_changed(self, event: RadioSet.Changed) -> None:
        event.stop()
        self._post_changed()

    @on(Input.Submitted)
    def _submitted(self, event: Input.Submitted) -> None:
        event.stop()
        self.post_message(self.Submitted())


_PLACEHOLDERS = {"incline": "e.g. 30", "pitch": "e.g. 200", "steps": "e.g. 4"}
