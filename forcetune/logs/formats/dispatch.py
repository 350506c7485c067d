"""One entry point for every command that reads a log: :func:`open_log`.

Dispatch:

- ``.csv``: :func:`forcetune.logs.formats.csv_log.read_csv_log` (a channel map is required);
- an MCAP file in forcetune's block layout (``/rig/<signal>`` channels of
  ``forcetune.SignalBlock``): :func:`forcetune.logs.mcap.reader.read_log` (a channel map
  is not needed and not used);
- RPC III (``.rsp``, ``.tim``, ``.drv``, ``.rpc``), TDMS (``.tdms``) and HDF5 (``.h5``,
  ``.hdf5``), by suffix or, for another suffix, by the file's first bytes:
  :mod:`~forcetune.logs.formats.rpc3`, :mod:`~forcetune.logs.formats.tdms`,
  :mod:`~forcetune.logs.formats.hdf5` (a map is needed unless the channels carry
  forcetune's signal names);
- any other MCAP file (per-sample messages from another logger):
  :func:`forcetune.logs.formats.per_sample.read_per_sample` with the channel map, or a refusal
  that says how to write one (``forcetune info LOG --suggest-map map.toml``).

Every path returns the same :class:`~forcetune.logs.Log`.  :func:`open_log_stream` opens
a log to be read chunk by chunk instead (:class:`~forcetune.logs.stream.LogStream`).
"""

from __future__ import annotations

import os
from pathlib import Path

from forcetune.errors import InputError
from forcetune.logs.channel_map import ChannelMap, as_channel_map
from forcetune.logs.formats import hdf5, per_sample, rpc3, tdms
from forcetune.logs.formats.channels import ChannelFile
from forcetune.logs.formats.csv_log import read_csv_log
from forcetune.logs.log import Log
from forcetune.logs.mcap import reader as mcap_reader
from forcetune.logs.mcap.container import open_mcap
from forcetune.logs.mcap.records import MAGIC as MCAP_MAGIC_BYTES
from forcetune.logs.mcap.stream import stream_log
from forcetune.logs.stream import LogStream, stream_of
from forcetune.logs.suggest import suggest_hint

#: Bytes read to recognise a format by its first bytes.
RECORD_HEAD = 128


def is_csv(path: str | os.PathLike) -> bool:
    """Whether ``path`` is read as CSV (by its suffix)."""
    return Path(path).suffix.lower() in (".csv", ".tsv", ".txt")


#: Formats of named channels: name -> (suffixes, test of the first bytes).
CHANNEL_FORMATS = {
    "rpc3": (rpc3.SUFFIXES, rpc3.is_rpc3),
    "tdms": (tdms.SUFFIXES, tdms.is_tdms),
    "hdf5": (hdf5.SUFFIXES, hdf5.is_hdf5),
}
_READERS = {"rpc3": rpc3.read_rpc3, "tdms": tdms.read_tdms, "hdf5": hdf5.read_hdf5}
_CHANNEL_READERS = {
    "rpc3": rpc3.read_rpc3_channels,
    "tdms": tdms.read_tdms_channels,
    "hdf5": hdf5.read_hdf5_channels,
}


def channel_format(path: str | os.PathLike) -> str | None:
    """``rpc3``, ``tdms`` or ``hdf5`` for a file of named channels (by suffix, else by
    its first bytes), or None (MCAP, CSV)."""
    suffix = Path(path).suffix.lower()
    for fmt, (suffixes, _) in CHANNEL_FORMATS.items():
        if suffix in suffixes:
            return fmt
    if suffix == ".mcap" or is_csv(path):
        return None
    try:
        with open(path, "rb") as fh:
            head = fh.read(RECORD_HEAD)
    except OSError:
        return None
    for fmt, (_, sniff) in CHANNEL_FORMATS.items():
        if sniff(head):
            return fmt
    return None


#: What a user calls each format of :func:`channel_format` (and CSV, MCAP).
FORMAT_NAMES = {"rpc3": "RPC III", "tdms": "TDMS", "hdf5": "HDF5"}


def format_name(path: str | os.PathLike) -> str:
    """The format of a log file as a user names it: ``CSV``, ``RPC III``, ``TDMS``,
    ``HDF5`` or ``MCAP`` (chosen as the readers choose it)."""
    if is_csv(path):
        return "CSV"
    return FORMAT_NAMES.get(channel_format(path) or "", "MCAP")


def unreadable_reason(path: str | os.PathLike) -> str | None:
    """Why ``path`` is no log forcetune reads, judged from its name and first bytes only
    (None: a CSV by its suffix, a file of named channels, or one that starts as an MCAP
    does); what a reader finds further in is for the reader to say."""
    if is_csv(path) or channel_format(path) is not None:
        return None
    try:
        with open(path, "rb") as fh:
            head = fh.read(len(MCAP_MAGIC_BYTES))
    except OSError as exc:
        return f"{path}: cannot be read ({exc.strerror})"
    if head == MCAP_MAGIC_BYTES:
        return None
    return (
        f"{path}: not a log forcetune reads (no MCAP magic at its start, and not CSV"
        " (.csv, .tsv, .txt), RPC III, TDMS or HDF5)"
    )


def source_word(path: str | os.PathLike) -> str:
    """What a signal's source in the file is called: ``column`` (CSV), ``channel`` (RPC
    III, TDMS, HDF5) or ``topic`` (MCAP)."""
    if is_csv(path):
        return "column"
    return "topic" if channel_format(path) is None else "channel"


def read_channels(path: str | os.PathLike) -> ChannelFile:
    """The raw channels of an RPC III, TDMS or HDF5 file (for ``--suggest-map``).

    Raises
    ------
    InputError
        Not one of these formats, or unreadable.
    """
    fmt = channel_format(path)
    if fmt is None:
        raise InputError(f"{path}: not an RPC III, TDMS or HDF5 file")
    return _CHANNEL_READERS[fmt](path)
def _maps_other_topics(cmap: ChannelMap, channels, schemas) -> bool:
    """Whether every topic the map names is in the file and not a forcetune block topic."""
    other = {c.topic for c in channels if not mcap_reader._is_block_channel(c, schemas)}
    topics = {s.topic for s in cmap.signals.values()}
    return bool(topics) and topics <= other


def open_log(
    path: str | os.PathLike,
    channel_map: ChannelMap | str | os.PathLike | None = None,
    *,
    check_crc: bool = True,
) -> Log:
    """Read any log forcetune understands.

    Parameters
    ----------
    path : path-like
        ``.mcap`` (forcetune's block layout, or per-sample messages in ``json``,
        ``protobuf`` or ``cdr``), ``.csv``, RPC III, TDMS or HDF5.
    channel_map : ChannelMap or path-like, optional
        Required for per-sample MCAP and CSV logs
        (:mod:`forcetune.logs.channel_map`).
    check_crc : bool
        Check chunk CRCs (default).

    Returns
    -------
    Log

    Raises
    ------
    InputError
        One line naming the file and the problem (no map where one is needed, missing
        topic or field, not numeric, not MCAP, empty, ...).
    """
    cmap = as_channel_map(channel_map)
    name = str(path)
    fmt = channel_format(path)
    if fmt is not None:
        return _READERS[fmt](path, cmap)
    if is_csv(path):
        if cmap is None:
            raise InputError(
                f"{name}: a CSV log needs a channel map naming its time and signal columns"
                f" (--map FILE; `forcetune info {name} --suggest-map map.toml` writes a starter map)"
            )
        return read_csv_log(path, cmap)
    with open_mcap(path, check_crc=check_crc) as mcap:
        if _mcap_layout(mcap, cmap) == "per_sample":
            return per_sample._read(mcap, cmap)
        log = mcap_reader._read(mcap, None)
    if cmap is not None:
        log.warnings.append(_MAP_NOT_USED.format(name=name, map=cmap.source))
    return log


_MAP_NOT_USED = "{name}: in forcetune's own layout; the channel map {map} is not used"


def _mcap_layout(mcap, cmap: ChannelMap | None) -> str:
    """``native`` (forcetune's block layout) or ``per_sample`` (read through the map).

    Raises
    ------
    InputError
        Per-sample messages and no channel map.
    """
    channels = list(mcap.channels.values())
    block = any(mcap_reader._is_block_channel(c, mcap.schemas) for c in channels)
    if block and cmap is not None and _maps_other_topics(cmap, channels, mcap.schemas):
        return "per_sample"  # e.g. the plot topics of a forcetune log
    if block or (cmap is None and not channels):
        return "native"
    if cmap is None:
        topics = ", ".join(f"{c.topic} ({c.message_encoding or 'no encoding'})" for c in channels)
        raise InputError(
            f"{mcap.name}: per-sample messages from another logger ({topics});"
            f" {suggest_hint(mcap.name)}"
        )
    return "per_sample"


def open_log_stream(
    path: str | os.PathLike,
    channel_map: ChannelMap | str | os.PathLike | None = None,
    *,
    check_crc: bool = True,
) -> LogStream:
    """Open any log forcetune reads to be read chunk by chunk.

    forcetune's own MCAP layout is streamed: memory for a chunk, whatever the log's
    length (:func:`forcetune.logs.mcap.stream.stream_log`); any other format is read
    whole by :func:`open_log` and handed out from memory through the same interface
    (:func:`~forcetune.logs.stream.stream_of`).

    Parameters, raises
        As :func:`open_log`.

    Returns
    -------
    LogStream
    """
    cmap = as_channel_map(channel_map)
    if channel_format(path) is None and not is_csv(path):
        with open_mcap(path, check_crc=check_crc, digest=False) as mcap:
            native = _mcap_layout(mcap, cmap) == "native"
        if native:
            log = stream_log(path, check_crc=check_crc)
            if cmap is not None:
                log.warnings.append(_MAP_NOT_USED.format(name=str(path), map=cmap.source))
            return log
    return stream_of(open_log(path, cmap, check_crc=check_crc))
