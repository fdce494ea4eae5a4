"""The one error type of the wire contract."""

from __future__ import annotations


class ProtocolError(ValueError):
    """A payload or key that does not satisfy the interface contract (docs/ICD.md).

    The message always names the offending field and says how to fix it, so that a service
    can forward it verbatim in a ``goal_rejected`` / ``error`` event.
    """

    def __init__(self, message: str, *, field: str | None = None) -> None:
        super().__init__(message)
        self.field = field
