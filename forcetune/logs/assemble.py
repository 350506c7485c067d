"""Put blocks of consecutive samples together into one :class:`~forcetune.logs.Signal`.

The rule (documented on :class:`~forcetune.logs.log.Gap`): blocks are ordered by their
start time and laid on the uniform grid ``t0 + i / fs`` of the first block.  A block
that starts where the previous one ended (to within :data:`GRID_TOLERANCE` of a sample)
continues the signal.  Otherwise:

- it starts a whole number of samples later: a ``gap``, the missing samples are NaN;
- it starts before the previous one ended: an ``overlap``, the repeated samples are
  dropped (the first values are kept; the message says if the repeat disagreed);
- it is off the grid, at another rate or in another unit: a ``clock_jump``,
  ``rate_change`` or ``unit_change``; the signal ends there, the rest is dropped.

Nothing is interpolated or resampled, and every discontinuity is returned.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from forcetune.logs.log import Gap, Signal

#: A block may start this many sample periods off the grid and still be on it.
GRID_TOLERANCE = 0.1
#: Relative difference of two sample rates taken as the same rate.
RATE_TOLERANCE = 1e-9
#: Warnings per signal before the rest are summarised in one line.
MAX_WARNINGS = 10


def _t(ns: int, origin_ns: int) -> str:
    return f"t={(ns - origin_ns) * 1e-9:.3f} s"


def _tail(pieces: list[np.ndarray], n: int) -> np.ndarray:
    """The last ``n`` samples of the concatenation of ``pieces``."""
    out: list[np.ndarray] = []
    for p in reversed(pieces):
        if n <= 0:
            break
        out.append(p[-n:] if p.size > n else p)
        n -= min(n, p.size)
    return np.concatenate(out[::-1]) if out else np.empty(0)


def assemble_blocks(
    name: str,
    starts_ns: Sequence[int] | np.ndarray,
    rates_hz: Sequence[float],
    units: Sequence[str],
    blocks: Sequence[np.ndarray],
    *,
    topic: str | None = None,
    origin_ns: int = 0,
) -> tuple[Signal, list[str]]:
    """Assemble one signal from its blocks.

    Parameters
    ----------
    name : str
        Signal name.
    starts_ns : sequence of int, shape (n_blocks,)
        Time of each block's first sample, ns.
    rates_hz : sequence of float
        Sample rate of each block, Hz.
    units : sequence of str
        Unit of each block.
    blocks : sequence of ndarray of float64
        Samples of each block.
    topic : str, optional
        Recorded on the signal and named in messages.
    origin_ns : int
        Time shown as ``t=0`` in messages (the log's start).

    Returns
    -------
    signal : Signal
        With its :attr:`~Signal.gaps`.
    warnings : list of str
        One line per discontinuity (at most :data:`MAX_WARNINGS`, then a summary).

    Raises
    ------
    ValueError
        If there are no samples at all, or the first rate is not positive.
    """
    starts = np.asarray(starts_ns, dtype=np.int64)
    counts = np.array([b.size for b in blocks], dtype=np.int64)
    keep = np.flatnonzero(counts > 0)
    if keep.size == 0:
        raise ValueError(f"{name}: no samples")
    order = keep[np.argsort(starts[keep], kind="stable")]
    starts, counts = starts[order], counts[order]
    rates = np.asarray(rates_hz, dtype=np.float64)[order]
    units = [units[i] for i in order]
    blocks = [blocks[i] for i in order]
    fs, unit, t0 = float(rates[0]), units[0], int(starts[0])
    if not (np.isfinite(fs) and fs > 0):
        raise ValueError(f"{name}: sample rate {fs!r} Hz is not positive")
    dt_ns = 1e9 / fs
    label = f"{name} ({topic})" if topic else name

    position = np.cumsum(counts) - counts
    offset = (starts - t0) / dt_ns - position
    regular = (
        np.all(np.abs(offset) <= GRID_TOLERANCE)
        and np.all(np.abs(rates - fs) <= RATE_TOLERANCE * fs)
        and all(u == unit for u in units)
    )
    if regular:
        values = blocks[0].copy() if len(blocks) == 1 else np.concatenate(blocks)
        return Signal(name, values, fs, t0, unit, topic=topic), []

    pieces: list[np.ndarray] = []
    have = 0  # samples assembled so far
    gaps: list[Gap] = []
    for b, (start, block) in enumerate(zip(starts.tolist(), blocks, strict=True)):
        cut_kind = None
        if abs(rates[b] - fs) > RATE_TOLERANCE * fs:
            cut_kind, why = "rate_change", f"sample rate changes from {fs:g} to {rates[b]:g} Hz"
        elif units[b] != unit:
            cut_kind, why = "unit_change", f"unit changes from {unit!r} to {units[b]!r}"
        else:
            k = (start - t0) / dt_ns
            shift = k - have
            whole = round(shift)
            if abs(shift - whole) > GRID_TOLERANCE:
                cut_kind = "clock_jump"
                why = f"a block starts {shift - whole:+.2f} samples off the sampling grid"
        if cut_kind:
            dropped = int(counts[b:].sum())
            stop = max(
                int(s) + round(c * dt_ns) for s, c in zip(starts[b:], counts[b:], strict=True)
            )
            gaps.append(
                Gap(
                    cut_kind,
                    have,
                    start,
                    stop,
                    dropped,
                    f"{label}: {why} at {_t(start, origin_ns)}; the signal ends there and"
                    f" {dropped} samples up to {_t(stop, origin_ns)} are not used",
                )
            )
            break
        if whole > 0:
            expected = t0 + round(have * dt_ns)
            pieces.append(np.full(whole, np.nan))
            gaps.append(
                Gap(
                    "gap",
                    have,
                    expected,
                    start,
                    whole,
                    f"{label}: {whole} samples ({whole / fs:.4g} s) missing from"
                    f" {_t(expected, origin_ns)}, filled with NaN",
                )
            )
            have += whole
        elif whole < 0:
            repeat = min(-whole, block.size)
            kept = _tail(pieces, -whole)[:repeat]
            same = np.array_equal(kept, block[:repeat], equal_nan=True)
            gaps.append(
                Gap(
                    "overlap",
                    have + whole,
                    start,
                    start + round(repeat * dt_ns),
                    repeat,
                    f"{label}: {repeat} samples at {_t(start, origin_ns)} repeat time already"
                    f" read ({'identical' if same else 'DIFFERENT values'}); the first values"
                    " are kept",
                    conflict=not same,
                )
            )
            block = block[repeat:]
        pieces.append(block)
        have += block.size
    values = np.concatenate(pieces) if len(pieces) > 1 else pieces[0].copy()
    warnings = [g.message for g in gaps[:MAX_WARNINGS]]
    if len(gaps) > MAX_WARNINGS:
        warnings.append(
            f"{label}: {len(gaps) - MAX_WARNINGS} more discontinuities"
            " (forcetune info lists them all)"
        )
    return Signal(name, values, fs, t0, unit, topic=topic, gaps=tuple(gaps)), warnings
