"""Test logs: the :class:`Log` object, and reading and writing MCAP and other formats.

:func:`open_log` reads any of them (forcetune's block layout, other loggers' per-sample
MCAP through a channel map, CSV); :func:`read_log` is the block-layout reader.
"""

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
    Timing,
)
from forcetune.logs.mcap_reader import read_log
from forcetune.logs.mcap_writer import write_log
from forcetune.logs.reader import open_log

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
    "Timing",
    "open_log",
    "read_log",
    "write_log",
]
