"""Checks on the raw samples before identification: clipping and limit events."""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass

import numpy as np

from forcetune.logs import Event

#: Consecutive samples at a channel's extreme value that mean the signal was clipped.
#: A smooth peak sampled at 1024 Hz and quantised to 16 bits stays within one ADC step
#: for 2-3 samples; a flat top of 8 samples (8 ms) is a saturated amplifier, ADC or
#: valve, not a peak.
CLIP_RUN = 8

#: Event kinds that invalidate the samples they occur in (the simulator's and a rig
#: logger's limit events: the rig left its linear range or a channel left its ADC's).
LIMIT_EVENTS = (
    "stroke",
    "force",
    "velocity",
    "acceleration",
    "valve",
    "spool_saturation",
    "end_stop",
    "adc_overrange",
    "interlock",
)


@dataclass(frozen=True)
class Clipping:
    """A run of samples stuck at a channel's extreme value.

    Attributes
    ----------
    channel : str
    value : float
        The value the channel is stuck at.
    run : int
        Longest run of consecutive samples at it.
    index : int
        First sample of that run.
    count : int
        Samples at that value in all.
    """

    channel: str
    value: float
    run: int
    index: int
    count: int


def _longest_run(mask: np.ndarray) -> tuple[int, int]:
    """Length and start of the longest run of True in ``mask``."""
    if not mask.any():
        return 0, -1
    padded = np.concatenate([[False], mask, [False]])
    edges = np.flatnonzero(np.diff(padded.astype(np.int8)))
    starts, stops = edges[::2], edges[1::2]
    i = int(np.argmax(stops - starts))
    return int(stops[i] - starts[i]), int(starts[i])


def find_clipping(
    signals: Mapping[str, np.ndarray], channels: Iterable[str], run: int = CLIP_RUN
) -> list[Clipping]:
    """Channels whose largest or smallest value is held for ``run`` samples or more.

    Parameters
    ----------
    signals : mapping of str to ndarray
        Samples (the part that will be analysed).
    channels : iterable of str
        Names to check (a commanded signal can legitimately be flat; leave it out).
    run : int
        Shortest run that counts as clipping.
    """
    out = []
    for name in channels:
        x = np.asarray(signals[name])
        if x.size == 0:
            continue
        for value in (x.max(), x.min()):
            at = x == value
            length, start = _longest_run(at)
            if length >= run:
                out.append(Clipping(name, float(value), length, start, int(at.sum())))
    return out


def events_in(events: Iterable[Event], t0_ns: int, t1_ns: int) -> list[Event]:
    """Limit events (:data:`LIMIT_EVENTS`) between ``t0_ns`` and ``t1_ns``."""
    return [e for e in events if e.kind in LIMIT_EVENTS and t0_ns <= e.time_ns <= t1_ns]
