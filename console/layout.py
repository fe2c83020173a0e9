"""Terminal sizes and the layouts the console takes at each (pure).

The main screen carries one class per axis (Textual breakpoints), which
console.tcss reads; the widgets read :func:`compact` to pick their short texts.

* under 100 columns (``-narrow``): a 44-column left column, the short texts;
* 160 columns and up (``-vwide``): the plots beside the numbers, not under them;
* under 32 rows (``-short``): a one-row phase banner, the plan as one line, no plots;
* 50 rows and up (``-vtall``): the plots and the log take the rows left over.

80x24 is the smallest size the console is laid out for: every field of the
stairs form, the pre-arm checks, the phase with its reason, attitude,
flippers, the supervisor and a footer with abort, help and quit fit there
(tests/test_console_layout.py checks what is on screen at 80x24, 120x40 and 200x60).
"""

from __future__ import annotations

MIN_SIZE = (80, 24)  # columns, rows
NARROW_BELOW = 100  # columns
VERY_WIDE_FROM = 160  # columns
SHORT_BELOW = 32  # rows
VERY_TALL_FROM = 50  # rows

HORIZONTAL_BREAKPOINTS = [(0, "-narrow"), (NARROW_BELOW, "-wide"), (VERY_WIDE_FROM, "-vwide")]
VERTICAL_BREAKPOINTS = [(0, "-short"), (SHORT_BELOW, "-tall"), (VERY_TALL_FROM, "-vtall")]


def narrow(width: int) -> bool:
    return width < NARROW_BELOW


def short(height: int) -> bool:
    return height < SHORT_BELOW


def compact(width: int, height: int) -> bool:
    """Whether the widgets use their short texts: a narrow or a short terminal."""
    return narrow(width) or short(height)


def fit(items: list[str], width: int, keep_first: int, keep_last: int, sep: str = "  ") -> list[int]:
    """Indices of ``items`` to show in ``width`` cells: the first ``keep_first`` and the last
    ``keep_last`` always, then as many of the middle ones, in order, as fit."""
    n = len(items)
    keep = list(range(min(keep_first, n))) + list(range(max(keep_first, n - keep_last), n))

    def length(idx: list[int]) -> int:
        return sum(len(items[i]) for i in idx) + len(sep) * max(0, len(idx) - 1)

    chosen = sorted(set(keep))
    for i in range(keep_first, max(keep_first, n - keep_last)):
        trial = sorted(set(chosen) | {i})
        if length(trial) <= width:
            chosen = trial
    return chosen
