"""Test logs: the :class:`Log` object, and reading and writing MCAP and other formats."""

from forcetune.logs.log import (
    COEFFICIENTS_ATTACHMENT,
    EXCITATION_ATTACHMENT,
    RIG_ATTACHMENT,
    RUN_METADATA,
    SIGNALS,
    Event,
    Log,
    Signal,
)

__all__ = [
    "COEFFICIENTS_ATTACHMENT",
    "EXCITATION_ATTACHMENT",
    "RIG_ATTACHMENT",
    "RUN_METADATA",
    "SIGNALS",
    "Event",
    "Log",
    "Signal",
]
