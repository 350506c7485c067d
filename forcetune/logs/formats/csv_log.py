"""Read CSV logs (a time column plus signal columns) through a channel map.

The map names the time column (``[time] source``, unit ``s`` unless given) and one
column per signal (``column``, ``scale``, ``offset``, ``unit``); ``[csv]`` may give the
delimiter, the comment prefix, the decimal mark and the cells that mean "no value"
(:mod:`forcetune.logs.channel_map`).  A CSV file carries no checksum, so the reader
trusts nothing it cannot parse exactly:

1. **Text.**  UTF-8 (a byte-order mark is skipped).  Lines end with ``\\n`` or
   ``\\r\\n`` (``\\r`` in a file without any ``\\n``); no other character ends a
   line.  A file holding NUL bytes is not text.  Bytes that are not UTF-8 make their
   cells bad (rule 5).
2. **Partial last row.**  A file that does not end with a line terminator was cut off
   (or its writer stopped) in the middle of its last line: that line is not used, and a
   warning says so.
3. **Header.**  Blank lines and lines starting with the comment prefix (``#``) are
   skipped; the first other line is the header.  The delimiter is the map's, or the
   one of ``,``, ``;`` and tab that the header holds most of (``,`` is not a candidate
   with a decimal comma).
4. **Rows.**  Every row must have exactly as many cells as the header.  One that has
   not (a delimiter lost or gained, two rows run together, a row cut short, a quote
   left open) is not used and is listed: its cells may be shifted, so none of them is
   trusted.
5. **Cells.**  Numbers by the one strict grammar of :mod:`forcetune.number_text`
   (optional sign, ASCII digits, one decimal mark, optional exponent).  A cell that the
   map lists in ``[csv] missing`` is a missing value (NaN, reported as ``nonfinite``);
   any other cell that is not a number is a *bad cell*: NaN, reported as a
   ``bad_value`` gap, and listed with its line and column -- never read as a number.
6. **Time.**  A row whose time cell is not a number is not used: its sample is
   missing (a ``gap``).  Each remaining row is one sample; the samples go through the
   same time-base rule as per-sample MCAP messages (:mod:`forcetune.logs.stamps`: one
   fit per time column, shared by its signals), which reports duplicated, swapped or
   missing rows.

Nothing is ever guessed: what cannot be read is missing and said to be.  (A damaged
digit that leaves a valid number, ``0.25`` for ``0.26``, cannot be detected in a file
without a checksum; every reader of such a file reads what it says.)
"""

from __future__ import annotations

import csv
import hashlib
import os
from dataclasses import dataclass, field

import numpy as np

from forcetune.errors import InputError
from forcetune.fileio import regular_file
from forcetune.logs.channel_map import ChannelMap
from forcetune.logs.log import Log, Signal
from forcetune.logs.stamps import TimeBase, fit_time_base, place
from forcetune.number_text import parse_numbers

_DELIMITERS = (",", ";", "\t")
#: Bad cells or rows named in one warning before the rest are counted.
MAX_LISTED = 5


def _listed(items: list[tuple[int, str]], what: str) -> str:
    """``line 8 '1_000', line 12 'n/a' and 3 more``."""
    shown = ", ".join(f"line {n} {t!r}" for n, t in items[:MAX_LISTED])
    more = len(items) - MAX_LISTED
    return f"{len(items)} {what}: {shown}" + (f" and {more} more" if more > 0 else "")


@dataclass
class Table:
    """The header and complete rows of a CSV file, and what was not used.

    Attributes
    ----------
    path : str
    header : list of str
        Column names (blanks around them removed).
    rows : list of list of str
        Rows with exactly as many cells as the header.
    lines : list of int
        1-based line number of each row.
    delimiter : str
    dropped : list of (int, str)
        Rows not used: line number and why.
    partial_line : int or None
        Line number of a last line not ended by a line terminator (not used).
    sha256 : str
        Of the whole file.
    """

    path: str
    header: list[str]
    rows: list[list[str]]
    lines: list[int]
    delimiter: str
    dropped: list[tuple[int, str]] = field(default_factory=list)
    partial_line: int | None = None
    sha256: str = ""

    def index(self, name: str, what: str) -> int:
        """Position of column ``name``.

        Raises
        ------
        InputError
            No such column (the message lists the header).
        """
        try:
            return self.header.index(name)
        except ValueError:
            raise InputError(
                f"{self.path}: no column {name!r} ({what}); the header has: {', '.join(self.header)}"
            ) from None

    def cells(self, j: int) -> list[str]:
        """The cells of column ``j``, one per row."""
        return [r[j] for r in self.rows]

    def warnings(self) -> list[str]:
        """What was not used, one line each."""
        out = []
        if self.partial_line is not None:
            out.append(
                f"{self.path}: the file does not end with a line terminator: its last line"
                f" (line {self.partial_line}) may be cut short (truncated file?) and is not used"
            )
        if self.dropped:
            counts: dict[str, list[tuple[int, str]]] = {}
            for n, why in self.dropped:
                counts.setdefault(why, []).append((n, why))
            for why, items in counts.items():
                lines = ", ".join(str(n) for n, _ in items[:MAX_LISTED])
                more = len(items) - MAX_LISTED
                out.append(
                    f"{self.path}: {len(items)} row(s) not used ({why}): line(s) {lines}"
                    + (f" and {more} more" if more > 0 else "")
                )
        return out


def _split(line: str, delimiter: str) -> list[str] | None:
    """The cells of one line (None: a quote left open)."""
    if '"' not in line:
        return line.split(delimiter)
    try:
        return next(csv.reader([line], delimiter=delimiter, strict=True))
    except (csv.Error, StopIteration):
        return None


def read_table(
    path: str | os.PathLike,
    delimiter: str | None = None,
    comment: str | None = None,
    decimal: str = ".",
) -> Table:
    """Read the header and the complete rows of a CSV file (rules 1-4 of the module).

    Parameters
    ----------
    path : path-like
    delimiter : str, optional
        Default: guessed from the header.
    comment : str, optional
        Comment prefix (default ``#``).
    decimal : {".", ","}
        Decimal mark (a decimal comma rules out the comma as a guessed delimiter).

    Returns
    -------
    Table

    Raises
    ------
    InputError
        Missing, empty or not a text file, no header, or one column only.
    """
    name = str(path)
    if not os.path.exists(path):
        raise InputError(f"{name}: no such file")
    p = regular_file(path, "log file")  # a FIFO or a device: refused before it is opened
    data = p.read_bytes()
    if b"\x00" in data:
        raise InputError(f"{name}: not a text file (it holds NUL bytes; a CSV log is UTF-8 text)")
    text = data.decode("utf-8", errors="replace")
    if text.startswith("\ufeff"):
        text = text[1:]
    # Lines end with \n (\r\n: the \r is removed below); a file of old-Mac \r endings
    # has no \n at all.
    physical = text.split("\n" if "\n" in text or "\r" not in text else "\r")
    partial = None
    if physical[-1] == "":
        physical.pop()  # the text ends with a line terminator
    elif physical[-1].strip():
        partial = len(physical)
        physical.pop()
    prefix = comment or "#"
    numbered = []
    for i, ln in enumerate(physical, start=1):
        ln = ln.removesuffix("\r")
        if ln.strip() and not ln.lstrip().startswith(prefix):
            numbered.append((i, ln))
    if not numbered:
        if partial is not None:
            raise InputError(
                f"{name}: no complete line (the file does not end with a line terminator:"
                " truncated?)"
            )
        raise InputError(f"{name}: empty file, not a CSV log")
    head_line, head = numbered[0]
    if "\ufffd" in head:
        raise InputError(f"{name}: line {head_line}: the header is not UTF-8 text")
    if delimiter is None:
        candidates = [d for d in _DELIMITERS if d != decimal]
        delimiter = max(candidates, key=head.count)
        if head.count(delimiter) == 0:
            raise InputError(
                f"{name}: line {head_line}: one column only; a CSV log needs a time column"
                " and signal columns"
            )
    cells = _split(head, delimiter)
    if cells is None:
        raise InputError(f"{name}: line {head_line}: the header has a quote left open")
    header = [h.strip() for h in cells]
    width = len(header)
    rows, lines, dropped = [], [], []
    for n, ln in numbered[1:]:
        r = _split(ln, delimiter)
        if r is None:
            dropped.append((n, "a quote left open"))
        elif len(r) != width:
            dropped.append((n, f"not {width} cells like the header"))
        else:
            rows.append(r)
            lines.append(n)
    return Table(
        name, header, rows, lines, delimiter, dropped, partial, hashlib.sha256(data).hexdigest()
    )


def _time_ns(table: Table, ts, channel_map: ChannelMap, warnings: list[str]):
    """The stamps of every row, ns, and which rows have one."""
    j = table.index(ts.source, "time column")
    t, missing, bad = parse_numbers(
        table.cells(j), decimal=channel_map.decimal, missing=channel_map.missing
    )
    ok = ~(missing | bad)
    if not ok.all():
        items = [(table.lines[k], table.rows[k][j]) for k in np.flatnonzero(~ok).tolist()]
        warnings.append(
            f"{table.path}: time column {ts.source!r}: "
            + _listed(items, "row(s) whose time is not a number")
            + "; those rows are not used (their samples are missing)"
        )
    ns = np.zeros(t.size, dtype=np.int64)
    ns[ok] = np.rint(t[ok] * ts.ns_per_unit(csv=True)).astype(np.int64)
    return ns, ok


def read_csv_log(path: str | os.PathLike, channel_map: ChannelMap) -> Log:
    """Read a CSV log through a channel map (rules: module docstring).

    Returns
    -------
    Log
        One signal per map entry (with :attr:`~forcetune.logs.Signal.timing`, gaps and
        warnings as for per-sample MCAP logs; bad cells are ``bad_value`` gaps).

    Raises
    ------
    InputError
        A one-line error naming the file (and line and column where one is to blame).
    """
    name = str(path)
    channel_map.for_csv(name)
    table = read_table(path, channel_map.delimiter, channel_map.comment, channel_map.decimal)
    if not table.rows:
        why = "; ".join(table.warnings())
        raise InputError(f"{name}: a header but no complete rows" + (f" ({why})" if why else ""))
    warnings: list[str] = table.warnings()
    signals: dict[str, Signal] = {}
    times: dict[tuple[str, str], tuple[np.ndarray, np.ndarray]] = {}
    bases: dict[tuple, TimeBase] = {}  # one fit per time column (and nominal rate)
    for s in channel_map.signals.values():
        ts = s.time
        unit = ts.resolved_unit(csv=True)
        if unit == "stamp":
            raise InputError(
                f"{channel_map.source}: signals.{s.signal}: a CSV time column needs a unit (s, ms, us, ns)"
            )
        key = (ts.source, unit)
        if key not in times:
            times[key] = _time_ns(table, ts, channel_map, warnings)
        stamps, keep = times[key]
        if not keep.any():
            raise InputError(f"{name}: time column {ts.source!r} holds no number")
        j = table.index(s.column, f"signal {s.signal}")
        v, _, bad = parse_numbers(
            table.cells(j), decimal=channel_map.decimal, missing=channel_map.missing
        )
        listed = bad & keep
        if listed.any():
            items = [(table.lines[k], table.rows[k][j]) for k in np.flatnonzero(listed).tolist()]
            warnings.append(
                f"{name}: column {s.column!r} ({s.signal}): "
                + _listed(items, "bad cell(s), not numbers")
                + "; read as missing"
            )
        try:
            if (*key, ts.rate_hz) not in bases:
                bases[(*key, ts.rate_hz)] = fit_time_base(
                    stamps[keep],
                    label=f"time column {ts.source!r}",
                    source=ts.describe(csv=True),
                    rate_hz=ts.rate_hz,
                )
            sig, w = place(
                bases[(*key, ts.rate_hz)],
                s.signal,
                v[keep] * s.scale + s.offset,
                s.unit,
                where=s.where(),
                topic=s.column,
                origin_ns=int(stamps[keep].min()),
                copy=False,  # the scaled values are this signal's own array
                bad=bad[keep],
            )
        except ValueError as exc:
            raise InputError(f"{name}: {exc}") from None
        signals[s.signal] = sig
        warnings.extend(f"{name}: {x}" for x in w)
    return Log(signals, warnings=warnings, source=name, sha256=table.sha256)
