"""The one exception the protocol codecs raise."""

from __future__ import annotations


class EncodeError(ValueError):
    """A message cannot be represented on the wire (value out of range, not finite where the
    format has no such value, bad node id). Raised by encoders only; decoders never raise."""
