"""Channel maps: where each canonical signal is in a log that forcetune did not write.

A channel map is a small TOML file.  For every signal it names the topic and the field
inside the decoded message (MCAP) or the column (CSV), how to bring the raw number to SI,
and where the sample's time comes from::

    format = "forcetune.channel_map/1"

    [time]                      # default time source of every signal
    source = "header.stamp"     # "log_time", "publish_time", a field path, or a CSV column
    unit = "stamp"              # for a field or column: "stamp", "s", "ms", "us" or "ns"
    # rate_hz = 2000.0          # nominal sample rate (optional; else from the stamps)

    [csv]                       # CSV logs only (optional)
    # delimiter = ","           # default: guessed from the header line (, ; tab)
    # comment = "#"             # lines starting with it are skipped (default "#")
    # decimal = "."             # decimal mark of the numbers: "." (default) or ","
    # missing = ["", "NaN"]     # cells that mean "no value" (default: none)

    [signals.x_p]
    topic = "/daq/sample"       # MCAP topic ...
    field = "position[1]"       # ... and field path in the decoded message
    # column = "x_p_mm"         # CSV: the column instead of topic + field
    # channel = "LVDT 1"        # RPC III / TDMS / HDF5: the channel instead (see below)
    # raw_unit = "mm"           # the unit the file states for it (checked when given)
    scale = 0.001               # SI value = raw * scale + offset
    offset = 0.0
    unit = "m"                  # SI unit of the result; for a canonical signal, its unit
    # time = "log_time"         # per-signal override: a source string, or a table as [time]

Field paths
    Dot-separated field names, each optionally followed by array indices:
    ``load.force``, ``position[1]``, ``data.channels[2].value``.  The same path works for
    JSON, protobuf (field names of the schema) and ROS 2 (field names of the msgdef).
Time sources
    ``log_time`` and ``publish_time`` are the MCAP Message record fields (ns on the
    logger's clock; ``log_time`` is when the logger received the message, so it carries
    transport jitter).  A field path with ``unit = "stamp"`` (the default for a field)
    names a time stamp message: ``sec`` + ``nanosec`` (ROS 2
    ``builtin_interfaces/Time``), ``seconds`` + ``nanos`` (``google.protobuf.Timestamp``),
    or ``secs`` + ``nsecs`` (ROS 1), added exactly in integer ns.  A field path with
    ``unit = "s"`` / ``"ms"`` / ``"us"`` / ``"ns"`` names one number in that unit (ns
    integers are kept exact; seconds as floating point are as exact as the file).  In a
    CSV map, ``source`` is the time column (default unit ``s``).
Channels (RPC III, TDMS, HDF5)
    ``channel`` names a channel by its name in the file: an RPC III ``DESC.CHAN_n``, a
    TDMS ``group/channel`` (or ``channel`` alone when no other group has one of that
    name), an HDF5 dataset path (``/daq/load``; ``/daq/data[2]`` for column 2 of a 2-D
    dataset).  The default time source (``log_time``, or no ``[time]``) means the file's
    own sample interval (RPC III ``DELTA_T``, TDMS ``wf_increment``, an HDF5 dataset's
    ``sample_rate_hz`` / ``dt`` attribute); a ``[time] source`` naming a channel of
    the file reads its numbers as time stamps (unit ``s`` unless given), as a CSV
    time column.  Details: :mod:`forcetune.logs.formats.channels`.
CSV numbers
    Every cell is read by one strict grammar (:mod:`forcetune.number_text`): optional
    sign, ASCII digits, one decimal mark, optional exponent (``-0.25``, ``1e-3``).
    ``[csv] decimal = ","`` declares a decimal comma instead of the point (then the
    delimiter cannot be ``,``).  ``[csv] missing`` lists the exact cell texts that mean
    "no value" (an empty cell ``""``, ``"NaN"``, a sentinel like ``"-9999"``): such a cell
    is a missing value (NaN, reported).  Any other cell (``1_000``, ``n/a``, ``inf``,
    non-ASCII digits, a number cut short) is a bad cell: reported with its line and
    column and read as missing, never as a number.

:func:`load_channel_map` validates everything on load and raises
:class:`~forcetune.errors.InputError` with one line naming the file, the key and the
value.
"""

from __future__ import annotations

import math
import os
import re
import tomllib
from dataclasses import dataclass, field
from typing import Any

from forcetune.errors import InputError
from forcetune.fileio import regular_file
from forcetune.logs.log import SIGNALS
from forcetune.number_text import DECIMAL_MARKS

#: Value of the ``format`` key.
FORMAT = "forcetune.channel_map/1"
#: Time sources that are MCAP Message record fields.
RECORD_TIMES = ("log_time", "publish_time")
#: Units of a time field or column; ``stamp`` is a sec + nanosec message.
TIME_UNITS = {"stamp": None, "s": 1e9, "ms": 1e6, "us": 1e3, "ns": 1}
#: Field names of a time stamp message: (seconds, nanoseconds) pairs.
STAMP_FIELDS = (("sec", "nanosec"), ("seconds", "nanos"), ("secs", "nsecs"), ("sec", "nsec"))

_SEGMENT = re.compile(r"([^.\[\]\s]+)((?:\[\d+\])*)")
_INDEX = re.compile(r"\[(\d+)\]")
_SIGNAL_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
_TOP_KEYS = {"format", "time", "csv", "signals", "description"}
_TIME_KEYS = {"source", "unit", "rate_hz"}
_CSV_KEYS = {"delimiter", "comment", "decimal", "missing"}
_SIGNAL_KEYS = {
    "topic", "field", "column", "channel", "raw_unit", "scale", "offset", "unit", "time", "rate_hz"
}  # fmt: skip


@dataclass(frozen=True)
class FieldPath:
    """A path to a value inside a decoded message: names and array indices.

    Attributes
    ----------
    text : str
        As written, e.g. ``"data.position[2]"``.
    parts : tuple of str or int
        ``("data", "position", 2)``.
    """

    text: str
    parts: tuple[str | int, ...]

    @classmethod
    def parse(cls, text: str) -> FieldPath:
        """Parse ``a.b[2].c``.

        Raises
        ------
        ValueError
            If the text is not a field path.
        """
        if not isinstance(text, str) or not text.strip():
            raise ValueError("an empty field path")
        parts: list[str | int] = []
        for seg in text.split("."):
            m = _SEGMENT.fullmatch(seg)
            if not m:
                raise ValueError(f"{text!r} is not a field path (like data.position[2])")
            parts.append(m.group(1))
            parts.extend(int(i) for i in _INDEX.findall(m.group(2)))
        return cls(text, tuple(parts))

    def child(self, name: str) -> FieldPath:
        """The path of field ``name`` inside this one."""
        return FieldPath(f"{self.text}.{name}", (*self.parts, name))

    def __str__(self) -> str:
        return self.text


def format_path(parts: tuple[str | int, ...]) -> str:
    """Text of a path given as parts: ``("a", 2, "b")`` -> ``"a[2].b"``."""
    out = ""
    for p in parts:
        if isinstance(p, int):
            out += f"[{p}]"
        else:
            out += ("." if out else "") + p
    return out


@dataclass(frozen=True)
class TimeSource:
    """Where the time of each sample comes from.

    Attributes
    ----------
    source : str
        ``log_time``, ``publish_time``, a field path, or a CSV column.
    unit : str or None
        For a field or column: ``stamp``, ``s``, ``ms``, ``us`` or ``ns``; None for the
        record times, and when the map does not say (then a field of an MCAP message is
        a ``stamp`` and a CSV column is in ``s``: see :meth:`resolved_unit`).
    rate_hz : float or None
        Nominal sample rate, Hz, if the map gives one.
    """

    source: str = "log_time"
    unit: str | None = None
    rate_hz: float | None = None

    @property
    def is_record_time(self) -> bool:
        """True for ``log_time`` / ``publish_time``."""
        return self.source in RECORD_TIMES

    @property
    def path(self) -> FieldPath:
        """The field path (not for record times)."""
        return FieldPath.parse(self.source)

    def resolved_unit(self, csv: bool = False) -> str | None:
        """The unit, with the default filled in: ``stamp`` for an MCAP field, ``s`` for a
        CSV column, None for the record times."""
        if self.is_record_time:
            return None
        return self.unit or ("s" if csv else "stamp")

    def ns_per_unit(self, csv: bool = False) -> float:
        """ns per unit of a numeric time field or column (``s`` -> 1e9)."""
        unit = self.resolved_unit(csv)
        if unit in (None, "stamp"):
            raise ValueError(f"time source {self.source!r} is not a number with a unit")
        return TIME_UNITS[unit]

    def describe(self, csv: bool = False) -> str:
        """``log_time``, ``header.stamp``, ``t (s)``."""
        unit = self.resolved_unit(csv)
        if unit in (None, "stamp"):
            return self.source
        return f"{self.source} ({unit})"


@dataclass(frozen=True)
class ChannelSpec:
    """One signal of a channel map.

    Attributes
    ----------
    signal : str
        Canonical name.
    topic : str or None
        MCAP topic.
    field : FieldPath or None
        Field inside the decoded message.
    column : str or None
        CSV column.
    scale, offset : float
        ``SI value = raw * scale + offset``.
    unit : str
        SI unit of the result.
    time : TimeSource
    channel : str or None
        Channel of an RPC III, TDMS or HDF5 file, by its name there
        (:mod:`forcetune.logs.formats.channels`).
    raw_unit : str or None
        The unit that file states for the channel, if the map gives one: a file that
        states another unit is refused (the scale was written for this one).
    """

    signal: str
    topic: str | None
    field: FieldPath | None
    column: str | None
    scale: float
    offset: float
    unit: str
    time: TimeSource
    channel: str | None = None
    raw_unit: str | None = None

    def where(self) -> str:
        """``/topic field`` or ``column c``, for messages."""
        if self.topic is not None:
            return f"{self.topic} {self.field}"
        if self.channel is not None:
            return f"channel {self.channel!r}"
        return f"column {self.column!r}"


@dataclass(frozen=True)
class ChannelMap:
    """A validated channel map.

    Attributes
    ----------
    signals : dict of str to ChannelSpec
        By canonical name, in file order.
    source : str
        File the map was read from (for messages).
    delimiter : str or None
        CSV delimiter, if given.
    comment : str or None
        CSV comment prefix, if given.
    time : TimeSource
        The default time source (``[time]``).
    decimal : str
        Decimal mark of CSV numbers, ``.`` or ``,``.
    missing : tuple of str
        CSV cell texts that mean "no value".
    """

    signals: dict[str, ChannelSpec]
    source: str = "channel map"
    delimiter: str | None = None
    comment: str | None = None
    time: TimeSource = field(default_factory=TimeSource)
    decimal: str = "."
    missing: tuple[str, ...] = ()

    def for_mcap(self, log_name: str) -> None:
        """Check every signal names a topic and a field.

        Raises
        ------
        InputError
        """
        for s in self.signals.values():
            if s.topic is None or s.field is None:
                raise InputError(
                    f"{self.source}: signals.{s.signal} has no topic and field (needed to read"
                    f" the MCAP log {log_name})"
                )

    def for_csv(self, log_name: str) -> None:
        """Check every signal names a column.

        Raises
        ------
        InputError
        """
        for s in self.signals.values():
            if s.column is None:
                raise InputError(
                    f"{self.source}: signals.{s.signal} has no column (needed to read the CSV"
                    f" log {log_name})"
                )
            if s.time.is_record_time:
                raise InputError(
                    f"{self.source}: signals.{s.signal}: time source {s.time.source!r} is an"
                    f" MCAP record field; a CSV log needs its time column ([time] source)"
                )


    def for_channels(self, log_name: str, kind: str) -> None:
        """Check every signal names a channel (RPC III, TDMS, HDF5 files).

        Raises
        ------
        InputError
        """
        for s in self.signals.values():
            if s.channel is None:
                raise InputError(
                    f"{self.source}: signals.{s.signal} has no channel (needed to read the"
                    f" {kind} log {log_name})"
                )


def _number(src: str, key: str, v: Any, *, positive: bool = False, nonzero: bool = False) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise InputError(f"{src}: {key} = {v!r} is not a number")
    x = float(v)
    if not math.isfinite(x):
        raise InputError(f"{src}: {key} = {v!r} is not finite")
    if positive and x <= 0:
        raise InputError(f"{src}: {key} = {v!r} must be positive")
    if nonzero and x == 0:
        raise InputError(f"{src}: {key} = {v!r} must not be zero")
    return x


def _string(src: str, key: str, v: Any) -> str:
    if not isinstance(v, str) or not v.strip():
        raise InputError(f"{src}: {key} = {v!r} is not a non-empty string")
    return v


def _check_keys(src: str, where: str, table: dict, allowed: set[str]) -> None:
    for k in table:
        if k not in allowed:
            raise InputError(
                f"{src}: {where}unknown key {k!r} (expected one of: {', '.join(sorted(allowed))})"
            )


def _time(
    src: str, key: str, v: Any, default: TimeSource | None, columns: bool = False
) -> TimeSource:
    """A time source; ``columns``: a CSV map, whose time column is any header text
    (``Time [ms]``), not a field path."""
    if isinstance(v, str):
        v = {"source": v}
    if not isinstance(v, dict):
        raise InputError(f"{src}: {key} = {v!r} must be a string or a table")
    _check_keys(src, f"{key}: ", v, _TIME_KEYS)
    base = default or TimeSource()
    source = _string(src, f"{key}.source", v["source"]) if "source" in v else base.source
    if "unit" in v:
        unit = _string(src, f"{key}.unit", v["unit"])
        if unit not in TIME_UNITS:
            raise InputError(f"{src}: {key}.unit = {unit!r} is not one of {', '.join(TIME_UNITS)}")
    elif "source" in v:
        unit = None
    else:
        unit = base.unit
    rate = (
        _number(src, f"{key}.rate_hz", v["rate_hz"], positive=True)
        if "rate_hz" in v
        else base.rate_hz
    )
    if source in RECORD_TIMES:
        if "unit" in v:
            raise InputError(f"{src}: {key}.unit: {source} is in ns by definition; remove the unit")
        unit = None
    elif not columns:
        try:
            FieldPath.parse(source)
        except ValueError as exc:
            raise InputError(f"{src}: {key}.source: {exc}") from None
    return TimeSource(source, unit, rate)


def parse_channel_map(data: dict[str, Any], source: str = "channel map") -> ChannelMap:
    """Validate a channel map given as a dict (the parsed TOML).

    Parameters
    ----------
    data : dict
    source : str
        Name of the file, for messages.

    Returns
    -------
    ChannelMap

    Raises
    ------
    InputError
        One line naming the file, the key and the value.
    """
    src = source
    _check_keys(src, "", data, _TOP_KEYS)
    fmt = data.get("format")
    if fmt != FORMAT:
        raise InputError(f"{src}: format = {fmt!r}; expected {FORMAT!r}")
    csv = data.get("csv", {})
    if not isinstance(csv, dict):
        raise InputError(f"{src}: csv must be a table")
    _check_keys(src, "csv: ", csv, _CSV_KEYS)
    delimiter = csv.get("delimiter")
    if delimiter is not None and (not isinstance(delimiter, str) or len(delimiter) != 1):
        raise InputError(f"{src}: csv.delimiter = {delimiter!r} must be one character")
    comment = csv.get("comment")
    if comment is not None and (not isinstance(comment, str) or not comment):
        raise InputError(f"{src}: csv.comment = {comment!r} must be a non-empty string")
    decimal = csv.get("decimal", ".")
    if decimal not in DECIMAL_MARKS:
        raise InputError(
            f"{src}: csv.decimal = {decimal!r} must be one of {', '.join(map(repr, DECIMAL_MARKS))}"
        )
    if decimal == delimiter:
        raise InputError(
            f"{src}: csv.decimal = {decimal!r} is also the delimiter; set csv.delimiter to ';'"
            " or a tab"
        )
    missing = csv.get("missing", [])
    if not isinstance(missing, list) or not all(isinstance(m, str) for m in missing):
        raise InputError(
            f"{src}: csv.missing = {missing!r} must be a list of strings (e.g. [\"\", \"NaN\"])"
        )
    sigs = data.get("signals")
    columns = "csv" in data or (
        isinstance(sigs, dict) and any(isinstance(s, dict) and "column" in s for s in sigs.values())
    )
    default_time = _time(src, "time", data.get("time", {"source": "log_time"}), None, columns)
    if not isinstance(sigs, dict) or not sigs:
        raise InputError(
            f"{src}: no [signals.<name>] tables; the map must name at least one signal"
        )
    out: dict[str, ChannelSpec] = {}
    for name, spec in sigs.items():
        key = f"signals.{name}"
        if not _SIGNAL_NAME.match(name):
            raise InputError(f"{src}: {key}: {name!r} is not a signal name (letters, digits, _)")
        if not isinstance(spec, dict):
            raise InputError(f"{src}: {key} must be a table")
        _check_keys(src, f"{key}: ", spec, _SIGNAL_KEYS)
        topic = _string(src, f"{key}.topic", spec["topic"]) if "topic" in spec else None
        fpath = None
        if "field" in spec:
            try:
                fpath = FieldPath.parse(_string(src, f"{key}.field", spec["field"]))
            except ValueError as exc:
                raise InputError(f"{src}: {key}.field: {exc}") from None
        column = _string(src, f"{key}.column", spec["column"]) if "column" in spec else None
        channel = _string(src, f"{key}.channel", spec["channel"]) if "channel" in spec else None
        raw_unit = _string(src, f"{key}.raw_unit", spec["raw_unit"]) if "raw_unit" in spec else None
        if (topic is None) != (fpath is None):
            missing = "field" if fpath is None else "topic"
            raise InputError(f"{src}: {key} has a {'topic' if topic else 'field'} but no {missing}")
        if topic is None and column is None and channel is None:
            raise InputError(
                f"{src}: {key} names neither a topic + field (MCAP), a column (CSV) nor a"
                " channel (RPC III, TDMS, HDF5)"
            )
        scale = _number(src, f"{key}.scale", spec.get("scale", 1.0), nonzero=True)
        offset = _number(src, f"{key}.offset", spec.get("offset", 0.0))
        if "unit" in spec:
            unit = _string(src, f"{key}.unit", spec["unit"])
        elif name in SIGNALS:
            unit = SIGNALS[name][0]
        else:
            raise InputError(f"{src}: {key} has no unit (needed for a non-canonical signal)")
        if name in SIGNALS and unit != SIGNALS[name][0]:
            si = SIGNALS[name][0]
            raise InputError(
                f"{src}: {key}.unit = {unit!r}: {name} is in {si!r}; set scale (and offset) to"
                f" convert the raw values to {si}"
            )
        t = default_time
        if "time" in spec:
            t = _time(src, f"{key}.time", spec["time"], default_time, columns)
        if "rate_hz" in spec:
            rate = _number(src, f"{key}.rate_hz", spec["rate_hz"], positive=True)
            t = TimeSource(t.source, t.unit, rate)
        out[name] = ChannelSpec(
            name, topic, fpath, column, scale, offset, unit, t, channel, raw_unit
        )
    return ChannelMap(out, src, delimiter, comment, default_time, decimal, tuple(missing))


def load_channel_map(path: str | os.PathLike) -> ChannelMap:
    """Read and validate a channel map (TOML).

    Raises
    ------
    InputError
        Missing file, not TOML, or an invalid entry (one line naming file, key, value).
    """
    if not os.path.exists(path):
        raise InputError(f"{path}: no such channel map file")
    p = regular_file(path, "channel map file")
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except UnicodeDecodeError:
        raise InputError(f"{p}: not a text file (a channel map is TOML)") from None
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"{p}: not valid TOML ({exc})") from None
    return parse_channel_map(data, str(p))


def as_channel_map(m: ChannelMap | str | os.PathLike | dict | None) -> ChannelMap | None:
    """Accept a map, a path to one, or a parsed dict."""
    if m is None or isinstance(m, ChannelMap):
        return m
    if isinstance(m, dict):
        return parse_channel_map(m)
    return load_channel_map(m)
