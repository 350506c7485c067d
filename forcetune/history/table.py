"""Records in tables: CSV text, NumPy ``.npz`` and MATLAB ``.mat`` files.

A table holds a time column and a value column (a force, or a ground acceleration).
:class:`ColumnMap` says which, and in which units; by default a force file has the
contracts' columns ``time_s`` and ``f_des_N`` (the files ``forcetune excite --kind force``
writes, and ``f_des`` in its NPZ/MAT files), and a file of exactly two columns is read as
time and value in that order.  An NPZ or MAT file may give ``sample_rate_hz`` instead of
a time array.

CSV: UTF-8 text, ``#`` comment lines, a header line naming the columns (or no header:
two columns of numbers), cells separated by ``,``, ``;``, tab or blanks.  Every cell is
parsed strictly (:mod:`forcetune.history.numbers`); an empty cell is a gap, and a record
with gaps is refused (one line naming the line and column).
"""

from __future__ import annotations

import csv
import hashlib
import io
import os
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from forcetune.errors import InputError
from forcetune.history.numbers import DECIMAL, parse_numbers
from forcetune.history.sampled import Sampled, uniform_time_base
from forcetune.history.units import SI, to_si, unit_from_name

#: File suffixes read as tables, by format.
TABLE_FORMATS = {".csv": "csv", ".txt": "csv", ".dat": "csv", ".npz": "npz", ".mat": "mat"}
#: Default value columns of a force table, in order of preference.
FORCE_COLUMNS = ("f_des_N", "f_des")
TIME_COLUMN = "time_s"
RATE_KEY = "sample_rate_hz"
_DELIMITERS = (",", ";", "\t")


@dataclass(frozen=True)
class ColumnMap:
    """Which columns of a table hold time and value, and their units.

    Attributes
    ----------
    time : str, optional
        Time column (default ``time_s``, or the first of two columns).
    value : str, optional
        Value column (default ``f_des_N``/``f_des`` for a force, or the second of two
        columns).
    time_unit : str, optional
        ``s`` or ``ms`` (default: from the column name, else ``s``).
    value_unit : str, optional
        ``N``/``kN`` or ``g``/``m/s^2``/``cm/s^2`` (default: from the column name; a force
        column named ``f_des`` is in N; an acceleration's unit must be stated).
    """

    time: str | None = None
    value: str | None = None
    time_unit: str | None = None
    value_unit: str | None = None


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _pick(names: list[str], cmap: ColumnMap, quantity: str, source: str) -> tuple[str, str]:
    """(time column, value column) among ``names``."""
    listed = ", ".join(repr(n) for n in names)

    def need(name: str, what: str) -> str:
        if name not in names:
            raise InputError(f"{source}: no {what} column {name!r}; it has {listed}")
        return name

    two = len(names) == 2
    if cmap.time is not None:
        time = need(cmap.time, "time")
    elif TIME_COLUMN in names or not two:
        time = need(TIME_COLUMN, "time")
    else:
        time = names[0]
    if cmap.value is not None:
        value = need(cmap.value, "value")
    else:
        defaults = [c for c in FORCE_COLUMNS if c in names] if quantity == "force" else []
        others = [n for n in names if n != time]
        if defaults:
            value = defaults[0]
        elif len(others) == 1:
            value = others[0]
        else:
            want = "f_des_N" if quantity == "force" else "the acceleration"
            raise InputError(
                f"{source}: which column is {want}? it has {listed} (name it with --value-column)"
            )
    if value == time:
        raise InputError(f"{source}: the time and value columns are both {time!r}")
    return time, value


def _units(time: str, value: str, cmap: ColumnMap, quantity: str, source: str):
    """Factors to SI of the time and value columns, and the value's unit."""
    t_unit = cmap.time_unit or unit_from_name(time, "time") or "s"
    v_unit = cmap.value_unit or unit_from_name(value, quantity)
    if v_unit is None and quantity == "force" and value in FORCE_COLUMNS:
        v_unit = SI["force"]
    if v_unit is None:
        hint = "g or m/s^2" if quantity == "acceleration" else "N or kN"
        raise InputError(
            f"{source}: the unit of column {value!r} is not stated; give it with"
            f" --value-unit ({hint})"
        )
    return to_si("time", t_unit, source), to_si(quantity, v_unit, source), v_unit


def _split(line: str, delimiter: str | None) -> list[str]:
    if delimiter is None:
        return line.split()
    return next(csv.reader(io.StringIO(line), delimiter=delimiter))


def read_csv_table(path: str | os.PathLike, quantity: str, cmap: ColumnMap) -> Sampled:
    """A record from CSV text (see the module docstring)."""
    p = Path(path)
    src = str(p)
    try:
        text = p.read_text(encoding="utf-8-sig")
    except UnicodeDecodeError:
        raise InputError(f"{src}: not UTF-8 text (a CSV record is text)") from None
    lines = [
        (k + 1, ln)
        for k, ln in enumerate(text.splitlines())
        if ln.strip() and not ln.lstrip().startswith("#")
    ]
    if not lines:
        raise InputError(f"{src}: no data (empty, or comments only)")
    first = lines[0][1]
    counts = {d: first.count(d) for d in _DELIMITERS}
    delimiter = max(counts, key=counts.get) if max(counts.values()) else None
    head = [c.strip() for c in _split(first, delimiter)]
    headerless = all(DECIMAL.fullmatch(c) for c in head)
    if headerless:
        if len(head) != 2 or cmap.time is not None or cmap.value is not None:
            raise InputError(
                f"{src}: line {lines[0][0]}: no header line naming the columns (a file"
                " without one must have exactly two: time and value)"
            )
        names, rows = ["time", "value"], lines
    else:
        names, rows = head, lines[1:]
    if len(set(names)) != len(names):
        raise InputError(f"{src}: line {lines[0][0]}: a column name appears twice ({head})")
    if not rows:
        raise InputError(f"{src}: a header but no data rows")
    time, value = _pick(names, cmap, quantity, src)
    jt, jv = names.index(time), names.index(value)
    t_cells, v_cells, line_no = [], [], []
    for k, ln in rows:
        cells = _split(ln, delimiter)
        for j, col in ((jt, time), (jv, value)):
            if j >= len(cells) or not cells[j].strip(" \t"):
                raise InputError(
                    f"{src}: line {k}: no value in column {col!r}; a record with gaps cannot"
                    " be played"
                )
        t_cells.append(cells[jt])
        v_cells.append(cells[jv])
        line_no.append(k)

    def where(col: str):
        return lambda i: f"{src}: line {line_no[i]}, column {col!r}"

    t = parse_numbers(t_cells, where(time))
    v = parse_numbers(v_cells, where(value))
    t_si, v_si, v_unit = _units(time, value, cmap, quantity, src)
    fs, t0 = uniform_time_base(t * t_si, src, lambda i: f"line {line_no[i]}")
    return Sampled(
        v * v_si, fs, quantity, src, "csv", t0, _sha256(p), v_unit,
        {"columns": [time, value], "delimiter": delimiter or "blanks"},
    )  # fmt: skip


def _array(data, key: str, src: str) -> np.ndarray:
    a = np.asarray(data[key])
    if a.dtype.kind not in "fiu":
        raise InputError(f"{src}: {key!r} holds {a.dtype} values, not real numbers")
    a = np.squeeze(a).astype(np.float64)
    if a.ndim > 1:
        raise InputError(f"{src}: {key!r} has shape {a.shape}; one column is needed")
    return np.atleast_1d(a)


def read_array_table(path: str | os.PathLike, quantity: str, cmap: ColumnMap) -> Sampled:
    """A record from an ``.npz`` or ``.mat`` file (see the module docstring)."""
    p = Path(path)
    src, fmt = str(p), TABLE_FORMATS[p.suffix.lower()]
    try:
        if fmt == "npz":
            with np.load(p, allow_pickle=False) as z:
                data = {k: z[k] for k in z.files}
        else:
            from scipy.io import loadmat

            data = {k: v for k, v in loadmat(p).items() if not k.startswith("__")}
    except (OSError, ValueError, zipfile.BadZipFile, NotImplementedError, TypeError) as exc:
        raise InputError(f"{src}: not a readable {fmt.upper()} file ({exc})") from None
    names = [k for k in data if k != RATE_KEY]
    has_time = (cmap.time or TIME_COLUMN) in data
    if not has_time and RATE_KEY not in data:
        raise InputError(
            f"{src}: neither a time array {cmap.time or TIME_COLUMN!r} nor {RATE_KEY!r};"
            f" it has {', '.join(repr(k) for k in data)}"
        )
    if has_time:
        time, value = _pick(names, cmap, quantity, src)
    else:
        fake = [TIME_COLUMN, *names]
        time, value = _pick(fake, ColumnMap(TIME_COLUMN, cmap.value), quantity, src)
    t_si, v_si, v_unit = _units(time, value, cmap, quantity, src)
    v = _array(data, value, src)
    rate = None
    if RATE_KEY in data:
        r = _array(data, RATE_KEY, src)
        if r.size != 1:
            raise InputError(f"{src}: {RATE_KEY!r} must be one number")
        rate = float(r[0])
        if not (np.isfinite(rate) and rate > 0):
            raise InputError(f"{src}: {RATE_KEY} = {rate!r} is not a positive rate")
    t0 = 0.0
    if has_time:
        t = _array(data, time, src)
        if t.size != v.size:
            raise InputError(f"{src}: {time!r} has {t.size} values but {value!r} has {v.size}")
        if not np.all(np.isfinite(t)):
            i = int(np.flatnonzero(~np.isfinite(t))[0])
            raise InputError(f"{src}: {time!r}[{i}] is {t[i]!r}; the time column must be finite")
        fs, t0 = uniform_time_base(t * t_si, src, lambda i: f"{time}[{i}]")
        if rate is not None and abs(rate - fs) > 1e-6 * fs:
            raise InputError(
                f"{src}: {RATE_KEY} = {rate:g} Hz but {time!r} is sampled at {fs:.9g} Hz"
                " (a rate mismatch)"
            )
    else:
        fs = rate
    return Sampled(v * v_si, fs, quantity, src, fmt, t0, _sha256(p), v_unit,
                   {"columns": [time if has_time else RATE_KEY, value]})  # fmt: skip
