"""The SRS base station from Python: the message contracts (`msgs`)."""

from . import msgs

__all__ = ["msgs"]
