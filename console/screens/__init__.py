"""The console's screens: the main view, the start confirmation, help."""
