"""Read forcetune's MCAP block layout into a :class:`~forcetune.logs.Log`, fast and checked.

The container work -- mapping the file, using or rebuilding its index, decompressing
and CRC-checking chunks, skipping damaged ones with a warning -- is
:func:`forcetune.logs.mcap.container.open_mcap`.  On top of it, this module:

1. decides per channel what it is: a ``/rig/<signal>`` channel of
   ``forcetune.SignalBlock`` protobuf messages, the ``/rig/events`` JSON channel, or a
   channel in another layout (listed in a warning, not read: other loggers' per-sample
   layouts are read through a channel map);
2. decodes the blocks of each chunk in bulk
   (:func:`forcetune.logs.mcap.signal_block.decode_blocks`: zero-copy ``numpy`` views of the
   packed doubles, no per-value Python);
3. assembles each signal with :func:`forcetune.logs.assemble.assemble_blocks`: gaps
   (lost chunks, missing blocks) are NaN and listed in :attr:`Signal.gaps`, repeated
   blocks dropped, a rate change or clock jump ends the signal (see
   :class:`forcetune.logs.log.Gap`); nothing is interpolated.
"""

from __future__ import annotations

import dataclasses
import json
import os
from collections.abc import Iterable

import numpy as np
from mcap.records import Channel, Schema

from forcetune.errors import InputError
from forcetune.logs import run_metadata
from forcetune.logs.assemble import assemble_blocks
from forcetune.logs.log import Event, Log, Signal
from forcetune.logs.mcap import layout, records
from forcetune.logs.mcap.container import Container, open_mcap
from forcetune.logs.mcap.plot_topics import is_plot_channel
from forcetune.logs.mcap.signal_block import SCHEMA_NAME, Blocks, decode_blocks
from forcetune.logs.stamps import nonfinite_gaps
from forcetune.logs.suggest import suggest_hint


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


class _Sinks:
    """Which collector takes each channel's messages; decided when a channel first appears
    (a channel may be defined inside a chunk)."""

    def __init__(self, mcap: Container, wanted: set[str] | None) -> None:
        self.mcap = mcap
        self.wanted = wanted
        self.blocks: dict[int, _BlockChannel] = {}
        self.events = _EventChannel()
        self.kind: dict[int, str] = {}  # "block", "event", "skip", "foreign", "unknown"
        self.foreign: list[str] = []
        self.unknown: set[int] = set()

    def classify(self, cid: int) -> str:
        kind = self.kind.get(cid)
        if kind is not None:
            return kind
        ch = self.mcap.channels.get(cid)
        schemas = self.mcap.schemas
        if ch is None:
            kind = "unknown"
        elif _is_block_channel(ch, schemas):
            bc = self.blocks[cid] = _BlockChannel(ch)
            kind = "block" if self.wanted is None or bc.name in self.wanted else "skip"
        elif _is_event_channel(ch, schemas):
            kind = "event"
        elif is_plot_channel(ch, schemas):
            kind = "skip"  # the blocks' samples again, for plotting tools
        else:
            s = schemas.get(ch.schema_id)
            self.foreign.append(
                f"{ch.topic} ({ch.message_encoding or 'no encoding'},"
                f" schema {s.name if s else 'none'})"
            )
            kind = "foreign"
        if kind != "unknown":  # an undefined channel may be defined later
            self.kind[cid] = kind
        return kind

    def dispatch(self, table: records.MessageTable, buf) -> None:
        """Hand the messages of one chunk to their collectors, in bulk.

        The ``SignalBlock`` messages of all wanted channels are decoded together (one
        :func:`~forcetune.logs.mcap.signal_block.decode_blocks` call per chunk), then split
        by channel.
        """
        if not len(table):
            return
        ids = table.channel_id
        present = np.unique(ids).tolist()
        kinds = {cid: self.classify(cid) for cid in present}
        self.unknown.update(cid for cid, k in kinds.items() if k == "unknown")
        wanted = [cid for cid, k in kinds.items() if k == "block"]
        if wanted:
            sel = np.flatnonzero(np.isin(ids, wanted))
            decoded = decode_blocks(buf, table.data_start[sel], table.data_stop[sel])
            owner = ids[sel]
            if decoded.bad:  # keep the channel ids aligned with the messages that decoded
                for cid in owner[decoded.failed].tolist():
                    self.blocks[cid].bad += 1
                owner = np.delete(owner, decoded.failed)
            for cid in wanted:
                self.blocks[cid].take(decoded, np.flatnonzero(owner == cid))
        for cid, k in kinds.items():
            if k == "event":
                rows = ids == cid
                self.events.add(buf, table.data_start[rows], table.data_stop[rows])


def _signals(mcap: Container, sinks: _Sinks) -> dict[str, Signal]:
    """Assemble the collected blocks into signals (gap warnings into ``mcap.warnings``)."""
    name, warnings = mcap.name, mcap.warnings
    signals: dict[str, Signal] = {}
    for cid, bc in sinks.blocks.items():
        if sinks.kind[cid] != "block":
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
                origin_ns=mcap.origin_ns,
            )
        except ValueError:
            if sinks.wanted is not None:
                raise InputError(f"{name}: {bc.topic} holds no samples") from None
            warnings.append(f"{name}: {bc.topic} holds no samples")
            continue
        if bc.name in signals:
            warnings.append(f"{name}: two channels for signal {bc.name}; the second is ignored")
            continue
        finite = sig.values.copy()
        for g in sig.gaps:
            if g.kind == "gap":
                finite[g.index : g.index + g.samples] = 0.0
        bad = nonfinite_gaps(
            finite, sig.t0_ns, sig.sample_rate_hz, f"{bc.name} ({bc.topic})", mcap.origin_ns
        )
        if bad:
            sig = dataclasses.replace(
                sig, gaps=tuple(sorted((*sig.gaps, *bad), key=lambda g: g.index))
            )
            gap_warnings = [*gap_warnings, *(g.message for g in bad[:10])]
        signals[bc.name] = sig
        warnings.extend(f"{name}: {w}" for w in gap_warnings)
    return signals


def _read(mcap: Container, wanted: set[str] | None) -> Log:
    name, warnings = mcap.name, mcap.warnings
    sinks = _Sinks(mcap, wanted)
    for cid in sorted(mcap.channels):  # report foreign channels even if empty
        sinks.classify(cid)
    for table, buf in mcap.tables():
        sinks.dispatch(table, buf)
    truncation_note = len(warnings)  # said once the surviving time range is known

    available = sorted(bc.name for bc in sinks.blocks.values())
    if wanted is not None:
        missing = sorted(wanted - set(available))
        if missing:
            raise InputError(
                f"{name}: no channel for signal(s) {', '.join(missing)}"
                f" (the file has: {', '.join(layout.topic_for(a) for a in available) or 'none'})"
            )
    if not sinks.blocks and mcap.truncated_at is not None:
        raise InputError(
            f"{name}: the file ends or is damaged at byte {mcap.truncated_at} of {mcap.size},"
            " before any complete chunk of signal data (truncated?)"
        )
    if not sinks.blocks:
        topics = ", ".join(ch.topic for ch in mcap.channels.values()) or "none"
        raise InputError(
            f"{name}: no forcetune signal channels (/rig/<signal> with {SCHEMA_NAME});"
            f" the file has topics: {topics}; {suggest_hint(name)}"
        )
    if sinks.foreign:
        warnings.append(
            f"{name}: not in forcetune's block layout, not read: {'; '.join(sinks.foreign)}"
        )
    if sinks.unknown:
        warnings.append(
            f"{name}: messages on undefined channel id(s) {sorted(sinks.unknown)} are ignored"
        )

    signals = _signals(mcap, sinks)
    if mcap.truncated_at is not None:
        warnings.insert(truncation_note, mcap.truncation_warning(signals.values()))
    if not signals:
        raise InputError(
            f"{name}: no samples survived in any signal channel ({'; '.join(warnings)})"
        )
    if sinks.events.bad:
        warnings.append(f"{name}: {sinks.events.bad} event messages do not parse; skipped")

    attachments: dict[str, bytes] = {}
    media: dict[str, str] = {}
    for a in mcap.attachments:
        if a.name in attachments:
            warnings.append(f"{name}: attachment {a.name!r} appears twice; the first is kept")
            continue
        attachments[a.name] = bytes(a.data)
        media[a.name] = a.media_type
    metadata, mw = run_metadata.cross_check(
        run_metadata.flatten(mcap.checked_metadata()),
        signals,
        available,
        attachments,
        source=name,
    )
    warnings.extend(mw)
    return Log(
        signals=signals,
        metadata=metadata,
        attachments=attachments,
        events=sorted(sinks.events.events, key=lambda e: e.time_ns),
        warnings=warnings,
        source=name,
        sha256=mcap.sha256,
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
    wanted = None if signals is None else set(signals)
    with open_mcap(path, check_crc=check_crc) as mcap:
        return _read(mcap, wanted)
