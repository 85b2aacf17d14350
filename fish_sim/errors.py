"""Errors a user can fix: the CLI prints them as one line and exits non-zero."""


class FishSimError(Exception):
    """A readable, expected failure (bad path, bad bag, bad argument)."""
