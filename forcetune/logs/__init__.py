"""Test logs: the :class:`Log` object, and reading and writing MCAP and other formats."""

from forcetune.logs.log import (
    COEFFICIENTS_ATTACHMENT,
    EXCITATION_ATTACHMENT,
    RIG_ATTACHMENT,
    RUN_METADATA,
    SIGNALS,
    Event,
    Gap,
    Log,
    Signal,
)
from forcetune.logs.mcap_reader import read_log
from forcetune.logs.mcap_writer import write_log

__all__ = [
    "COEFFICIENTS_ATTACHMENT",
    "EXCITATION_ATTACHMENT",
    "RIG_ATTACHMENT",
    "RUN_METADATA",
    "SIGNALS",
    "Event",
    "Gap",
    "Log",
    "Signal",
    "read_log",
    "write_log",
]
