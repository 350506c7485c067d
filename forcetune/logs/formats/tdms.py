"""NI TDMS files (``.tdms``), read and written with npTDMS.

Reading: every numeric channel of every group is a channel named ``group/channel`` (a map
may name it by ``channel`` alone when no other group has one of that name), in the unit of
its ``unit_string`` property, sampled at ``1 / wf_increment`` from ``wf_start_offset`` s
(NI's waveform properties; a channel without ``wf_increment`` needs a map with
``rate_hz`` or a time channel).  File properties become the log's metadata.  A file npTDMS
cannot parse is an :class:`~forcetune.errors.InputError`; what npTDMS reports while reading
a damaged file (a last segment cut short, ...) becomes the log's warnings, and a channel
with fewer samples than its ``wf_samples`` property (which forcetune writes) is said to be
truncated.

Writing (:func:`write_log_tdms`): one group ``forcetune``, one float64 channel per
signal named by its canonical name, with ``unit_string``, ``wf_increment``,
``wf_start_offset`` (s, from the earliest signal), ``wf_samples`` and
``forcetune_t0_ns`` (the start on the log's clock, int64 ns) and ``forcetune_crc32``
(a CRC-32 of the values and those properties: a complete channel that fails it is
refused); the run metadata as file properties
``forcetune.<key>``.  Values read back bit-identical.
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import logging
import os
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from forcetune.errors import InputError
from forcetune.fileio import atomic_write
from forcetune.logs.channel_map import ChannelMap
from forcetune.logs.formats.channels import ChannelFile, RawChannel, build_log, channel_crc
from forcetune.logs.log import Log

SUFFIXES = (".tdms",)
MAGIC = b"TDSm"
GROUP = "forcetune"
_META = "forcetune."
#: Channel property: the first sample's time on the log's clock, int64 ns (exact).
_T0 = "forcetune_t0_ns"
#: Channel property: CRC-32 of the values and the properties they depend on.
_CRC = "forcetune_crc32"


def _crc_texts(name: str, props) -> list[str]:
    keys = ("unit_string", "wf_increment", "wf_start_offset", "wf_samples", _T0)
    return [f"name={name}", *(f"{k}={props.get(k)!r}" for k in keys)]


#: Longest message of npTDMS kept in a warning, characters.
_MESSAGE_CHARS = 160


def is_tdms(head: bytes) -> bool:
    """Whether the first bytes of a file are a TDMS lead-in."""
    return head[:4] == MAGIC


class _Collect(logging.Handler):
    def __init__(self) -> None:
        super().__init__(logging.WARNING)
        self.messages: list[str] = []

    def emit(self, record: logging.LogRecord) -> None:
        text = record.getMessage()
        self.messages.append(text if len(text) <= _MESSAGE_CHARS else text[:_MESSAGE_CHARS] + "...")


@contextlib.contextmanager
def _nptdms_messages() -> Iterator[list[str]]:
    """npTDMS's log messages while reading (kept from stderr, returned as warnings).

    npTDMS gives each of its module loggers a handler that prints to stderr; while
    reading, those loggers hand their records to a collector instead.
    """
    from nptdms.log import log_manager

    collect = _Collect()
    saved = []
    for log in log_manager.loggers.values():
        saved.append((log, log.handlers[:], log.propagate))
        log.handlers = [collect]
        log.propagate = False
    try:
        yield collect.messages
    finally:
        for log, handlers, propagate in saved:
            log.handlers = handlers
            log.propagate = propagate


def _plain(v):
    """A property value as Python writes and npTDMS reads it back (int, float, str)."""
    if isinstance(v, (np.integer, int)) and not isinstance(v, bool):
        return int(v)
    if isinstance(v, (np.floating, float)):
        return float(v)
    return str(v)


def _float(props, key: str) -> float | None:
    v = props.get(key)
    try:
        return None if v is None else float(v)
    except (TypeError, ValueError):
        return None


def read_tdms_channels(path: str | os.PathLike) -> ChannelFile:
    """The numeric channels of a TDMS file.

    Raises
    ------
    InputError
        Missing file, not TDMS, or a file npTDMS cannot parse.
    """
    from nptdms import TdmsFile

    name = str(path)
    p = Path(path)
    if not p.is_file():
        raise InputError(f"{name}: no such file")
    data = p.read_bytes()
    if not is_tdms(data[:4]):
        raise InputError(f"{name}: not a TDMS file (no TDSm lead-in)")
    with _nptdms_messages() as messages:
        try:
            f = TdmsFile.read(io.BytesIO(data))
            groups = [(g.name, g.channels()) for g in f.groups()]
            found = [(g, c, c[:]) for g, chans in groups for c in chans]
        except Exception as exc:  # npTDMS raises struct, value, unicode and its own errors
            raise InputError(
                f"{name}: not a readable TDMS file ({type(exc).__name__}: {exc})"
            ) from None
    warnings = [f"{name}: npTDMS: {m}" for m in dict.fromkeys(messages)]
    channels = []
    for group, c, values in found:
        if values.dtype.kind not in "iuf":
            continue
        props = c.properties
        inc = _float(props, "wf_increment")
        rate = 1.0 / inc if inc and inc > 0 else None
        if rate is not None and abs(rate - round(rate)) <= 1e-9 * rate:
            rate = float(round(rate))
        start = _float(props, "wf_start_offset") or 0.0
        t0 = props.get(_T0)
        t0_ns = int(t0) if isinstance(t0, (int, np.integer)) else round(start * 1e9)
        declared = props.get("wf_samples")
        if isinstance(declared, (int, np.integer)) and values.size > int(declared):
            raise InputError(
                f"{name}: TDMS channel {group}/{c.name} holds {values.size} samples, more than"
                f" its wf_samples = {int(declared)}: the file is damaged"
            )
        if isinstance(declared, (int, np.integer)) and values.size < int(declared):
            warnings.append(
                f"{name}: truncated: channel {group}/{c.name} holds {values.size} of its"
                f" {int(declared)} samples (wf_samples); the rest is missing"
            )
        crc = props.get(_CRC)
        if isinstance(crc, (int, np.integer)) and values.size == declared:
            texts = _crc_texts(c.name, {k: _plain(v) for k, v in props.items()})
            if channel_crc(texts, np.asarray(values, "<f8")) != int(crc):
                raise InputError(
                    f"{name}: TDMS channel {group}/{c.name} fails its CRC-32 ({_CRC}): the"
                    " file is damaged"
                )
        unit = props.get("unit_string")
        channels.append(
            RawChannel(
                f"{group}/{c.name}", np.asarray(values, dtype=np.float64),
                str(unit) if unit else None, rate, t0_ns, aliases=(c.name,),
            )
        )  # fmt: skip
    metadata = {k[len(_META) :]: str(v) for k, v in f.properties.items() if k.startswith(_META)}
    return ChannelFile(
        name, "TDMS", channels, metadata=metadata, warnings=warnings,
        sha256=hashlib.sha256(data).hexdigest(),
    )  # fmt: skip


def read_tdms(path: str | os.PathLike, channel_map: ChannelMap | None = None) -> Log:
    """Read a TDMS file (rules: module docstring and
    :mod:`~forcetune.logs.formats.channels`).

    Raises
    ------
    InputError
    """
    return build_log(read_tdms_channels(path), channel_map)


def write_log_tdms(log: Log, path: str | os.PathLike, *, force: bool = False) -> Path:
    """Write the signals of ``log`` as TDMS (layout: module docstring), atomically.

    Per-sample time stamps, gaps other than NaN values, events and attachments are not
    written (HDF5 keeps attachments and events: :mod:`~forcetune.logs.formats.hdf5`).

    Raises
    ------
    InputError
        No signals, or ``path`` exists and ``force`` is false.
    """
    from nptdms import ChannelObject, GroupObject, RootObject, TdmsWriter

    if not log.signals:
        raise InputError(f"{log.name}: no signals to write")
    t0 = min(s.t0_ns for s in log.signals.values())
    objects = [
        RootObject({_META + str(k): str(v) for k, v in log.metadata.items()}),
        GroupObject(GROUP, {}),
    ]
    for s in log.signals.values():
        props = {
            "unit_string": s.unit,
            "wf_increment": 1.0 / s.sample_rate_hz,
            "wf_start_offset": (s.t0_ns - t0) * 1e-9,
            "wf_samples": s.n,
            _T0: np.int64(s.t0_ns),
        }
        values = np.asarray(s.values, "<f8")
        texts = _crc_texts(s.name, {k: _plain(v) for k, v in props.items()})
        props[_CRC] = np.int64(channel_crc(texts, values))
        objects.append(ChannelObject(GROUP, s.name, values, props))
    with atomic_write(path, force) as fh, TdmsWriter(fh) as w:
        w.write_segment(objects)
    return Path(path)
