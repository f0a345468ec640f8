"""The run log's exceptions: one base class, each message says what to do."""

from __future__ import annotations


class RunLogError(Exception):
    """A catalog or tlog operation that cannot be done."""


class RunNotFoundError(RunLogError, LookupError):
    """No run matches the id (or prefix)."""


class AmbiguousRunError(RunLogError, LookupError):
    """Several runs match the prefix."""


class CatalogVersionError(RunLogError):
    """The catalog was written by a newer spherepilot (its schema version is unknown here)."""
