"""The footer: the keys that do something in the current state, abort first, help and quit last.

Built from the screen's own bindings (a key added to a screen shows up here);
:mod:`console.offer` decides which the state allows and what they are called
now. Keys the state does not offer stay bound: pressed, they say why not.
With a text field focused the letters are the field's, so the bar says how to
send (Enter) or leave (Esc) instead.
"""

from __future__ import annotations

from rich.text import Text

from console import layout
from console.model import ConsoleView
from console.offer import label, offered
from console.widgets.panel import Panel

SEP = " "
DRIVE = ("↑↓←→ ikol", "drive")  # the manual drive keys, as one item (bound one by one, shown=False)
FORM_KEYS = {  # what the keys do while the form has them
    "field": (("Enter", "send stairs"), ("Tab", "next field"), ("Esc", "leave form")),
    "list": (("Enter", "open/pick a profile"), ("Tab", "next field"), ("Esc", "leave form")),
}


def _item(key: str, what: str, loud: bool = False) -> Text:
    return Text.assemble((f" {key} ", "bold white on red" if loud else "bold reverse"), (f" {what}", "bold" if loud else ""))


class KeyBar(Panel):
    """One line of ``key what`` items that fits the width: abort, the state's keys, help, quit."""

    def show(self, v: ConsoleView, robots_alive: int, in_form: str | None, compact: bool = False) -> None:
        """``in_form``: "field", "list" or None (console.screens.main.MainScreen.in_form)."""
        app = self.app
        first: list[Text] = []
        middle: list[Text] = []
        last: list[Text] = []
        seen: set[str] = set()
        for active in self.screen.active_bindings.values():
            b = active.binding
            if not b.show or b.action in seen:
                continue
            seen.add(b.action)
            name = b.action.removeprefix("app.")
            item = _item(app.get_key_display(b), label(b.action, b.description, v, compact), loud=name == "abort")
            if name == "abort":
                first.append(item)
            elif name in ("help", "quit"):
                if not in_form or name == "quit":  # ? is a printable key: in a field it is text
                    last.append(item)
            elif not in_form and offered(b.action, v, robots_alive):
                middle.append(item)
        if in_form:
            middle = [_item(k, w) for k, w in FORM_KEYS[in_form]]
        elif offered("app.drive", v, robots_alive):
            middle.insert(0, _item(*DRIVE))
        items = first + middle + last
        keep = layout.fit([i.plain for i in items], max(self.size.width, 1), len(first), len(last), SEP)
        self.put(Text(SEP).join(items[i] for i in keep))

    @property
    def keys_text(self) -> str:
        return self.shown_text
