"""Rebuild the MCAP conformance suite's inputs from their JSON descriptions.

The suite (``github:foxglove/mcap``, ``tests/conformance/data/<Name>/<variant>.json``)
stores its ``.mcap`` inputs in Git LFS; the JSON next to each holds the records and the
variant's features (``ch`` chunks, ``mx`` message indexes, ``st`` statistics, ``rsh`` /
``rch`` repeated schemas / channels, ``ax`` / ``mdx`` attachment / metadata indexes,
``chx`` chunk indexes, ``sum`` summary offsets, ``pad`` extra bytes after records).
:func:`build` is a port of the suite's ``scripts/generate-inputs.ts`` (``@mcap/core``'s
record builder) to the ``mcap`` Python package's records; :func:`check_crcs` compares the
rebuilt file's DataEnd and Footer CRCs with the JSON's, which only a byte-identical file
matches.
"""

from __future__ import annotations

import json
import struct
import zlib

from mcap import records as R
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode

MAGIC = b"\x89MCAP0\r\n"
PAD = b"\x01\xff\xff"


def _value(name: str, v):
    if isinstance(v, list):
        return bytes(int(x) for x in v)
    if isinstance(v, dict):
        if name in ("channel_message_counts", "message_index_offsets"):
            return {int(k): int(x) for k, x in v.items()}
        return dict(v)
    if isinstance(v, str) and name not in (
        "name",
        "topic",
        "encoding",
        "message_encoding",
        "media_type",
        "profile",
        "library",
        "compression",
    ):
        return int(v)
    return v


def input_records(doc: dict) -> list:
    """The Schema, Channel, Message, Attachment and Metadata records of a JSON description."""
    out = []
    for rec in doc["records"]:
        if rec["type"] == "DataEnd":
            break  # the summary's repeated schemas and channels are not inputs
        if rec["type"] in ("Schema", "Channel", "Message", "Attachment", "Metadata"):
            fields = {k: _value(k, v) for k, v in rec["fields"]}
            out.append(getattr(R, rec["type"])(**fields))
    return out


def _raw(record, pad: bool) -> bytes:
    b = RecordBuilder()
    record.write(b)
    data = b.end()
    if pad and not isinstance(record, R.Message | R.Chunk | R.DataEnd | R.Footer):
        body = data[9:] + PAD
        data = data[:1] + struct.pack("<Q", len(body)) + body
    return data


def build(doc: dict) -> bytes:
    """The ``.mcap`` file a conformance JSON description was generated from."""
    feats = set(doc["meta"]["variant"]["features"])
    pad = "pad" in feats
    recs = input_records(doc)
    out = bytearray(MAGIC)
    out += _raw(R.Header(profile="", library=""), pad)
    chunk = bytearray() if "ch" in feats else None
    indexes: dict[int, list] = {}
    c_start = c_end = 0
    n_chunk = 0
    counts: dict[int, int] = {}
    n_msg = n_sch = n_ch = n_att = n_md = 0
    t0 = t1 = None
    att_idx, md_idx, chunk_idx = [], [], []
    for r in recs:
        if isinstance(r, R.Schema | R.Channel):
            if isinstance(r, R.Schema):
                n_sch += 1
            else:
                n_ch += 1
                if chunk is not None and "mx" in feats:
                    indexes.setdefault(r.id, [])
            if chunk is not None:
                chunk += _raw(r, False)
            else:
                out += _raw(r, pad)
        elif isinstance(r, R.Message):
            n_msg += 1
            counts[r.channel_id] = counts.get(r.channel_id, 0) + 1
            if chunk is not None:
                if n_chunk == 0 or r.log_time < c_start:
                    c_start = r.log_time
                if n_chunk == 0 or r.log_time > c_end:
                    c_end = r.log_time
                if "mx" in feats:
                    indexes.setdefault(r.channel_id, []).append((r.log_time, len(chunk)))
                n_chunk += 1
                chunk += _raw(r, False)
            else:
                out += _raw(r, pad)
            t0 = r.log_time if t0 is None or r.log_time < t0 else t0
            t1 = r.log_time if t1 is None or r.log_time > t1 else t1
        elif isinstance(r, R.Attachment):
            n_att += 1
            off = len(out)
            raw = _raw(r, pad)
            out += raw
            if "ax" in feats:
                att_idx.append(
                    R.AttachmentIndex(
                        offset=off,
                        length=len(raw),
                        log_time=r.log_time,
                        create_time=r.create_time,
                        data_size=len(r.data),
                        name=r.name,
                        media_type=r.media_type,
                    )
                )
        elif isinstance(r, R.Metadata):
            n_md += 1
            off = len(out)
            raw = _raw(r, pad)
            out += raw
            if "mdx" in feats:
                md_idx.append(R.MetadataIndex(offset=off, length=len(raw), name=r.name))
    if chunk is not None:
        start = len(out)
        raw = _raw(
            R.Chunk(
                compression="",
                data=bytes(chunk),
                message_start_time=c_start,
                message_end_time=c_end,
                uncompressed_crc=zlib.crc32(chunk),
                uncompressed_size=len(chunk),
            ),
            False,
        )
        out += raw
        offsets, mi_len = {}, 0
        for cid, entries in indexes.items():
            offsets[cid] = len(out)
            mi = _raw(R.MessageIndex(channel_id=cid, records=entries), pad)
            out += mi
            mi_len += len(mi)
        if "chx" in feats:
            chunk_idx.append(
                R.ChunkIndex(
                    chunk_length=len(raw),
                    chunk_start_offset=start,
                    compression="",
                    compressed_size=len(chunk),
                    message_end_time=c_end,
                    message_index_length=mi_len,
                    message_index_offsets=offsets,
                    message_start_time=c_start,
                    uncompressed_size=len(chunk),
                )
            )
    out += _raw(R.DataEnd(data_section_crc=zlib.crc32(out)), pad)
    summary_start = len(out)
    groups = []

    def group(opcode, items):
        start = len(out)
        for it in items:
            out.extend(_raw(it, pad))
        if len(out) > start:
            groups.append(
                R.SummaryOffset(
                    group_opcode=opcode, group_start=start, group_length=len(out) - start
                )
            )

    group(Opcode.SCHEMA, [r for r in recs if isinstance(r, R.Schema)] if "rsh" in feats else [])
    group(Opcode.CHANNEL, [r for r in recs if isinstance(r, R.Channel)] if "rch" in feats else [])
    stats = []
    if "st" in feats:
        stats = [
            R.Statistics(
                message_count=n_msg,
                schema_count=n_sch,
                channel_count=n_ch,
                attachment_count=n_att,
                metadata_count=n_md,
                chunk_count=1 if chunk is not None else 0,
                message_start_time=t0 or 0,
                message_end_time=t1 or 0,
                channel_message_counts=counts,
            )
        ]
    group(Opcode.STATISTICS, stats)
    group(Opcode.METADATA_INDEX, md_idx)
    group(Opcode.ATTACHMENT_INDEX, att_idx)
    group(Opcode.CHUNK_INDEX, chunk_idx)
    has_summary = len(out) != summary_start
    so_start = 0
    if "sum" in feats:
        so_start = len(out)
        for g in groups:
            out += _raw(g, pad)
    s_start = summary_start if has_summary else 0
    crc = zlib.crc32(bytes(out[summary_start:]))
    crc = zlib.crc32(struct.pack("<BQQQ", Opcode.FOOTER, 20, s_start, so_start), crc)
    out += _raw(
        R.Footer(summary_start=s_start, summary_offset_start=so_start, summary_crc=crc), False
    )
    out += MAGIC
    return bytes(out)


def check_crcs(doc: dict, data: bytes) -> bool:
    """The rebuilt file's DataEnd and Footer CRCs equal the JSON's (a byte-identical file)."""
    want = {
        r["type"]: dict(r["fields"]) for r in doc["records"] if r["type"] in ("DataEnd", "Footer")
    }
    foot = struct.unpack_from("<QQI", data, len(data) - 8 - 20)
    de = int(want["DataEnd"]["data_section_crc"])
    pos = data.rfind(bytes([Opcode.DATA_END]) + struct.pack("<Q", 4), 0, foot[0] or len(data))
    got_de = struct.unpack_from("<I", data, pos + 9)[0] if pos >= 0 else None
    f = want["Footer"]
    return (
        got_de == de
        and foot[2] == int(f["summary_crc"])
        and foot[0] == int(f["summary_start"])
        and foot[1] == int(f["summary_offset_start"])
    )


def load(path) -> dict:
    with open(path) as fh:
        return json.load(fh)
