"""Errors that are the user's to fix: the CLI prints them as one line, exit 2."""

from __future__ import annotations


class UserError(Exception):
    """Bad input from a person (a profile, a CLI value): one clear message, no traceback."""
