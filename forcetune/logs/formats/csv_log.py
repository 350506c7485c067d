"""Read CSV logs (a time column plus signal columns) through a channel map.

The map names the time column (``[time] source``, unit ``s`` unless given) and one
column per signal (``column``, ``scale``, ``offset``, ``unit``).  The first line that is
not a comment is the header; the delimiter is the map's ``[csv] delimiter`` or the one of
``,``, ``;`` and tab that the header holds most of.  Each row is one sample: its values
go through the same time-base rule as per-sample MCAP messages
(:func:`forcetune.logs.stamps.signal_from_stamps`).  An empty cell is a missing value
(NaN, reported); a cell that is not a number is an error naming the file, line and
column.
"""

from __future__ import annotations

import csv
import io
import os
from pathlib import Path

import numpy as np

from forcetune.errors import InputError
from forcetune.logs.channel_map import ChannelMap
from forcetune.logs.log import Log, Signal
from forcetune.logs.stamps import signal_from_stamps

_DELIMITERS = (",", ";", "\t")


def read_table(path: str | os.PathLike, delimiter: str | None = None, comment: str | None = None):
    """Header and rows of a CSV file, with the line number of each row.

    Returns
    -------
    header : list of str
    rows : list of list of str
    lines : list of int
        1-based line number of each row.
    delimiter : str

    Raises
    ------
    InputError
        Missing, empty or not a text file.
    """
    p = Path(path)
    if not p.is_file():
        raise InputError(f"{p}: no such file")
    try:
        text = p.read_text(encoding="utf-8-sig")
    except UnicodeDecodeError:
        raise InputError(f"{p}: not a text file (a CSV log is UTF-8 text)") from None
    prefix = comment or "#"
    lines = [
        (i + 1, ln)
        for i, ln in enumerate(text.splitlines())
        if ln.strip() and not ln.lstrip().startswith(prefix)
    ]
    if not lines:
        raise InputError(f"{p}: empty file, not a CSV log")
    head = lines[0][1]
    if delimiter is None:
        delimiter = max(_DELIMITERS, key=head.count)
        if head.count(delimiter) == 0:
            raise InputError(
                f"{p}: line {lines[0][0]}: one column only; a CSV log needs a time column and signal columns"
            )
    reader = csv.reader(io.StringIO("\n".join(ln for _, ln in lines)), delimiter=delimiter)
    rows = list(reader)
    header = [h.strip() for h in rows[0]]
    return header, rows[1:], [n for n, _ in lines[1:]], delimiter


def column(path, header, rows, lines, name: str, what: str) -> np.ndarray:
    """The float values of column ``name`` (empty cell: NaN).

    Raises
    ------
    InputError
        No such column (listing the header), a short row, or a cell that is not a number.
    """
    try:
        j = header.index(name)
    except ValueError:
        raise InputError(
            f"{path}: no column {name!r} ({what}); the header has: {', '.join(header)}"
        ) from None
    out = np.empty(len(rows))
    for k, r in enumerate(rows):
        if j >= len(r):
            raise InputError(
                f"{path}: line {lines[k]}: {len(r)} cells, no value for column {name!r}"
            )
        cell = r[j].strip()
        if not cell:
            out[k] = np.nan
            continue
        try:
            out[k] = float(cell)
        except ValueError:
            raise InputError(
                f"{path}: line {lines[k]}: column {name!r}: {cell!r} is not a number"
            ) from None
    return out


def read_csv_log(path: str | os.PathLike, channel_map: ChannelMap) -> Log:
    """Read a CSV log through a channel map.

    Returns
    -------
    Log
        One signal per map entry (with :attr:`~forcetune.logs.Signal.timing`, gaps and
        warnings as for per-sample MCAP logs).

    Raises
    ------
    InputError
        A one-line error naming the file, line and column.
    """
    name = str(path)
    channel_map.for_csv(name)
    header, rows, lines, _ = read_table(path, channel_map.delimiter, channel_map.comment)
    if not rows:
        raise InputError(f"{name}: a header but no rows")
    warnings: list[str] = []
    signals: dict[str, Signal] = {}
    times: dict[tuple[str, str], np.ndarray] = {}
    for s in channel_map.signals.values():
        ts = s.time
        unit = ts.resolved_unit(csv=True)
        if unit == "stamp":
            raise InputError(
                f"{channel_map.source}: signals.{s.signal}: a CSV time column needs a unit (s, ms, us, ns)"
            )
        key = (ts.source, unit)
        if key not in times:
            t = column(name, header, rows, lines, ts.source, "time column")
            bad = ~np.isfinite(t)
            if bad.any():
                k = int(np.flatnonzero(bad)[0])
                raise InputError(f"{name}: line {lines[k]}: time column {ts.source!r} has no value")
            times[key] = np.rint(t * ts.ns_per_unit(csv=True)).astype(np.int64)
        v = column(name, header, rows, lines, s.column, f"signal {s.signal}")
        try:
            sig, w = signal_from_stamps(
                s.signal,
                times[key],
                v * s.scale + s.offset,
                s.unit,
                where=s.where(),
                topic=s.column,
                source=ts.describe(csv=True),
                rate_hz=ts.rate_hz,
                origin_ns=int(times[key].min()),
            )
        except ValueError as exc:
            raise InputError(f"{name}: {exc}") from None
        signals[s.signal] = sig
        warnings.extend(f"{name}: {x}" for x in w)
    import hashlib

    digest = hashlib.sha256(Path(path).read_bytes()).hexdigest()
    return Log(signals, warnings=warnings, source=name, sha256=digest)
