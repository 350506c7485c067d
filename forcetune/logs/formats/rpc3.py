"""MTS RPC III time histories (``.rsp``, ``.tim``, ``.drv``, ``.rpc``): reader and writer.

The format (MTS "RPC III file formats"; the reading of it here was checked against the
public descriptions and readers of the format):

Header
    ``NUM_HEADER_BLOCKS`` blocks of 512 bytes, each four 128-byte records of a 32-byte
    keyword and a 96-byte value (ASCII, NUL- or blank-padded).  The first three records
    are ``FORMAT`` (``BINARY`` or ``BINARY_IEEE_LITTLE_END``: little-endian;
    ``BINARY_IEEE_BIG_END``), ``NUM_HEADER_BLOCKS`` and ``NUM_PARAMS`` (records that
    hold a keyword).  Then, in any order: ``FILE_TYPE`` (``TIME_HISTORY``),
    ``DATA_TYPE`` (``SHORT_INTEGER``, the default, or ``FLOATING_POINT``), ``CHANNELS``,
    ``DELTA_T`` (s), ``PTS_PER_FRAME``, ``PTS_PER_GROUP`` (a whole number of frames),
    ``FRAMES``, ``INT_FULL_SCALE`` and, per channel ``n`` = 1..CHANNELS,
    ``DESC.CHAN_n`` (its name), ``UNITS.CHAN_n`` and ``SCALE.CHAN_n``.
Data
    Right after the header: groups, each holding ``PTS_PER_GROUP`` consecutive points
    of channel 1, then of channel 2, ... (demultiplexed by group); ``FRAMES`` frames of
    ``PTS_PER_FRAME`` points per channel in all, the last group padded to full size.
    ``SHORT_INTEGER`` points are 16-bit integers, in engineering units ``int *
    SCALE.CHAN_n``; ``FLOATING_POINT`` points are 32-bit IEEE floats, already in
    engineering units (the scale is not applied; a float file whose scale is not 1 is
    read as stored, with a warning).  ``SAMPLES`` (written by forcetune and some other
    tools) gives the points per channel when they are not a whole number of frames;
    without it every point of the frames is data.

Read rules: a header cut short, a keyword missing or a value that is not a number is an
:class:`~forcetune.errors.InputError` naming the file and the keyword; a data section cut
short gives the complete groups, with a warning saying how much is missing; bytes after
the declared data are not read (a warning says how many, unless they are zero padding of
less than a block).  ``HALF_FRAMES = 1`` and ASCII files are refused (not supported).

The sample rate is ``1 / DELTA_T`` (a rate within 1e-9 of a whole number of Hz is that
number: ``DELTA_T`` is written as a decimal).  The file states no start time: the first
sample is at t = 0.

Written files (:func:`write_rpc3`): ``FLOATING_POINT`` (float32: each value is its
nearest float32, the format's only float type) or ``SHORT_INTEGER`` (``SCALE =
max|x| / INT_FULL_SCALE`` per channel, ``INT_FULL_SCALE`` = 32752, so every value is
within half a step ``SCALE / 2`` of the one given), ``SAMPLES`` set, the last frame padded
with the last value (a player that ignores ``SAMPLES`` holds the end), and per channel
``FORCETUNE_CRC32.CHAN_n``: a CRC-32 of its samples and the header values they depend on
(:func:`~forcetune.logs.formats.channels.channel_crc`).  The reader checks it on a
complete file that has it: a damaged value or header value is refused, not read.
"""

from __future__ import annotations

import hashlib
import math
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from forcetune import __version__
from forcetune.errors import InputError
from forcetune.fileio import atomic_write
from forcetune.logs.channel_map import ChannelMap
from forcetune.logs.formats.channels import ChannelFile, RawChannel, build_log, channel_crc
from forcetune.logs.log import Log

SUFFIXES = (".rsp", ".tim", ".drv", ".rpc")
RECORD = 128
KEY = 32
BLOCK = 512
#: Integer full scale forcetune writes (MTS's usual value).
INT_FULL_SCALE = 32752
_ENDIAN = {"BINARY": "<", "BINARY_IEEE_LITTLE_END": "<", "BINARY_IEEE_BIG_END": ">"}
_TYPES = {"SHORT_INTEGER": "i2", "FLOATING_POINT": "f4"}
#: Header keys every channel's CRC covers (besides its own DESC, UNITS and SCALE).
_LAYOUT_KEYS = (
    "FORMAT", "DATA_TYPE", "CHANNELS", "DELTA_T", "PTS_PER_FRAME", "PTS_PER_GROUP", "FRAMES",
    "SAMPLES",
)  # fmt: skip
#: Header key of a channel's CRC-32 (:func:`~forcetune.logs.formats.channels.channel_crc`).
CRC_KEY = "FORCETUNE_CRC32.CHAN_{}"
#: Data types of :func:`write_rpc3`.
DATA_TYPES = {"float": "FLOATING_POINT", "int16": "SHORT_INTEGER"}


def is_rpc3(head: bytes) -> bool:
    """Whether the first bytes of a file are an RPC III header (``FORMAT`` record)."""
    return head[:KEY].rstrip(b"\x00 ") == b"FORMAT"


@dataclass(frozen=True)
class Header:
    """The keyword records of an RPC III header.

    Attributes
    ----------
    params : dict of str to str
        Keyword -> value text, in file order.
    size : int
        Header length, bytes (``NUM_HEADER_BLOCKS * 512``).
    """

    params: dict[str, str]
    size: int
    path: str

    def text(self, key: str, default: str | None = None) -> str:
        """The value of ``key``.

        Raises
        ------
        InputError
            No such keyword and no default.
        """
        v = self.params.get(key, default)
        if v is None:
            raise InputError(f"{self.path}: RPC III header has no {key}")
        return v

    def integer(self, key: str, default: int | None = None, low: int = 0) -> int:
        """A whole-number value ``>= low``."""
        t = self.text(key, None if default is None else str(default)).strip()
        try:
            v = int(t)
        except ValueError:
            raise InputError(f"{self.path}: RPC III {key} = {t!r} is not a whole number") from None
        if v < low:
            raise InputError(f"{self.path}: RPC III {key} = {v} (must be at least {low})")
        return v

    def number(self, key: str, default: float | None = None) -> float:
        """A finite number."""
        t = self.text(key, None if default is None else repr(default)).strip()
        try:
            v = float(t)
        except ValueError:
            raise InputError(f"{self.path}: RPC III {key} = {t!r} is not a number") from None
        if not math.isfinite(v):
            raise InputError(f"{self.path}: RPC III {key} = {t!r} is not finite")
        return v


def _crc_texts(params: dict, i: int) -> list[str]:
    keys = [*_LAYOUT_KEYS, f"DESC.CHAN_{i}", f"UNITS.CHAN_{i}", f"SCALE.CHAN_{i}"]
    return [f"{k}={params.get(k, '')}" for k in keys]


def _record(data: bytes, i: int) -> tuple[str, str]:
    rec = data[i * RECORD : (i + 1) * RECORD]
    key = rec[:KEY].split(b"\x00", 1)[0].decode("latin-1").strip()
    value = rec[KEY:].split(b"\x00", 1)[0].decode("latin-1").strip()
    return key, value


def read_header(data: bytes, path: str) -> Header:
    """Parse the header records (rules: module docstring).

    Raises
    ------
    InputError
        Not RPC III, cut short, or the three leading records malformed.
    """
    if len(data) < 3 * RECORD:
        raise InputError(
            f"{path}: {len(data)} bytes, shorter than an RPC III header (truncated file?)"
        )
    first = [_record(data, i) for i in range(3)]
    if [k for k, _ in first] != ["FORMAT", "NUM_HEADER_BLOCKS", "NUM_PARAMS"]:
        if first[0][0] == "FORMAT":
            raise InputError(
                f"{path}: RPC III header does not start with FORMAT, NUM_HEADER_BLOCKS,"
                f" NUM_PARAMS (it has {', '.join(k or '(blank)' for k, _ in first)})"
            )
        raise InputError(f"{path}: not an RPC III file (no FORMAT record at its start)")
    head = Header(dict(first), 0, path)
    blocks = head.integer("NUM_HEADER_BLOCKS", low=1)
    size = blocks * BLOCK
    n_params = head.integer("NUM_PARAMS", low=3)
    if n_params > blocks * BLOCK // RECORD:
        raise InputError(
            f"{path}: RPC III NUM_PARAMS = {n_params} does not fit in {blocks} header block(s)"
        )
    if len(data) < size:
        raise InputError(f"{path}: truncated in its RPC III header ({len(data)} of {size} bytes)")
    params: dict[str, str] = {}
    for i in range(blocks * BLOCK // RECORD):
        k, v = _record(data, i)
        if k:
            params[k] = v
    if len(params) < n_params:
        raise InputError(
            f"{path}: RPC III NUM_PARAMS = {n_params} but the header holds {len(params)}"
            " keyword records (damaged header?)"
        )
    return Header(params, size, path)


def read_rpc3_channels(path: str | os.PathLike) -> ChannelFile:
    """The channels of an RPC III time history, in engineering units.

    Returns
    -------
    ChannelFile

    Raises
    ------
    InputError
        One line naming the file and the problem.
    """
    name = str(path)
    p = Path(path)
    if not p.is_file():
        raise InputError(f"{name}: no such file")
    data = p.read_bytes()
    h = read_header(data, name)
    fmt = h.text("FORMAT")
    if fmt not in _ENDIAN:
        raise InputError(
            f"{name}: RPC III FORMAT = {fmt!r} is not supported (BINARY,"
            " BINARY_IEEE_LITTLE_END or BINARY_IEEE_BIG_END)"
        )
    file_type = h.text("FILE_TYPE", "TIME_HISTORY")
    if file_type != "TIME_HISTORY":
        raise InputError(
            f"{name}: RPC III FILE_TYPE = {file_type!r}; only TIME_HISTORY holds a log"
        )
    data_type = h.text("DATA_TYPE", "SHORT_INTEGER")
    if data_type not in _TYPES:
        raise InputError(
            f"{name}: RPC III DATA_TYPE = {data_type!r} (SHORT_INTEGER or FLOATING_POINT)"
        )
    if h.integer("HALF_FRAMES", 0) != 0:
        raise InputError(f"{name}: RPC III HALF_FRAMES = 1 is not supported")
    dtype = np.dtype(_ENDIAN[fmt] + _TYPES[data_type])
    n_ch = h.integer("CHANNELS", low=1)
    dt = h.number("DELTA_T")
    if dt <= 0:
        raise InputError(f"{name}: RPC III DELTA_T = {dt!r} s must be positive")
    ppf = h.integer("PTS_PER_FRAME", low=1)
    ppg = h.integer("PTS_PER_GROUP", low=1)
    if ppg % ppf:
        raise InputError(
            f"{name}: RPC III PTS_PER_GROUP = {ppg} is not a whole number of frames of {ppf}"
        )
    frames = h.integer("FRAMES", low=0)
    points = frames * ppf
    if "SAMPLES" in h.params:
        samples = h.integer("SAMPLES", low=0)
        if samples > points:
            raise InputError(
                f"{name}: RPC III SAMPLES = {samples} is more than FRAMES x PTS_PER_FRAME"
                f" = {points}"
            )
        points = samples
    groups = -(-frames * ppf // ppg)
    group_bytes = ppg * n_ch * dtype.itemsize
    body = len(data) - h.size
    warnings: list[str] = []
    complete = min(groups, body // group_bytes)
    if complete < groups:
        have = complete * ppg
        if have == 0:
            raise InputError(
                f"{name}: truncated: RPC III data holds {body} bytes, not one complete group"
                f" of {group_bytes} bytes ({groups} declared)"
            )
        if have >= points:
            warnings.append(
                f"{name}: truncated: RPC III data holds {complete} of {groups} groups; only"
                f" the padding after the last of the {points} samples per channel is lost"
            )
        else:
            warnings.append(
                f"{name}: truncated: RPC III data holds {complete} of {groups} groups; the"
                f" first {have} of {points} samples per channel are read ({have * dt:.6g} s"
                f" of {points * dt:.6g} s), the rest is missing"
            )
            points = have
    else:
        extra = data[h.size + groups * group_bytes :]
        if extra and (len(extra) >= BLOCK or extra.strip(b"\x00")):
            warnings.append(
                f"{name}: {len(extra)} bytes after the data the RPC III header declares (not read)"
            )
    raw = np.frombuffer(data, dtype, count=complete * ppg * n_ch, offset=h.size)
    per_channel = raw.reshape(complete, n_ch, ppg).transpose(1, 0, 2).reshape(n_ch, -1)
    fs = 1.0 / dt
    if abs(fs - round(fs)) <= 1e-9 * fs:
        fs = float(round(fs))
    channels = []
    whole = complete == groups
    for i in range(1, n_ch + 1):
        scale = h.number(f"SCALE.CHAN_{i}", 1.0)
        stored = per_channel[i - 1, :points]
        if whole and CRC_KEY.format(i) in h.params:
            crc = h.integer(CRC_KEY.format(i))
            if channel_crc(_crc_texts(h.params, i), stored) != crc:
                raise InputError(
                    f"{name}: RPC III channel {i} ({h.params.get(f'DESC.CHAN_{i}')!r}) fails its"
                    f" CRC-32 ({CRC_KEY.format(i)}): the file is damaged"
                )
        with np.errstate(invalid="ignore"):  # a NaN the file holds stays NaN
            v = stored.astype(np.float64)
        if data_type == "SHORT_INTEGER":
            if scale == 0:
                raise InputError(f"{name}: RPC III SCALE.CHAN_{i} = 0")
            v *= scale
        elif scale != 1.0:
            warnings.append(
                f"{name}: RPC III FLOATING_POINT channel {i} has SCALE.CHAN_{i} = {scale:g};"
                " float data are read as stored (the scale applies to integer data); if"
                " this file's writer meant otherwise, set the scale in a channel map"
            )
        units = h.params.get(f"UNITS.CHAN_{i}") or None
        channels.append(RawChannel(h.params.get(f"DESC.CHAN_{i}") or f"CHAN_{i}", v, units, fs))
    return ChannelFile(
        name, "RPC III", channels, warnings=warnings, sha256=hashlib.sha256(data).hexdigest()
    )


def read_rpc3(path: str | os.PathLike, channel_map: ChannelMap | None = None) -> Log:
    """Read an RPC III time history (rules: module docstring and
    :mod:`~forcetune.logs.formats.channels`).

    Parameters
    ----------
    path : path-like
    channel_map : ChannelMap, optional
        Needed unless the channels are named by forcetune's signals (``DESC.CHAN_n`` =
        ``x_cmd``, ``f``, ...) in their SI units.

    Returns
    -------
    Log

    Raises
    ------
    InputError
    """
    return build_log(read_rpc3_channels(path), channel_map)


def _value_text(key: str, v) -> str:
    t = repr(float(v)) if isinstance(v, float) else str(v)
    if len(key) > KEY or len(t.encode("latin-1")) > RECORD - KEY:
        raise InputError(f"RPC III header record {key} = {t!r} is too long")
    return t


def rpc3_bytes(
    channels: Sequence[tuple[str, np.ndarray, str]],
    sample_rate_hz: float,
    *,
    data_type: str = "float",
    time_type: str = "RESPONSE",
    pts_per_frame: int = 1024,
    frames_per_group: int = 1,
) -> bytes:
    """An RPC III time history (rules: module docstring).

    Parameters
    ----------
    channels : sequence of (name, values, unit)
        ``values``: ndarray, shape (n,), one length for all.
    sample_rate_hz : float
    data_type : {"float", "int16"}
        ``FLOATING_POINT`` (float32) or ``SHORT_INTEGER``.
    time_type : str
        ``RESPONSE`` (a log) or ``DRIVE`` (a drive file for the controller).
    pts_per_frame, frames_per_group : int
        Frame size and frames per group.

    Returns
    -------
    bytes

    Raises
    ------
    InputError
        No channel, lengths that differ, a non-finite value, a name too long.
    """
    if data_type not in DATA_TYPES:
        raise InputError(f"RPC III data type {data_type!r} is not one of {', '.join(DATA_TYPES)}")
    if not channels:
        raise InputError("an RPC III file needs at least one channel")
    arrays = [np.asarray(v, dtype=np.float64) for _, v, _ in channels]
    n = arrays[0].size
    if n == 0 or any(a.ndim != 1 or a.size != n for a in arrays):
        raise InputError("RPC III channels must be non-empty and of one length (one rate)")
    for (nm, _, _), a in zip(channels, arrays, strict=True):
        if not np.all(np.isfinite(a)):
            raise InputError(
                f"channel {nm!r} holds values that are not finite (RPC III has no NaN)"
            )
    kind = DATA_TYPES[data_type]
    ppg = pts_per_frame * frames_per_group
    frames = -(-n // pts_per_frame)
    groups = -(-frames // frames_per_group)
    params: dict[str, object] = {
        "FILE_TYPE": "TIME_HISTORY",
        "TIME_TYPE": time_type,
        "DATA_TYPE": kind,
        "CHANNELS": len(channels),
        "DELTA_T": 1.0 / float(sample_rate_hz),
        "PTS_PER_FRAME": pts_per_frame,
        "PTS_PER_GROUP": ppg,
        "FRAMES": frames,
        "SAMPLES": n,
        "HALF_FRAMES": 0,
        "REPEATS": 1,
        "BYPASS_FILTER": 0,
        "INT_FULL_SCALE": INT_FULL_SCALE,
        "PARTITIONS": 1,
        "PART.CHAN_1": 1,
        "PART.NCHAN_1": len(channels),
        "OPERATION": f"forcetune {__version__}",
    }
    stored = []
    for i, ((nm, _, unit), a) in enumerate(zip(channels, arrays, strict=True), start=1):
        peak = float(np.max(np.abs(a)))
        if kind == "SHORT_INTEGER":
            scale = peak / INT_FULL_SCALE if peak > 0 else 1.0
            q = np.clip(np.rint(a / scale), -INT_FULL_SCALE, INT_FULL_SCALE).astype("<i2")
        else:
            scale = 1.0
            q = a.astype("<f4")
        stored.append(q)
        params |= {
            f"DESC.CHAN_{i}": nm,
            f"UNITS.CHAN_{i}": unit,
            f"SCALE.CHAN_{i}": scale,
            f"LOWER_LIMIT.CHAN_{i}": float(a.min()),
            f"UPPER_LIMIT.CHAN_{i}": float(a.max()),
            f"MAP.CHAN_{i}": i,
        }
    texts = {k: _value_text(k, v) for k, v in params.items()} | {"FORMAT": "BINARY"}
    for i, q in enumerate(stored, start=1):
        params[CRC_KEY.format(i)] = channel_crc(_crc_texts(texts, i), q)
    n_params = len(params) + 3
    blocks = -(-n_params // (BLOCK // RECORD))
    records = {"FORMAT": "BINARY", "NUM_HEADER_BLOCKS": blocks, "NUM_PARAMS": n_params} | params
    head = bytearray(blocks * BLOCK)
    for i, (k, v) in enumerate(records.items()):
        rec = k.encode("latin-1").ljust(KEY, b"\x00") + _value_text(k, v).encode("latin-1")
        head[i * RECORD : i * RECORD + len(rec)] = rec
    body = np.empty((groups, len(channels), ppg), dtype=stored[0].dtype)
    for j, q in enumerate(stored):
        padded = np.empty(groups * ppg, dtype=q.dtype)
        padded[:n] = q
        padded[n:] = q[-1]
        body[:, j, :] = padded.reshape(groups, ppg)
    return bytes(head) + body.tobytes()


def write_rpc3(
    path: str | os.PathLike,
    channels: Sequence[tuple[str, np.ndarray, str]],
    sample_rate_hz: float,
    *,
    force: bool = False,
    **options,
) -> Path:
    """Write an RPC III time history atomically (options: :func:`rpc3_bytes`).

    Raises
    ------
    InputError
        Bad channels, or ``path`` exists and ``force`` is false.
    """
    data = rpc3_bytes(channels, sample_rate_hz, **options)
    with atomic_write(path, force) as fh:
        fh.write(data)
    return Path(path)


def write_log_rpc3(log: Log, path: str | os.PathLike, *, force: bool = False, **options) -> Path:
    """Write the signals of a log as an RPC III time history (``TIME_TYPE`` RESPONSE).

    RPC III holds one sample rate and no NaN: signals must share their rate and start and
    be cut to their common span (:meth:`Log.aligned`); metadata, attachments and events
    are not written (HDF5 keeps them: :mod:`~forcetune.logs.formats.hdf5`).

    Raises
    ------
    InputError
    """
    names = list(log.signals)
    fs, _, values = log.aligned(names)
    chans = [(n, values[i], log.signals[n].unit) for i, n in enumerate(names)]
    return write_rpc3(path, chans, fs, force=force, **options)
