"""Per-sample time stamps onto a uniform time base, with every irregularity reported.

Loggers that write one message (or CSV row) per sample give each sample its own time
stamp.  forcetune's :class:`~forcetune.logs.Signal` is uniformly sampled, so
:func:`signal_from_stamps` puts the samples on a grid, by this rule:

1. **Order.**  Samples are put in time order (a stable sort); the places where a stamp
   is earlier than the one read before it are counted (``non_monotonic``).
2. **Runs.**  The sorted stamps are split wherever consecutive ones are more than
   :data:`MAX_GAP_S` s (and more than :data:`MAX_GAP_SAMPLES` sample periods) apart.
   The run holding the most samples is the signal; samples in the other runs
   (a logger restarted with another clock, a stamp that is garbage) are dropped and
   reported as a ``clock_jump``.
3. **Grid.**  The sample period starts as the map's ``rate_hz`` or the median interval;
   each sample gets an index from its predecessor's (the interval divided by the
   period, rounded), then ``t = t0 + k / fs`` is fitted to (k, t) by least squares and
   each sample is put at ``k = round((t - t0) * fs)`` (twice, so a long gap cannot
   throw the count off).  ``fs`` is the rate on the logger's clock, not a rounded
   nominal value: a DAQ 30 ppm fast stays 30 ppm fast, and no sample lands on a wrong
   instant over a long log.
4. **Irregularities.**  An instant that no sample fell on is missing: NaN, reported as a
   ``gap`` (runs of missing instants merged).  Two samples on one instant: the first in
   time is kept; an exact repeat of a stamp is a ``duplicate``, a distinct stamp a
   ``collision``; both are reported as an ``overlap`` saying whether the dropped values
   were identical.  The distance of each stamp from its instant is the jitter (rms and
   max, in sample periods), reported in :class:`~forcetune.logs.log.Timing` and warned
   about above :data:`JITTER_WARN`.  A map ``rate_hz`` more than :data:`RATE_MISMATCH`
   away from the fitted rate is warned about.
5. **Values.**  Non-finite values (NaN, inf as read) are kept and reported as
   ``nonfinite`` (:func:`nonfinite_gaps`).

Nothing is interpolated or resampled.
"""

from __future__ import annotations

import numpy as np

from forcetune.logs.log import Gap, Signal, Timing

#: A forward jump longer than this (s) and than MAX_GAP_SAMPLES periods splits runs.
MAX_GAP_S = 10.0
MAX_GAP_SAMPLES = 10_000
#: Jitter (max distance of a stamp from its instant, in sample periods) worth a warning.
JITTER_WARN = 0.1
#: Relative difference between the map's rate_hz and the fitted rate worth a warning.
RATE_MISMATCH = 1e-3
#: Gap records per signal listed in warnings before the rest are summarised.
MAX_WARNINGS = 10


def _t(ns: int, origin_ns: int) -> str:
    return f"t={(ns - origin_ns) * 1e-9:.3f} s"


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """``[start, stop)`` of the runs of True in ``mask``."""
    if not mask.any():
        return []
    d = np.diff(np.concatenate(([0], mask.view(np.int8), [0])))
    return list(zip(np.flatnonzero(d == 1).tolist(), np.flatnonzero(d == -1).tolist(), strict=True))


def nonfinite_gaps(
    values: np.ndarray, t0_ns: int, fs: float, label: str, origin_ns: int
) -> list[Gap]:
    """``nonfinite`` gap records for the NaN/inf values read from a file.

    Parameters
    ----------
    values : ndarray, shape (n,)
        Samples as read (NaN that a reader filled in for missing samples must already
        be excluded: pass them as finite, e.g. via a copy with the holes set to 0).
    t0_ns : int
        Time of sample 0, ns.
    fs : float
        Sample rate, Hz.
    label : str
        Signal (and where it came from), for the messages.
    origin_ns : int
        ``t=0`` of the messages.
    """
    bad = ~np.isfinite(values)
    out = []
    for a, b in _runs(bad):
        start = t0_ns + round(a * 1e9 / fs)
        stop = t0_ns + round(b * 1e9 / fs)
        run = values[a:b]
        n_nan = int(np.count_nonzero(np.isnan(run)))
        what = ", ".join(
            w
            for w in (
                f"{n_nan} NaN" if n_nan else "",
                f"{b - a - n_nan} inf" if b - a - n_nan else "",
            )
            if w
        )
        out.append(
            Gap(
                "nonfinite",
                a,
                start,
                stop,
                b - a,
                f"{label}: {what} value(s) in the file at {_t(start, origin_ns)}; kept as read",
            )
        )
    return out


def _summarise(gaps: list[Gap], label: str) -> list[str]:
    warnings = [g.message for g in gaps[:MAX_WARNINGS]]
    if len(gaps) > MAX_WARNINGS:
        kinds: dict[str, int] = {}
        for g in gaps[MAX_WARNINGS:]:
            kinds[g.kind] = kinds.get(g.kind, 0) + 1
        more = ", ".join(f"{n} {k}" for k, n in kinds.items())
        warnings.append(f"{label}: {more} more (forcetune info lists them all)")
    return warnings


def signal_from_stamps(
    name: str,
    stamps_ns: np.ndarray,
    values: np.ndarray,
    unit: str,
    *,
    where: str | None = None,
    topic: str | None = None,
    source: str = "log_time",
    rate_hz: float | None = None,
    origin_ns: int = 0,
) -> tuple[Signal, list[str]]:
    """Put per-sample values on a uniform time base (rule: module docstring).

    Parameters
    ----------
    name : str
        Signal name.
    stamps_ns : ndarray of int64, shape (n,)
        Time stamp of each sample, ns, in the order read.
    values : ndarray of float64, shape (n,)
        Samples, SI.
    unit : str
    where : str, optional
        Where the samples came from (``/topic field``, ``column x``), for messages.
    topic : str, optional
        Recorded on the signal.
    source : str
        Time source, for :class:`~forcetune.logs.log.Timing` and messages.
    rate_hz : float, optional
        Nominal sample rate from the channel map.
    origin_ns : int
        ``t=0`` of the messages.

    Returns
    -------
    signal : Signal
        With :attr:`~Signal.timing`, :attr:`~Signal.gaps` and ``timestamps_ns`` (the
        stamps read; the grid instant for a missing sample).
    warnings : list of str

    Raises
    ------
    ValueError
        Fewer than two samples with distinct stamps (no rate can be found).
    """
    label = f"{name} ({where})" if where else name
    stamps = np.asarray(stamps_ns, dtype=np.int64)
    values = np.asarray(values, dtype=np.float64)
    n_read = stamps.size
    warnings: list[str] = []
    gaps: list[Gap] = []
    back = int(np.count_nonzero(np.diff(stamps) < 0))
    if back:
        order = np.argsort(stamps, kind="stable")
        stamps, values = stamps[order], values[order]
        warnings.append(
            f"{label}: {back} time stamp(s) ({source}) earlier than the one before them;"
            " the samples were put in time order"
        )
    d = np.diff(stamps)
    positive = d[d > 0]
    if positive.size == 0 and rate_hz is None:
        raise ValueError(f"{label}: fewer than two distinct time stamps; no sample rate")
    dt0 = 1e9 / rate_hz if rate_hz else float(np.median(positive))

    # 2. Keep the longest run of stamps without a long jump.
    limit = max(MAX_GAP_S * 1e9, MAX_GAP_SAMPLES * dt0)
    cuts = np.flatnonzero(d > limit) + 1
    if cuts.size:
        bounds = np.concatenate(([0], cuts, [stamps.size]))
        sizes = np.diff(bounds)
        r = int(np.argmax(sizes))
        a, b = int(bounds[r]), int(bounds[r + 1])
        for lo, hi, idx in ((0, a, 0), (b, stamps.size, b - a)):
            if hi > lo:
                gaps.append(
                    Gap(
                        "clock_jump",
                        idx,
                        int(stamps[lo]),
                        int(stamps[hi - 1]),
                        hi - lo,
                        f"{label}: {hi - lo} sample(s) stamped {_t(int(stamps[lo]), origin_ns)}"
                        f" to {_t(int(stamps[hi - 1]), origin_ns)} lie more than"
                        f" {limit * 1e-9:.3g} s away from the longest run of samples; not used",
                    )
                )
        stamps, values = stamps[a:b], values[a:b]
        d = np.diff(stamps)
        if stamps.size < 2 or not np.any(d > 0):
            raise ValueError(f"{label}: fewer than two distinct time stamps in the longest run")

    # 3. Grid: indices from the intervals, then a least-squares fit, twice.
    rel = (stamps - stamps[0]).astype(np.float64)
    k = np.concatenate(([0.0], np.cumsum(np.rint(d / dt0))))
    for _ in range(2):
        if k[-1] <= 0:
            raise ValueError(f"{label}: fewer than two distinct time stamps; no sample rate")
        b, a = np.polyfit(k, rel, 1)
        if not b > 0:
            raise ValueError(f"{label}: time stamps do not increase; no sample rate")
        k = np.rint((rel - a) / b)
    k -= k[0]
    b, a = np.polyfit(k, rel, 1) if k[-1] > 0 else (dt0, 0.0)
    resid = (rel - a) / b - k
    ki = k.astype(np.int64)
    b, a = float(b), float(a)
    fs = 1e9 / b
    t0_ns = int(stamps[0]) + round(a)
    n = int(ki[-1]) + 1

    # 4. One sample per instant: the first in time is kept.
    first = np.ones(ki.size, dtype=bool)
    first[1:] = ki[1:] != ki[:-1]
    exact = np.zeros(ki.size, dtype=bool)
    exact[1:] = (~first[1:]) & (stamps[1:] == stamps[:-1])
    duplicates = int(np.count_nonzero(exact))
    collisions = int(np.count_nonzero(~first)) - duplicates
    if not first.all():
        keeper = np.maximum.accumulate(np.where(first, np.arange(ki.size), 0))
        drop = np.flatnonzero(~first)
        same = np.isclose(values[drop], values[keeper[drop]], rtol=0, atol=0, equal_nan=True)
        # Merge the dropped samples by instant runs.
        inst = ki[drop]
        starts = np.flatnonzero(np.concatenate(([True], np.diff(inst) > 1)))
        ends = np.append(starts[1:], drop.size)
        for s0, s1 in zip(starts.tolist(), ends.tolist(), strict=True):
            i0, i1 = int(inst[s0]), int(inst[s1 - 1])
            cnt = s1 - s0
            alike = bool(same[s0:s1].all())
            kind_dup = bool(exact[drop[s0:s1]].all())
            what = "repeat time stamps exactly" if kind_dup else "fall on instants already taken"
            gaps.append(
                Gap(
                    "overlap",
                    i0,
                    t0_ns + round(i0 * b),
                    t0_ns + round((i1 + 1) * b),
                    cnt,
                    f"{label}: {cnt} sample(s) at {_t(t0_ns + round(i0 * b), origin_ns)} {what}"
                    f" ({'identical' if alike else 'DIFFERENT values'}); the first are kept",
                )
            )
    out = np.full(n, np.nan)
    kept_k = ki[first]
    kept_v = values[first]
    out[kept_k] = kept_v
    grid = t0_ns + np.rint(np.arange(n) * b).astype(np.int64)
    ts = grid.copy()
    ts[kept_k] = stamps[first]
    if kept_k.size < n:
        hole = np.diff(kept_k) > 1
        for j in np.flatnonzero(hole).tolist():
            i0, i1 = int(kept_k[j]) + 1, int(kept_k[j + 1])
            gaps.append(
                Gap(
                    "gap",
                    i0,
                    int(grid[i0]),
                    int(stamps[first][j + 1]),
                    i1 - i0,
                    f"{label}: {i1 - i0} sample(s) ({(i1 - i0) / fs:.4g} s) missing from"
                    f" {_t(int(grid[i0]), origin_ns)}, filled with NaN",
                )
            )
    finite_view = out.copy()
    finite_view[np.isnan(out)] = 0.0
    finite_view[kept_k] = kept_v
    gaps.extend(nonfinite_gaps(finite_view, t0_ns, fs, label, origin_ns))
    gaps.sort(key=lambda g: (g.index, g.kind))

    jr = float(np.sqrt(np.mean(resid**2)))
    jm = float(np.max(np.abs(resid)))
    if jm > JITTER_WARN:
        warnings.append(
            f"{label}: time stamps ({source}) jitter by up to {jm:.2f} sample periods"
            f" (rms {jr:.3f}, {jr * b * 1e-3:.3g} us); samples were placed at the nearest"
            f" instant of a uniform {fs:.6g} Hz grid"
            + (
                ""
                if source not in ("log_time", "publish_time")
                else "; a stamp set when the sample was taken (a header field) is more exact"
            )
        )
    if rate_hz and abs(fs - rate_hz) > RATE_MISMATCH * rate_hz:
        warnings.append(
            f"{label}: the stamps give {fs:.6g} Hz but the channel map says rate_hz = {rate_hz:g}"
        )
    timing = Timing(source, n_read, fs, rate_hz, jr, jm, duplicates, collisions, back)
    warnings.extend(_summarise(gaps, label))
    sig = Signal(
        name, out, fs, t0_ns, unit, timestamps_ns=ts, topic=topic, gaps=tuple(gaps), timing=timing
    )
    return sig, warnings
