"""Read forcetune's MCAP block layout into a :class:`~forcetune.logs.Log`, fast and checked.

How a file is read:

1. The file is memory-mapped and hashed (SHA-256).
2. The top-level records of the data section are walked (cheap: a few hundred records,
   chunk contents are not touched).  If the walk reaches ``DataEnd``, that is the map of
   the file.  If it stops early -- the file is truncated, or a record is damaged -- the
   summary section (when present and its CRC is good) locates the chunks, metadata and
   attachments after the damage; without a summary, every complete record before the
   damage is used and a warning says what time range survived.
3. Each chunk is decompressed and its CRC checked.  A chunk that fails is skipped, with
   a warning naming its time range; the samples it held become gaps (NaN) in the
   signals.  Records inside a chunk are located in one pass
   (:func:`forcetune.logs.records.scan_records`) and each ``SignalBlock`` payload is
   decoded to a zero-copy ``numpy`` view of its packed doubles.
4. Blocks are assembled per signal by :func:`forcetune.logs.assemble.assemble_blocks`
   (gaps are NaN and listed, overlaps dropped, a rate change or clock jump ends the
   signal -- see :class:`forcetune.logs.log.Gap`).

Channels that are not in forcetune's layout are listed in a warning and not read (other
loggers' per-sample layouts are read through a channel map).
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import mmap
import os
from collections.abc import Iterable
from concurrent.futures import Executor, ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from mcap.opcode import Opcode
from mcap.records import (
    Attachment,
    AttachmentIndex,
    Channel,
    ChunkIndex,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
)

from forcetune.errors import InputError
from forcetune.logs import layout, records
from forcetune.logs.assemble import assemble_blocks
from forcetune.logs.log import RUN_METADATA, Event, Log, Signal
from forcetune.logs.records import PREFIX, ChunkError, RecordError
from forcetune.logs.signal_block import SCHEMA_NAME, Blocks, decode_blocks

#: Threads for hashing and chunk decompression (the GIL is released in both).
_WORKERS = max(1, min(2, os.cpu_count() or 1))


@dataclass
class _Summary:
    """What the summary section says (indexes are CRC-protected there)."""

    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)
    chunk_indexes: list[ChunkIndex] = field(default_factory=list)
    attachment_indexes: list[AttachmentIndex] = field(default_factory=list)
    metadata_indexes: list[MetadataIndex] = field(default_factory=list)
    statistics: Statistics | None = None


@dataclass
class _Contents:
    """Where everything is in the file."""

    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)
    chunks: dict[int, records.Chunk] = field(default_factory=dict)  # by file offset
    chunk_times: dict[int, tuple[int, int]] = field(default_factory=dict)  # from the index
    metadata: list[Metadata] = field(default_factory=list)
    attachments: list[Attachment] = field(default_factory=list)
    loose: records.MessageTable | None = None  # messages outside chunks
    statistics: Statistics | None = None
    truncated_at: int | None = None  # byte where a summary-less file stops being readable
    warnings: list[str] = field(default_factory=list)


def _read_summary(buf, name: str, warnings: list[str]) -> _Summary | None:
    footer = records.read_footer(buf)
    if footer is None or footer.summary_start == 0:
        return None
    if footer.summary_crc_ok(buf) is False:
        warnings.append(f"{name}: the summary section fails its CRC check; it is not used")
        return None
    table = records.scan_records(buf, footer.summary_start, footer.offset)
    if table.stop_reason:
        warnings.append(f"{name}: the summary section does not parse; it is not used")
        return None
    s = _Summary()
    try:
        for op, a, n in zip(table.opcodes, table.starts, table.lengths, strict=True):
            if op == Opcode.SCHEMA:
                r = records.parse(Schema, buf, a, n)
                s.schemas[r.id] = r
            elif op == Opcode.CHANNEL:
                r = records.parse(Channel, buf, a, n)
                s.channels[r.id] = r
            elif op == Opcode.CHUNK_INDEX:
                s.chunk_indexes.append(records.parse(ChunkIndex, buf, a, n))
            elif op == Opcode.ATTACHMENT_INDEX:
                s.attachment_indexes.append(records.parse(AttachmentIndex, buf, a, n))
            elif op == Opcode.METADATA_INDEX:
                s.metadata_indexes.append(records.parse(MetadataIndex, buf, a, n))
            elif op == Opcode.STATISTICS:
                s.statistics = records.parse(Statistics, buf, a, n)
    except RecordError as exc:
        warnings.append(f"{name}: the summary section does not parse ({exc}); it is not used")
        return None
    return s


def _record_at(buf, offset: int, opcode: int) -> tuple[int, int] | None:
    """(content start, length) of the record of ``opcode`` at ``offset``, if it is one."""
    if offset < len(records.MAGIC) or offset + PREFIX > len(buf) or buf[offset] != opcode:
        return None
    n = int.from_bytes(buf[offset + 1 : offset + PREFIX], "little")
    if offset + PREFIX + n > len(buf):
        return None
    return offset + PREFIX, n


def _add_record(c: _Contents, buf, name: str, op: int, a: int, n: int) -> None:
    """File one top-level data-section record into ``c``."""
    if op == Opcode.CHUNK:
        c.chunks[a - PREFIX] = records.parse_chunk(buf, a, n)
    elif op == Opcode.SCHEMA:
        r = records.parse(Schema, buf, a, n)
        c.schemas.setdefault(r.id, r)
    elif op == Opcode.CHANNEL:
        r = records.parse(Channel, buf, a, n)
        c.channels.setdefault(r.id, r)
    elif op == Opcode.METADATA:
        c.metadata.append(records.parse(Metadata, buf, a, n))
    elif op == Opcode.ATTACHMENT:
        att = records.parse(Attachment, buf, a, n)
        if records.record_crc_ok(buf, a, n) is False:
            c.warnings.append(
                f"{name}: attachment {att.name!r} fails its CRC check; it is not loaded"
            )
        else:
            c.attachments.append(att)


def _scan_data(buf, name: str, stop: int) -> tuple[_Contents, int | None]:
    """Walk the data section; return what it holds and where it stops being readable."""
    c = _Contents()
    table = records.scan_records(buf, len(records.MAGIC), stop, until=Opcode.DATA_END)
    damaged_at = None
    if not (len(table) and table.opcodes[-1] == Opcode.DATA_END):
        damaged_at = table.end
    loose = []
    for i, (op, a, n) in enumerate(
        zip(table.opcodes.tolist(), table.starts.tolist(), table.lengths.tolist(), strict=True)
    ):
        try:
            _add_record(c, buf, name, op, a, n)
        except RecordError:
            damaged_at = a - PREFIX
            break
        if op == Opcode.MESSAGE:
            loose.append(i)
    if loose:
        sel = np.zeros(len(table), dtype=bool)
        sel[loose] = True
        c.loose = records.message_table(
            buf, records.RecordTable(table.opcodes[sel], table.starts[sel], table.lengths[sel], 0)
        )
    return c, damaged_at


def _locate(buf, name: str) -> _Contents:
    """Map the file: chunks, schemas, channels, metadata, attachments.

    With a summary that passes its CRC, its indexes are authoritative (as for any
    indexed reader) and the data section is only walked for what they do not cover;
    without one, the data section is walked up to the first record that does not parse.
    """
    size = len(buf)
    if size < len(records.MAGIC) or buf[: len(records.MAGIC)] != records.MAGIC:
        raise InputError(f"{name}: not an MCAP file (it does not start with the MCAP magic)")
    if _record_at(buf, len(records.MAGIC), Opcode.HEADER) is None:
        raise InputError(f"{name}: not a readable MCAP file (no Header record after the magic)")
    warnings: list[str] = []
    summary = _read_summary(buf, name, warnings)
    footer = records.read_footer(buf)
    if summary is not None:
        stop = footer.summary_start
    elif footer is not None:
        stop = footer.offset
    else:
        stop = size
    scanned, damaged_at = _scan_data(buf, name, stop)
    scanned.warnings[:0] = warnings
    if summary is None:
        scanned.truncated_at = damaged_at
        if footer is None and damaged_at is None:
            scanned.warnings.append(
                f"{name}: the file ends without its summary and footer (truncated after the"
                " data section?); the data section is complete and was read"
            )
        return scanned

    c = _Contents(warnings=scanned.warnings, loose=scanned.loose, statistics=summary.statistics)
    c.schemas = dict(summary.schemas)
    c.channels = dict(summary.channels)
    for sid, sch in scanned.schemas.items():
        c.schemas.setdefault(sid, sch)
    for cid, ch in scanned.channels.items():
        c.channels.setdefault(cid, ch)
    if summary.chunk_indexes:
        for ix in summary.chunk_indexes:
            off = ix.chunk_start_offset
            c.chunk_times[off] = (ix.message_start_time, ix.message_end_time)
            at = _record_at(buf, off, Opcode.CHUNK)
            try:
                if at is None or PREFIX + at[1] != ix.chunk_length:
                    raise RecordError("no chunk record where the index points")
                c.chunks[off] = records.parse_chunk(buf, *at)
            except RecordError:
                c.warnings.append(
                    f"{name}: the chunk at byte {off} is damaged (it is not what the index"
                    " describes); its samples are missing"
                )
    else:
        c.chunks = scanned.chunks
    for indexes, op, target, found in (
        (summary.metadata_indexes, Opcode.METADATA, c.metadata, scanned.metadata),
        (summary.attachment_indexes, Opcode.ATTACHMENT, c.attachments, scanned.attachments),
    ):
        if not indexes:
            target.extend(found)
            continue
        for ix in indexes:
            at = _record_at(buf, ix.offset, op)
            if at is None:
                c.warnings.append(f"{name}: {ix.name!r} is not where the index says; not loaded")
                continue
            part = _Contents(warnings=c.warnings)
            try:
                _add_record(part, buf, name, op, *at)
            except RecordError as exc:
                c.warnings.append(f"{name}: {exc}; {ix.name!r} is not loaded")
            target.extend(part.metadata if op == Opcode.METADATA else part.attachments)
    if damaged_at is not None:
        c.warnings.append(
            f"{name}: the data section does not parse from byte {damaged_at} of {size};"
            " its records were located through the summary index"
        )
    return c


class _BlockChannel:
    """Collects the ``SignalBlock`` messages of one channel, decoded in bulk per chunk."""

    def __init__(self, channel: Channel) -> None:
        self.topic = channel.topic
        self.name = layout.signal_for(channel.topic)
        self.starts: list[np.ndarray] = []
        self.rates: list[np.ndarray] = []
        self.units: list[str] = []
        self.values: list[np.ndarray] = []
        self.bad = 0

    def take(self, decoded: Blocks, rows: np.ndarray) -> None:
        """Keep the messages ``rows`` of a bulk decode."""
        self.starts.append(decoded.start_time_ns[rows])
        self.rates.append(decoded.sample_rate_hz[rows])
        idx = rows.tolist()
        self.units.extend([decoded.units[i] for i in idx])
        self.values.extend([decoded.values[i] for i in idx])


class _EventChannel:
    """Collects the JSON event messages."""

    def __init__(self) -> None:
        self.events: list[Event] = []
        self.bad = 0

    def add(self, buf, starts: np.ndarray, stops: np.ndarray) -> None:
        for a, b in zip(starts.tolist(), stops.tolist(), strict=True):
            try:
                self.events.append(Event.from_dict(json.loads(bytes(buf[a:b]))))
            except (ValueError, KeyError, TypeError):
                self.bad += 1


def _is_block_channel(ch: Channel, schemas: dict[int, Schema]) -> bool:
    s = schemas.get(ch.schema_id)
    return ch.message_encoding == layout.SIGNAL_ENCODING and s is not None and s.name == SCHEMA_NAME


def _is_event_channel(ch: Channel, schemas: dict[int, Schema]) -> bool:
    s = schemas.get(ch.schema_id)
    return ch.message_encoding == layout.EVENT_ENCODING and (
        ch.topic == layout.EVENTS_TOPIC or (s is not None and s.name == layout.EVENT_SCHEMA_NAME)
    )


def _dispatch(
    table: records.MessageTable,
    buf,
    blocks: dict[int, _BlockChannel],
    sinks: dict[int, object],
    unknown: set[int],
) -> None:
    """Hand the messages of ``table`` to their collectors, in bulk.

    The ``SignalBlock`` messages of all wanted channels are decoded together (one
    :func:`~forcetune.logs.signal_block.decode_blocks` call per chunk), then split by
    channel.
    """
    if not len(table):
        return
    ids = table.channel_id
    present = np.unique(ids).tolist()
    unknown.update(cid for cid in present if cid not in sinks)
    wanted = [cid for cid in present if cid in blocks and sinks[cid] is not False]
    if wanted:
        sel = np.flatnonzero(np.isin(ids, wanted))
        decoded = decode_blocks(buf, table.data_start[sel], table.data_stop[sel])
        owner = ids[sel]
        if decoded.bad:  # keep the channel ids aligned with the messages that decoded
            for cid in owner[decoded.failed].tolist():
                blocks[cid].bad += 1
            owner = np.delete(owner, decoded.failed)
        for cid in wanted:
            blocks[cid].take(decoded, np.flatnonzero(owner == cid))
    for cid in present:
        sink = sinks.get(cid)
        if isinstance(sink, _EventChannel):
            rows = ids == cid
            sink.add(buf, table.data_start[rows], table.data_stop[rows])


def _read(buf, name: str, wanted: set[str] | None, check_crc: bool, pool: Executor) -> Log:
    c = _locate(buf, name)
    warnings = c.warnings
    chunk_times = {
        off: c.chunk_times.get(off, (ch.message_start_time, ch.message_end_time))
        for off, ch in c.chunks.items()
    }
    times = [t for t, _ in chunk_times.values()]
    if c.loose is not None and len(c.loose):
        times.append(int(c.loose.log_time.min()))
    origin = min(times) if times else 0

    def t(ns: int) -> str:
        return f"t={(ns - origin) * 1e-9:.3f} s"

    # Decompress and scan every chunk once; channels defined inside chunks are learnt
    # on the way, so decoding waits until all are known.
    no_crc = False
    tables: list[tuple[records.MessageTable, object]] = []
    good: list[int] = []
    # Decompression and CRCs run on the pool's threads (zstd and zlib release the GIL)
    # while this thread scans and decodes the chunks already done, in file order.
    offsets = sorted(c.chunks)
    pending = [pool.submit(records.decompress_chunk, buf, c.chunks[o], check_crc) for o in offsets]
    for off, job in zip(offsets, pending, strict=True):
        ch = c.chunks[off]
        t0, t1 = chunk_times[off]
        no_crc |= ch.uncompressed_crc == 0
        try:
            data = job.result()
        except ChunkError as exc:
            warnings.append(
                f"{name}: chunk at byte {off} (messages {t(t0)} to {t(t1)}) {exc}; skipped,"
                " its samples are missing"
            )
            continue
        inner = records.scan_records(data)
        if inner.stop_reason:
            warnings.append(
                f"{name}: chunk at byte {off} ({t(t0)} to {t(t1)}) holds a record that does"
                f" not parse ({inner.stop_reason}); the records after it are skipped"
            )
        for k in np.flatnonzero(np.isin(inner.opcodes, (Opcode.SCHEMA, Opcode.CHANNEL))).tolist():
            try:
                _add_record(
                    c,
                    data,
                    name,
                    int(inner.opcodes[k]),
                    int(inner.starts[k]),
                    int(inner.lengths[k]),
                )
            except RecordError as exc:
                warnings.append(f"{name}: {exc} (in chunk at byte {off}); skipped")
        try:
            tables.append((records.message_table(data, inner), data))
            good.append(off)
        except RecordError as exc:
            warnings.append(f"{name}: chunk at byte {off}: {exc}; skipped")
    if no_crc and check_crc:
        warnings.append(f"{name}: some chunks carry no CRC; damage inside them cannot be detected")
    if c.loose is not None:
        tables.append((c.loose, buf))
    if c.truncated_at is not None:
        ends = [chunk_times[o][1] for o in good]
        kept = f"data from {t(origin)} to {t(max(ends))} survived" if ends else "no data survived"
        warnings.append(
            f"{name}: the file ends or is damaged at byte {c.truncated_at} of {len(buf)} and has"
            f" no usable summary (truncated?); every complete record before it was read:"
            f" {kept}"
        )

    # Who collects what.
    sinks: dict[int, object] = {}
    blocks: dict[int, _BlockChannel] = {}
    events = _EventChannel()
    foreign: list[str] = []
    for cid, ch in sorted(c.channels.items()):
        if _is_block_channel(ch, c.schemas):
            bc = _BlockChannel(ch)
            blocks[cid] = bc
            sinks[cid] = bc if wanted is None or bc.name in wanted else False
        elif _is_event_channel(ch, c.schemas):
            sinks[cid] = events
        else:
            sinks[cid] = False
            s = c.schemas.get(ch.schema_id)
            foreign.append(
                f"{ch.topic} ({ch.message_encoding or 'no encoding'},"
                f" schema {s.name if s else 'none'})"
            )
    available = sorted(bc.name for bc in blocks.values())
    if wanted is not None:
        missing = sorted(wanted - set(available))
        if missing:
            raise InputError(
                f"{name}: no channel for signal(s) {', '.join(missing)}"
                f" (the file has: {', '.join(layout.topic_for(a) for a in available) or 'none'})"
            )
    if not blocks:
        topics = ", ".join(ch.topic for ch in c.channels.values()) or "none"
        raise InputError(
            f"{name}: no forcetune signal channels (/rig/<signal> with {SCHEMA_NAME});"
            f" the file has topics: {topics}"
        )
    if foreign:
        warnings.append(f"{name}: not in forcetune's block layout, not read: {'; '.join(foreign)}")

    unknown: set[int] = set()
    for table, data in tables:
        _dispatch(table, data, blocks, sinks, unknown)
    if unknown:
        warnings.append(
            f"{name}: messages on undefined channel id(s) {sorted(unknown)} are ignored"
        )

    signals: dict[str, Signal] = {}
    for cid, bc in blocks.items():
        if sinks[cid] is False:
            continue
        if bc.bad:
            warnings.append(f"{name}: {bc.topic}: {bc.bad} messages are not SignalBlocks; skipped")
        try:
            sig, gap_warnings = assemble_blocks(
                bc.name,
                np.concatenate(bc.starts) if bc.starts else np.empty(0, np.int64),
                np.concatenate(bc.rates) if bc.rates else np.empty(0),
                bc.units,
                bc.values,
                topic=bc.topic,
                origin_ns=origin,
            )
        except ValueError:
            if wanted is not None:
                raise InputError(f"{name}: {bc.topic} holds no samples") from None
            warnings.append(f"{name}: {bc.topic} holds no samples")
            continue
        if bc.name in signals:
            warnings.append(f"{name}: two channels for signal {bc.name}; the second is ignored")
            continue
        signals[bc.name] = sig
        warnings.extend(f"{name}: {w}" for w in gap_warnings)
    if not signals:
        raise InputError(f"{name}: no samples survived in any signal channel")
    if events.bad:
        warnings.append(f"{name}: {events.bad} event messages do not parse; skipped")

    metadata: dict[str, str] = {}
    for m in c.metadata:
        if m.name == RUN_METADATA:
            for k, v in m.metadata.items():
                metadata.setdefault(k, v)
        else:
            for k, v in m.metadata.items():
                metadata.setdefault(f"{m.name}.{k}", v)
    attachments: dict[str, bytes] = {}
    media: dict[str, str] = {}
    for a in c.attachments:
        if a.name in attachments:
            warnings.append(f"{name}: attachment {a.name!r} appears twice; the first is kept")
            continue
        attachments[a.name] = bytes(a.data)
        media[a.name] = a.media_type
    return Log(
        signals=signals,
        metadata=metadata,
        attachments=attachments,
        events=sorted(events.events, key=lambda e: e.time_ns),
        warnings=warnings,
        attachment_media_types=media,
    )


def read_log(
    path: str | os.PathLike,
    *,
    signals: Iterable[str] | None = None,
    check_crc: bool = True,
) -> Log:
    """Read a log written in forcetune's MCAP block layout.

    Parameters
    ----------
    path : path-like
        The ``.mcap`` file.
    signals : iterable of str, optional
        Read only these signals (canonical names); default all.
    check_crc : bool
        Check chunk CRCs (default; a chunk that fails is skipped with a warning).

    Returns
    -------
    Log
        Signals on their uniform time base (``t0_ns``, ``sample_rate_hz``), with units,
        topics and any :class:`~forcetune.logs.log.Gap`; the ``forcetune.run``
        metadata (other metadata records as ``"<record>.<key>"``); attachments and
        their media types; events; ``warnings``; ``source`` and ``sha256``.

    Raises
    ------
    InputError
        The file is missing, empty, not MCAP, holds no forcetune signal channel, or
        lacks a requested signal.
    """
    path = Path(path)
    name = str(path)
    if not path.exists():
        raise InputError(f"{name}: no such file")
    if path.is_dir():
        raise InputError(f"{name}: is a directory, not a log file")
    if path.stat().st_size == 0:
        raise InputError(f"{name}: empty file, not an MCAP log")
    wanted = None if signals is None else set(signals)
    with open(path, "rb") as fh:
        buf = mmap.mmap(fh.fileno(), 0, access=mmap.ACCESS_READ)
    try:
        with ThreadPoolExecutor(max_workers=_WORKERS) as pool:
            digest = pool.submit(lambda: hashlib.sha256(buf).hexdigest())
            log = _read(buf, name, wanted, check_crc, pool)
            sha256 = digest.result()
    finally:
        # Views into the map die with this call; if an exception still holds one, the
        # map is released when that goes away.
        with contextlib.suppress(BufferError):
            buf.close()
    log.source = name
    log.sha256 = sha256
    return log
