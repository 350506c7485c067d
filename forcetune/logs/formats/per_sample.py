"""Read per-sample MCAP logs (other loggers: one message per sample) through a channel map.

The container work (mapping the file, CRC checks, skipping damaged chunks with their
time range, streaming a truncated file) is :func:`forcetune.logs.mcap.container.open_mcap`,
shared with forcetune's own layout.  For each topic the map names, a decoder for its
message encoding is built from the channel's schema (``json``:
:mod:`~forcetune.logs.payload.json_fields`, ``protobuf``: :mod:`~forcetune.logs.payload.protobuf_fields`,
``cdr``: :mod:`~forcetune.logs.payload.cdr_fields`); each chunk's messages of that topic are
decoded in bulk; the time stamps and values are then put on a uniform time base
(:func:`forcetune.logs.stamps.fit_time_base`, once for all the signals of a topic with
the same stamps, then :func:`~forcetune.logs.stamps.place`), which reports every
irregularity.
"""

from __future__ import annotations

import collections
import os
from concurrent.futures import Executor, Future, ThreadPoolExecutor

import numpy as np

from forcetune.errors import InputError
from forcetune.logs import run_metadata
from forcetune.logs.channel_map import RECORD_TIMES, ChannelMap, FieldPath, TimeSource
from forcetune.logs.log import Log, Signal
from forcetune.logs.mcap.container import Container, open_mcap
from forcetune.logs.payload.fields import Decoded, NoSuchField, NotNumeric, Want
from forcetune.logs.stamps import RATE_MISMATCH, TimeBase, fit_time_base, place

#: Message encodings with a decoder.
ENCODINGS = ("json", "protobuf", "cdr")
#: Threads decoding chunks (the decoders are numpy-bound and release the GIL).
DECODE_WORKERS = max(1, min(2, os.cpu_count() or 1))


def time_want(ts: TimeSource) -> Want | None:
    """The field to decode for a time source (None for log_time / publish_time)."""
    if ts.is_record_time:
        return None
    unit = ts.resolved_unit()
    try:
        path = FieldPath.parse(ts.source)
    except ValueError as exc:  # a CSV map's time column given for an MCAP file
        raise InputError(f"time source {ts.source!r}: {exc}") from None
    return Want(path, "stamp" if unit == "stamp" else ("int" if unit == "ns" else "float"))


def make_decoder(mcap: Container, channel, wants: list[Want]):
    """A bulk decoder for ``channel``'s encoding and schema.

    Raises
    ------
    InputError
        No decoder for the encoding, a schema that does not parse, a wanted field that
        is missing or not numeric (naming file, topic, field).
    """
    enc = channel.message_encoding
    schema = mcap.schemas.get(channel.schema_id)
    where = f"{mcap.name}: {channel.topic}"
    try:
        if enc == "json":
            from forcetune.logs.payload.json_fields import JsonFields

            return JsonFields(wants)
        if enc == "protobuf":
            from forcetune.logs.payload.protobuf_fields import ProtobufFields, SchemaError

            if schema is None or schema.encoding != "protobuf":
                raise InputError(
                    f"{where}: protobuf messages without a protobuf schema; cannot decode"
                )
            try:
                return ProtobufFields(schema.name, schema.data, wants)
            except SchemaError as exc:
                raise InputError(f"{where}: {exc}") from None
        if enc == "cdr":
            from forcetune.logs.payload.cdr_fields import CdrFields, SchemaError

            if schema is None or schema.encoding != "ros2msg":
                got = schema.encoding if schema else "none"
                raise InputError(
                    f"{where}: cdr messages with schema encoding {got!r}; only ros2msg"
                    " definitions can be decoded"
                )
            try:
                return CdrFields(schema.name, bytes(schema.data).decode("utf-8"), wants)
            except (SchemaError, UnicodeDecodeError) as exc:
                raise InputError(f"{where}: {exc}") from None
    except NoSuchField as exc:
        raise InputError(f"{where}: {exc}") from None
    except NotNumeric as exc:
        raise InputError(f"{where}: {exc}") from None
    raise InputError(
        f"{where}: message encoding {enc or 'none'!r} has no decoder (forcetune reads"
        f" {', '.join(ENCODINGS)})"
    )


class _Topic:
    """Collects the decoded fields of one topic, chunk by chunk.

    Each column is assembled once, and the per-chunk arrays behind it are released when
    the last signal that needs it has it (the peak memory stays near the size of the
    result).
    """

    def __init__(self, mcap: Container, topic: str, specs: list) -> None:
        self.topic = topic
        self.specs = specs
        self.uses: dict[Want, int] = {}
        for s in specs:
            for w in (Want(s.field), time_want(s.time)):
                if w is not None:
                    self.uses[w] = self.uses.get(w, 0) + 1
        self.wants = list(self.uses)
        self.record_times = sorted({s.time.source for s in specs if s.time.is_record_time})
        self.mcap = mcap
        self.decoder = None
        self.parts: list[Decoded] = []
        self.times: dict[str, list[np.ndarray]] = {k: [] for k in self.record_times}
        self.channels: set[int] = set()
        self._columns: dict[Want, tuple[np.ndarray, np.ndarray]] = {}
        self.time_bases: dict[tuple, list[tuple[np.ndarray, TimeBase]]] = {}

    def submit(self, pool: Executor, channel, table, rows, buf) -> Future:
        """Decode the messages ``rows`` of a chunk on ``pool`` (then :meth:`collect`)."""
        if self.decoder is None:
            self.decoder = make_decoder(self.mcap, channel, self.wants)
        for k in self.record_times:
            self.times[k].append(getattr(table, k)[rows].astype(np.int64))
        return pool.submit(self.decoder.decode, buf, table.data_start[rows], table.data_stop[rows])

    def collect(self, job: Future) -> None:
        """Keep the result of a :meth:`submit` (in the order submitted)."""
        try:
            self.parts.append(job.result())
        except NotNumeric as exc:
            raise InputError(f"{self.mcap.name}: {self.topic}: {exc}") from None

    def column(self, want: Want) -> tuple[np.ndarray, np.ndarray]:
        """Values and presence of ``want`` in every message (one use of it)."""
        if want not in self._columns:
            vals = np.concatenate([d.values.pop(want) for d in self.parts])
            pres = np.concatenate([d.present.pop(want) & ~d.failed for d in self.parts])
            self._columns[want] = (vals, pres)
        self.uses[want] -= 1
        if self.uses[want] == 0:
            return self._columns.pop(want)
        return self._columns[want]

    def record_time(self, name: str) -> np.ndarray:
        return np.concatenate(self.times[name])

    def failed(self) -> int:
        return int(sum(int(d.failed.sum()) for d in self.parts))

    def time_base(self, key: tuple, keep: np.ndarray, stamps: np.ndarray, **fit) -> TimeBase:
        """The time base of the stamps ``stamps[keep]``, fitted once for all the signals
        that have the same stamps and the same samples."""
        known = self.time_bases.setdefault(key, [])
        for k, tb in known:
            if k is keep or np.array_equal(k, keep):
                return tb
        tb = fit_time_base(stamps if keep.all() else stamps[keep], **fit)
        known.append((keep, tb))
        return tb


def _read(mcap: Container, cmap: ChannelMap) -> Log:
    name, warnings = mcap.name, mcap.warnings
    cmap.for_mcap(name)
    by_topic: dict[str, list] = {}
    for s in cmap.signals.values():
        by_topic.setdefault(s.topic, []).append(s)
    topics = {t: _Topic(mcap, t, specs) for t, specs in by_topic.items()}
    ids: dict[int, _Topic | None] = {}

    def topic_of(cid: int):
        if cid not in ids:
            ch = mcap.channels.get(cid)
            ids[cid] = topics.get(ch.topic) if ch is not None else None
            if ids[cid] is not None:
                ids[cid].channels.add(cid)
        return ids[cid]

    # Chunks are decoded on worker threads (numpy releases the GIL), a few at a time,
    # and their results kept in file order.
    with ThreadPoolExecutor(max_workers=DECODE_WORKERS) as pool:
        pending: collections.deque[tuple[_Topic, Future]] = collections.deque()
        for table, buf in mcap.tables():
            if not len(table):
                continue
            cid_all = table.channel_id
            for cid in np.unique(cid_all).tolist():
                tp = topic_of(cid)
                if tp is None:
                    continue
                rows = np.flatnonzero(cid_all == cid)
                pending.append((tp, tp.submit(pool, mcap.channels[cid], table, rows, buf)))
            while len(pending) > 2 * DECODE_WORKERS:
                tp, job = pending.popleft()
                tp.collect(job)
        while pending:
            tp, job = pending.popleft()
            tp.collect(job)

    present_topics = sorted({ch.topic for ch in mcap.channels.values()})
    for t, tp in topics.items():
        if not tp.parts:
            if t not in present_topics:
                raise InputError(
                    f"{name}: no topic {t!r} (named by {cmap.source}); the file has:"
                    f" {', '.join(present_topics) or 'no topics'}"
                )
            if mcap.truncated_at is None and not mcap.chunks_lost:
                raise InputError(f"{name}: topic {t!r} holds no messages")
    truncation_note = len(warnings)
    signals: dict[str, Signal] = {}
    for t, tp in topics.items():
        if not tp.parts:
            continue
        bad = tp.failed()
        if bad:
            warnings.append(
                f"{name}: {t}: {bad} message(s) do not decode; their samples are missing"
            )
        found = getattr(tp.decoder, "found", None)
        for s in tp.specs:
            w = Want(s.field)
            vals, pres = tp.column(w)
            if not pres.any():
                if found is not None and w not in found:
                    raise InputError(f"{name}: {t}: {tp.decoder.missing(w)}")
                raise InputError(f"{name}: {t}: field {s.field.text!r} is in no message")
            tw = time_want(s.time)
            if tw is None:
                stamps, tpres = tp.record_time(s.time.source), None
            else:
                stamps, tpres = tp.column(tw)
                if not tpres.any():
                    if found is not None and tw not in found:
                        raise InputError(f"{name}: {t}: time source: {tp.decoder.missing(tw)}")
                    raise InputError(f"{name}: {t}: time field {s.time.source!r} is in no message")
                if tw.kind == "float":
                    stamps = np.rint(stamps * s.time.ns_per_unit()).astype(np.int64)
            keep = pres if tpres is None else pres & tpres
            lost = int(vals.size - np.count_nonzero(keep))
            if lost:
                warnings.append(
                    f"{name}: {s.signal} ({s.where()}): {lost} message(s) lack the field or"
                    " its time stamp; those samples are missing"
                )
                vals = vals[keep]
            else:
                vals = vals.copy() if tp.uses.get(w) else vals  # still needed as it is
            vals *= s.scale
            vals += s.offset
            label = f"{s.signal} ({s.where()})"
            try:
                tb = tp.time_base(
                    (s.time.describe(), tw, s.time.rate_hz),
                    keep,
                    stamps,
                    label=label,
                    source=s.time.describe(),
                    rate_hz=s.time.rate_hz,
                )
                sig, sw = place(
                    tb,
                    s.signal,
                    vals,
                    s.unit,
                    where=s.where(),
                    topic=t,
                    origin_ns=mcap.origin_ns,
                    copy=False,  # vals is this signal's own array
                )
            except ValueError as exc:
                raise InputError(f"{name}: {exc}") from None
            del vals, stamps
            signals[s.signal] = sig
            warnings.extend(f"{name}: {x}" for x in sw)
    if mcap.truncated_at is not None:
        warnings.insert(truncation_note, mcap.truncation_warning(signals.values()))
    if not signals:
        raise InputError(f"{name}: no samples survived in any mapped topic ({'; '.join(warnings)})")
    attachments = {}
    media = {}
    for a in mcap.attachments:
        attachments.setdefault(a.name, bytes(a.data))
        media.setdefault(a.name, a.media_type)
    metadata, mw = run_metadata.cross_check(
        run_metadata.flatten(mcap.checked_metadata()),
        signals,
        None,  # which signals the file holds beyond the mapped ones is not known
        attachments,
        source=name,
        rate_tolerance=RATE_MISMATCH,
    )
    warnings.extend(mw)
    return Log(
        signals=signals,
        metadata=metadata,
        attachments=attachments,
        warnings=warnings,
        source=name,
        sha256=mcap.sha256,
        attachment_media_types=media,
    )


def read_per_sample(
    path: str | os.PathLike, channel_map: ChannelMap, *, check_crc: bool = True
) -> Log:
    """Read a per-sample MCAP log through a channel map.

    Parameters
    ----------
    path : path-like
    channel_map : ChannelMap
    check_crc : bool
        Check chunk CRCs (default; a chunk that fails is skipped with a warning naming
        its time range).

    Returns
    -------
    Log
        One signal per map entry, on the uniform grid fitted to its stamps, with
        :attr:`~forcetune.logs.Signal.timing` and gaps; warnings for everything
        irregular.

    Raises
    ------
    InputError
        Missing topic or field (listing what the file holds), non-numeric field,
        encoding without a decoder, not an MCAP file, ...
    """
    with open_mcap(path, check_crc=check_crc) as mcap:
        return _read(mcap, channel_map)


__all__ = ["ENCODINGS", "RECORD_TIMES", "read_per_sample"]
