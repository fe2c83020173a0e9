"""A Static that redraws only when what it shows changed, and re-lays out only when its height may.

The console refreshes at 20 Hz; a layout pass of the whole screen costs
milliseconds, a repaint of one widget far less, so most updates repaint only.
"""

from __future__ import annotations

import math

from rich.text import Text
from textual.widgets import Static


def wrapped_lines(plain: str, width: int) -> int:
    """Lines ``plain`` takes when wrapped at ``width`` cells (an upper bound for word wrap's count
    is not needed: only a change of it matters)."""
    width = max(width, 1)
    return sum(max(1, math.ceil(len(line) / width)) for line in plain.split("\n"))


class Panel(Static):
    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self._shown: Text | str | None = None
        self._lines = -1

    def put(self, content: Text | str) -> None:
        if content == self._shown:
            return
        plain = content.plain if isinstance(content, Text) else str(content)
        lines = wrapped_lines(plain, self.content_size.width)
        self._shown = content
        self.update(content, layout=lines != self._lines)
        self._lines = lines

    @property
    def shown_text(self) -> str:
        """The plain text on show (for tests and captures)."""
        return self._shown.plain if isinstance(self._shown, Text) else str(self._shown or "")
