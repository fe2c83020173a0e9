"""What a console under Pilot shows: the screen as text, and whether a widget is wholly on it.

The text is the compositor's own render of the current screen (what
``App.export_screenshot`` draws as SVG), exported as plain text, one string a row.
"""

from __future__ import annotations

import io

from rich.console import Console
from textual.app import App
from textual.widget import Widget


def screen_rows(app: App) -> list[str]:
    width, height = app.size
    console = Console(width=width, height=height, file=io.StringIO(), record=True, legacy_windows=False,
                      color_system=None, force_terminal=False)
    console.print(app.screen._compositor.render_update(full=True, screen_stack=app._background_screens,
                                                       simplify=True))
    rows = console.export_text().split("\n")
    return rows[:height]


def wholly_shown(widget: Widget) -> bool:
    """On screen, displayed, with some area, and not cut by any container around it."""
    region = widget.region
    if not widget.display or region.area == 0:
        return False
    node = widget.parent
    while isinstance(node, Widget):
        if not node.display or not node.region.contains_region(region):
            return False
        node = node.parent
    return widget.screen.region.contains_region(region)
