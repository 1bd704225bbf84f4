"""Errors raised by the twin for bad user input."""

from __future__ import annotations


class TwinConfigError(ValueError):
    """A configuration value is invalid. The message is one line naming the field and the valid values."""
