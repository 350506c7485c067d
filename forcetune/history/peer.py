"""PEER NGA strong-motion records (``.AT2``): reading and writing.

The format (PEER NGA-West2 flatfile records) is four header lines and the accelerations
in g, a few per line::

    PEER NGA STRONG MOTION DATABASE RECORD
    <event, date, station, component>
    ACCELERATION TIME SERIES IN UNITS OF G
    NPTS=  4000, DT=   .0050 SEC
      .1234567E-02  .2345678E-02 -.3456789E-02 ...

(the older NGA files write the fourth line as ``4000    0.0050    NPTS, DT``; both are
read).  The values are parsed strictly (:mod:`forcetune.history.numbers`), and there must
be exactly ``NPTS`` of them: fewer is a truncated record (a record with gaps), more is
not what the header describes.
"""

from __future__ import annotations

import hashlib
import os
import re
from pathlib import Path

import numpy as np

from forcetune.errors import InputError
from forcetune.history.numbers import parse_count, parse_number, parse_numbers
from forcetune.history.sampled import Sampled
from forcetune.history.units import STANDARD_GRAVITY

_NPTS_DT = re.compile(r"\s*NPTS\s*=\s*([^,\s]+)\s*,\s*DT\s*=\s*(\S+)\s*(?:SEC|S)?\s*", re.I)
_OLD_NPTS_DT = re.compile(r"\s*(\S+)\s+(\S+)\s+NPTS\s*,\s*DT\b.*", re.I)
_UNITS_OF_G = re.compile(r".*\bUNITS\s+OF\s+G\b.*", re.I)
#: Values per data line written by :func:`format_at2`.
PER_LINE = 5


def parse_at2(text: str, source: str) -> tuple[np.ndarray, float, dict[str, str]]:
    """Accelerations (g), the sample interval (s) and the header of ``.AT2`` text.

    Raises
    ------
    InputError
        A header that is not PEER's (naming the line), a unit other than g, a bad or
        missing number (naming line and token), or a count that differs from ``NPTS``.
    """
    lines = text.splitlines()
    if len(lines) < 4:
        raise InputError(f"{source}: {len(lines)} line(s); a PEER .AT2 record has a 4-line header")
    if not _UNITS_OF_G.fullmatch(lines[2]):
        raise InputError(
            f"{source}: line 3 is {lines[2].strip()!r}; a PEER .AT2 record is an acceleration"
            " time series in units of g"
        )
    m = _NPTS_DT.fullmatch(lines[3]) or _OLD_NPTS_DT.fullmatch(lines[3])
    if not m:
        raise InputError(
            f"{source}: line 4 is {lines[3].strip()!r}, not 'NPTS= <count>, DT= <interval> SEC'"
        )
    npts = parse_count(m.group(1), f"{source}: line 4, NPTS")
    dt = parse_number(m.group(2), f"{source}: line 4, DT")
    if not dt > 0:
        raise InputError(f"{source}: line 4: DT = {m.group(2)} s is not a positive interval")
    tokens, where = [], []
    for k, ln in enumerate(lines[4:], start=5):
        parts = ln.split()
        tokens += parts
        where += [k] * len(parts)
    values = parse_numbers(tokens, lambda i: f"{source}: line {where[i]}")
    if values.size != npts:
        last = f" (the last at line {where[-1]})" if where else ""
        raise InputError(
            f"{source}: {values.size} value(s){last} but the header says NPTS = {npts};"
            + (" a truncated record (a record with gaps)" if values.size < npts else "")
        )
    header = {"title": lines[0].strip(), "event": lines[1].strip(), "units": lines[2].strip()}
    return values, dt, header


def read_at2(path: str | os.PathLike) -> Sampled:
    """A PEER ``.AT2`` record as an acceleration in m/s^2."""
    p = Path(path)
    raw = p.read_bytes()
    try:
        text = raw.decode("ascii")
    except UnicodeDecodeError as exc:
        raise InputError(
            f"{p}: byte {exc.start} is not ASCII; a PEER .AT2 record is ASCII text"
        ) from None
    g, dt, header = parse_at2(text, str(p))
    return Sampled(
        g * STANDARD_GRAVITY, 1.0 / dt, "acceleration", str(p), "at2", 0.0,
        hashlib.sha256(raw).hexdigest(), "g", header,
    )  # fmt: skip


def format_at2(accel_g: np.ndarray, dt_s: float, event: str) -> str:
    """``.AT2`` text of an acceleration record (values in g, ``E15.7`` as PEER writes).

    Parameters
    ----------
    accel_g : ndarray, shape (n,)
        Accelerations, g.
    dt_s : float
        Sample interval, s.
    event : str
        The second header line (event, station, component; for a synthetic record, what
        generated it).
    """
    a = np.asarray(accel_g, dtype=float) + 0.0  # no "-0.0"
    if "\n" in event:
        raise ValueError("the event line must be one line")
    out = [
        "PEER NGA STRONG MOTION DATABASE RECORD",
        event,
        "ACCELERATION TIME SERIES IN UNITS OF G",
        f"NPTS= {a.size:7d}, DT= {dt_s:.10g} SEC",
    ]
    for i in range(0, a.size, PER_LINE):
        out.append("".join(f"{v:15.7E}" for v in a[i : i + PER_LINE]))
    return "\n".join(out) + "\n"
