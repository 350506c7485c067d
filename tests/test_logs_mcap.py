"""forcetune's MCAP logs: write_log / read_log round trips, the layout seen by the official
reader, damaged files (flipped bytes, truncation), gaps, and bad input."""

from __future__ import annotations

import json
import math
import os

import numpy as np
import pytest
from logsynth import T0_NS, synthetic_log
from mcap.reader import make_reader
from mcap.writer import Writer

from forcetune.errors import InputError
from forcetune.logs import Gap, Log, Signal, read_log, write_log
from forcetune.logs.mcap.signal_block import FILE_DESCRIPTOR_SET, SCHEMA_NAME, encode_block


def assert_same_log(a: Log, b: Log) -> None:
    assert set(a.signals) == set(b.signals)
    for name, s in a.signals.items():
        r = b.signals[name]
        # Bit-exact: the layout stores the float64 samples themselves.
        assert np.array_equal(r.values, s.values), name
        assert r.sample_rate_hz == s.sample_rate_hz
        assert r.t0_ns == s.t0_ns
        assert r.unit == s.unit
        assert r.topic == f"/rig/{name}"
        assert r.gaps == ()
    assert b.metadata == a.metadata
    assert b.attachments == a.attachments
    assert b.events == a.events


@pytest.fixture(scope="module")
def written(tmp_path_factory):
    """A 4 s, 6-channel, 1024 Hz log in small chunks (so damage hits one of many)."""
    log = synthetic_log(4.0, 1024.0)
    path = write_log(log, tmp_path_factory.mktemp("log") / "run.mcap", chunk_size=32 * 1024)
    return log, path


@pytest.mark.parametrize("fs", [1024.0, 2048.0, 1000.0, 4096.0 / 3])
@pytest.mark.parametrize("block_s", [0.5, 0.013, 10.0])
def test_round_trip_is_exact(tmp_path, fs, block_s):
    log = synthetic_log(3.3, fs)
    path = write_log(log, tmp_path / "run.mcap", block_s=block_s, chunk_size=64 * 1024)
    back = read_log(path)
    assert_same_log(log, back)
    assert back.warnings == []
    assert back.source == str(path)
    assert back.attachment_media_types == {
        "rig.toml": "application/toml",
        "excitation.json": "application/json",
    }


def test_round_trip_other_compressions_and_selection(tmp_path):
    log = synthetic_log(2.0, 1024.0)
    for comp in ("lz4", "none"):
        back = read_log(write_log(log, tmp_path / f"{comp}.mcap", compression=comp))
        assert_same_log(log, back)
    back = read_log(tmp_path / "lz4.mcap", signals=["x_p", "f"])
    assert set(back.signals) == {"x_p", "f"}
    assert np.array_equal(back.signals["f"].values, log.signals["f"].values)


def test_sha256_and_source(written):
    import hashlib

    _, path = written
    back = read_log(path)
    assert back.sha256 == hashlib.sha256(path.read_bytes()).hexdigest()


def test_layout_seen_by_the_official_reader(written):
    """The file is standard MCAP: the `mcap` package's reader, with its protobuf decoder
    (schema from the FileDescriptorSet, no generated code), gets the same numbers."""
    from mcap_protobuf.decoder import DecoderFactory

    log, path = written
    with open(path, "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()], validate_crcs=True)
        summary = reader.get_summary()
        stats = summary.statistics
        topics = {c.topic: c for c in summary.channels.values()}
        assert set(topics) == {f"/rig/{n}" for n in log.signals} | {"/rig/events"}
        for name, sig in log.signals.items():
            ch = topics[f"/rig/{name}"]
            assert ch.message_encoding == "protobuf"
            schema = summary.schemas[ch.schema_id]
            assert (schema.name, schema.encoding) == (SCHEMA_NAME, "protobuf")
            assert schema.data == FILE_DESCRIPTOR_SET
            assert ch.metadata["unit"] == sig.unit
            # 0.5 s blocks at 1024 Hz: 512 samples each.
            assert stats.channel_message_counts[ch.id] == math.ceil(sig.n / 512)
        ev = topics["/rig/events"]
        assert ev.message_encoding == "json"
        assert summary.schemas[ev.schema_id].encoding == "jsonschema"
        assert stats.chunk_count == len(summary.chunk_indexes) > 1
        assert all(ix.compression == "zstd" for ix in summary.chunk_indexes)
        assert all(ix.message_index_offsets for ix in summary.chunk_indexes)
        assert [m.name for m in reader.iter_metadata()] == ["forcetune.run"]
        assert next(reader.iter_metadata()).metadata == log.metadata
        atts = {a.name: a for a in reader.iter_attachments()}
        assert {n: a.data for n, a in atts.items()} == log.attachments
        assert atts["rig.toml"].media_type == "application/toml"

        times = [m.log_time for _, _, m in reader.iter_messages(log_time_order=False)]
        assert times == sorted(times)  # written in time order across channels
        events = [json.loads(m.data) for _, _, m in reader.iter_messages(topics=["/rig/events"])]
        pieces: dict[str, list[np.ndarray]] = {n: [] for n in log.signals}
        signal_topics = [f"/rig/{n}" for n in log.signals]
        for _, channel, message, decoded in reader.iter_decoded_messages(topics=signal_topics):
            name = channel.topic.removeprefix("/rig/")
            assert message.log_time == message.publish_time == decoded.start_time_ns
            sig = log.signals[name]
            i = sum(p.size for p in pieces[name])
            assert decoded.start_time_ns == sig.t0_ns + round(i * 1e9 / sig.sample_rate_hz)
            assert decoded.sample_rate_hz == sig.sample_rate_hz
            assert decoded.unit == sig.unit
            pieces[name].append(np.array(decoded.values))
    for name, sig in log.signals.items():
        assert np.array_equal(np.concatenate(pieces[name]), sig.values)
    assert events == [e.to_dict() for e in log.events]


def test_signal_block_matches_google_protobuf():
    """Our hand-written wire format is what protobuf itself writes and reads."""
    from google.protobuf.descriptor_pb2 import FileDescriptorSet
    from google.protobuf.descriptor_pool import DescriptorPool
    from google.protobuf.message_factory import GetMessageClassesForFiles

    from forcetune.logs.mcap.signal_block import decode_block

    fds = FileDescriptorSet.FromString(FILE_DESCRIPTOR_SET)
    pool = DescriptorPool()
    pool.Add(fds.file[0])
    cls = GetMessageClassesForFiles([fds.file[0].name], pool)[SCHEMA_NAME]
    fields = {f.name: (f.number, f.type) for f in cls.DESCRIPTOR.fields}
    assert fields == {
        "start_time_ns": (1, 3),
        "sample_rate_hz": (2, 1),
        "values": (3, 1),
        "unit": (4, 9),
    }
    v = np.array([1.5, -2.25, np.pi])
    ref = cls(start_time_ns=T0_NS, sample_rate_hz=1024.0, values=v, unit="m").SerializeToString()
    assert encode_block(T0_NS, 1024.0, v, "m") == ref
    m = cls.FromString(encode_block(-7, 2048.0, v, "N"))
    assert (m.start_time_ns, m.sample_rate_hz, list(m.values), m.unit) == (-7, 2048.0, list(v), "N")
    # What another protobuf writer may produce: defaults omitted, fields reordered,
    # unknown fields, values not packed.
    b = decode_block(cls(values=v).SerializeToString())
    assert (b.start_time_ns, b.sample_rate_hz, b.unit) == (0, 0.0, "")
    assert np.array_equal(b.values, v)
    unpacked = b"".join(b"\x19" + x.tobytes() for x in v) + b"\x22\x01m" + b"\x28\x05"
    b = decode_block(unpacked)
    assert np.array_equal(b.values, v) and b.unit == "m"


def _data_range(path, k):
    """Byte range of the compressed data of chunk ``k`` and its time range."""
    with open(path, "rb") as fh:
        ix = make_reader(fh).get_summary().chunk_indexes[k]
    end = ix.chunk_start_offset + ix.chunk_length
    return end - ix.compressed_size, end, ix.message_start_time, ix.message_end_time


def _check_honest(log: Log, back: Log) -> int:
    """Every sample read back is the original one or NaN inside a reported gap; events,
    metadata and attachments are the original ones.  Returns the number of samples lost."""
    lost = 0
    for name, r in back.signals.items():
        s = log.signals[name]
        assert r.sample_rate_hz == s.sample_rate_hz and r.unit == s.unit
        off = round((r.t0_ns - s.t0_ns) * s.sample_rate_hz / 1e9)
        ref = s.values[off : off + r.n]
        assert r.n <= s.n - off
        missing = np.zeros(r.n, dtype=bool)
        for g in r.gaps:
            assert g.kind == "gap"
            missing[g.index : g.index + g.samples] = True
        assert np.all(np.isnan(r.values[missing]))
        assert np.array_equal(r.values[~missing], ref[~missing]), name
        lost += s.n - int((~missing).sum())
    for name in set(log.signals) - set(back.signals):
        lost += log.signals[name].n
    assert set(back.events) <= set(log.events)
    # Metadata (covered by the data-section CRC) and attachments (their own CRCs): the
    # intact values or not there.
    for key, v in back.metadata.items():
        assert log.metadata.get(key) == v, key
    for key, v in back.attachments.items():
        assert log.attachments.get(key) == v, key
    partial = back.metadata != log.metadata or back.attachments != log.attachments
    if lost or partial or set(back.events) != set(log.events):
        assert back.warnings, "data was lost without a warning"
    return lost


def test_flipped_byte_in_a_chunk_is_skipped_with_its_time_range(written, tmp_path):
    log, path = written
    a, b, t0, t1 = _data_range(path, 2)
    data = bytearray(path.read_bytes())
    data[(a + b) // 2] ^= 0x10
    bad = tmp_path / "flipped.mcap"
    bad.write_bytes(data)
    back = read_log(bad)
    origin = min(s.t0_ns for s in log.signals.values())
    msg = [w for w in back.warnings if "chunk at byte" in w and "DataEnd" not in w]
    assert len(msg) == 1
    # The data-section CRC fails too, and the damaged chunk is named as its cause: the
    # metadata (which only that CRC covers) is kept.
    (crc,) = [w for w in back.warnings if "data-section CRC" in w]
    assert msg[0].split("chunk at byte ")[1].split(" ")[0] in crc
    assert back.metadata == log.metadata
    assert (
        f"t={(t0 - origin) * 1e-9:.3f} s" in msg[0] and f"t={(t1 - origin) * 1e-9:.3f} s" in msg[0]
    )
    lost = _check_honest(log, back)
    assert lost > 0
    for s in back.signals.values():
        # The lost chunk lies inside the log: every signal has one NaN gap inside it.
        (g,) = s.gaps
        assert t0 <= g.start_ns <= t1 + 1e9 / s.sample_rate_hz
        assert s.segments() == [(0, g.index), (g.index + g.samples, s.n)]


def test_flipped_bytes_anywhere_never_give_silent_wrong_numbers(written, tmp_path):
    """Flip single bytes all over the file (deterministic sample of positions): the
    result is an InputError, or the original numbers with losses reported -- never
    different numbers in silence: signals, events, metadata and attachments."""
    log, path = written
    orig = path.read_bytes()
    rng = np.random.default_rng(1)
    positions = rng.choice(len(orig), 60, replace=False)
    bad = tmp_path / "bad.mcap"
    outcomes = {"error": 0, "exact": 0, "lossy": 0}
    for pos in positions.tolist():
        data = bytearray(orig)
        data[pos] ^= 1 << int(rng.integers(8))
        bad.write_bytes(data)
        try:
            back = read_log(bad)
        except InputError as exc:
            assert "\n" not in str(exc)
            outcomes["error"] += 1
            continue
        outcomes["lossy" if _check_honest(log, back) else "exact"] += 1
    # Most of the file is chunk data: most flips must cost a chunk, not the whole file.
    assert outcomes["lossy"] > outcomes["error"]


@pytest.mark.parametrize("fraction", [0.02, 0.3, 0.55, 0.97, 0.9999])
def test_truncated_file_gives_back_every_complete_chunk(written, tmp_path, fraction):
    log, path = written
    data = path.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: int(len(data) * fraction)])
    try:
        back = read_log(cut)
    except InputError as exc:
        # Only the header, metadata and attachments were complete.
        assert fraction < 0.1 and "truncated" in str(exc), exc
        return
    _check_honest(log, back)
    (w,) = [w for w in back.warnings if "truncated" in w]
    assert "survived" in w or "the data section is complete" in w
    with open(path, "rb") as fh:
        chunks = make_reader(fh).get_summary().chunk_indexes
    complete = [
        ix for ix in chunks if ix.chunk_start_offset + ix.chunk_length <= len(data) * fraction
    ]
    # Every complete chunk is read: the signals reach the end of the last one.
    last = max(ix.message_end_time for ix in complete)
    for s in back.signals.values():
        assert s.end_ns >= last
    assert back.metadata == log.metadata and back.attachments == log.attachments


def test_gap_in_a_signal_is_nan_and_listed(tmp_path):
    fs = 1024.0
    log = synthetic_log(3.0, fs)
    s = log.signals["x_p"]
    # Drop 100 samples after sample 700: the logger missed them.
    keep = np.r_[0:700, 800 : s.n]
    stamps = s.t0_ns + np.round(np.arange(s.n) * 1e9 / fs).astype(np.int64)
    log.signals["x_p"] = Signal("x_p", s.values[keep], fs, s.t0_ns, "m", timestamps_ns=stamps[keep])
    back = read_log(write_log(log, tmp_path / "gap.mcap"))
    r = back.signals["x_p"]
    assert r.n == s.n
    (g,) = r.gaps
    assert (g.kind, g.index, g.samples) == ("gap", 700, 100)
    assert g.start_ns == stamps[700] and g.stop_ns == stamps[800]
    assert np.all(np.isnan(r.values[700:800]))
    assert np.array_equal(r.values[keep], s.values[keep])
    assert r.segments() == [(0, 700), (800, s.n)]
    assert any("100 samples" in w and "NaN" in w for w in back.warnings)
    assert back.signals["f"].gaps == ()


def _write_blocks(path, blocks, topic="/rig/x_p"):
    """A hand-made file: blocks (start_ns, fs, values, unit) on one channel."""
    with open(path, "wb") as fh:
        w = Writer(fh)
        w.start()
        sid = w.register_schema(SCHEMA_NAME, "protobuf", FILE_DESCRIPTOR_SET)
        cid = w.register_channel(topic, "protobuf", sid)
        for t, fs, v, unit in blocks:
            w.add_message(cid, log_time=t, publish_time=t, data=encode_block(t, fs, v, unit))
        w.finish()
    return path


def test_overlaps_rate_changes_and_clock_jumps(tmp_path):
    fs, dt = 1000.0, 1_000_000
    a, b, c = np.arange(10.0), np.arange(10.0, 20.0), np.arange(20.0, 30.0)
    # A block re-sent: identical samples are dropped.
    back = read_log(
        _write_blocks(
            tmp_path / "dup.mcap",
            [(0, fs, a, "m"), (5 * dt, fs, a[5:], "m"), (10 * dt, fs, b, "m")],
        )
    )
    r = back.signals["x_p"]
    assert np.array_equal(r.values, np.r_[a, b])
    assert [(g.kind, g.index, g.samples) for g in r.gaps] == [("overlap", 5, 5)]
    assert "identical" in r.gaps[0].message
    # A block overlapping with other values: the first values are kept, and it says so.
    back = read_log(
        _write_blocks(tmp_path / "conflict.mcap", [(0, fs, a, "m"), (8 * dt, fs, b, "m")])
    )
    r = back.signals["x_p"]
    assert np.array_equal(r.values, np.r_[a, b[2:]])
    assert "DIFFERENT" in r.gaps[0].message
    # Another sample rate from block 2 on: the signal ends there.
    back = read_log(
        _write_blocks(
            tmp_path / "rate.mcap",
            [(0, fs, a, "m"), (10 * dt, fs, b, "m"), (20 * dt, 2 * fs, c, "m")],
        )
    )
    r = back.signals["x_p"]
    assert np.array_equal(r.values, np.r_[a, b])
    ((kind, samples),) = [(g.kind, g.samples) for g in r.gaps]
    assert (kind, samples) == ("rate_change", 10)
    assert any("2000 Hz" in w for w in back.warnings)
    # A block half a sample off the grid: a clock jump ends the signal.
    back = read_log(
        _write_blocks(tmp_path / "jump.mcap", [(0, fs, a, "m"), (10 * dt + dt // 2, fs, b, "m")])
    )
    r = back.signals["x_p"]
    assert np.array_equal(r.values, a) and r.gaps[0].kind == "clock_jump"
    # Off the grid by less than the tolerance (a tenth of a sample): on the grid.
    back = read_log(
        _write_blocks(tmp_path / "ok.mcap", [(0, fs, a, "m"), (10 * dt + dt // 20, fs, b, "m")])
    )
    assert back.signals["x_p"].gaps == () and back.warnings == []
    # A unit change.
    back = read_log(
        _write_blocks(tmp_path / "unit.mcap", [(0, fs, a, "m"), (10 * dt, fs, b, "mm")])
    )
    assert back.signals["x_p"].gaps[0].kind == "unit_change"


def test_blocks_out_of_order_are_sorted(tmp_path):
    fs, dt = 1000.0, 1_000_000
    a, b = np.arange(10.0), np.arange(10.0, 20.0)
    back = read_log(
        _write_blocks(tmp_path / "order.mcap", [(10 * dt, fs, b, "m"), (0, fs, a, "m")])
    )
    assert np.array_equal(back.signals["x_p"].values, np.r_[a, b]) and back.warnings == []


def test_foreign_channels_are_reported_not_read(tmp_path):
    path = tmp_path / "mixed.mcap"
    with open(path, "wb") as fh:
        w = Writer(fh)
        w.start()
        sid = w.register_schema(SCHEMA_NAME, "protobuf", FILE_DESCRIPTOR_SET)
        cid = w.register_channel("/rig/f", "protobuf", sid)
        other = w.register_channel("/imu", "json", 0)
        w.add_message(cid, log_time=0, publish_time=0, data=encode_block(0, 100.0, np.ones(5), "N"))
        w.add_message(other, log_time=0, publish_time=0, data=b'{"a": 1}')
        w.finish()
    back = read_log(path)
    assert np.array_equal(back.signals["f"].values, np.ones(5))
    assert any("/imu (json" in w for w in back.warnings)


def test_bad_input_is_one_line(tmp_path, written):
    _, good = written
    (tmp_path / "empty.mcap").write_bytes(b"")
    (tmp_path / "text.mcap").write_text("time,x\n0,1\n")
    foreign = tmp_path / "foreign.mcap"
    with open(foreign, "wb") as fh:
        w = Writer(fh)
        w.start()
        cid = w.register_channel("/imu", "json", 0)
        w.add_message(cid, log_time=0, publish_time=0, data=b"{}")
        w.finish()
    cases = {
        tmp_path / "missing.mcap": "no such file",
        tmp_path / "empty.mcap": "empty file",
        tmp_path / "text.mcap": "not an MCAP file",
        foreign: "the file has topics: /imu",
        tmp_path: "directory",
    }
    for path, text in cases.items():
        with pytest.raises(InputError, match=text) as exc:
            read_log(path)
        assert "\n" not in str(exc.value)
    with pytest.raises(InputError, match=r"no channel for signal\(s\) nope .*/rig/x_p"):
        read_log(good, signals=["x_p", "nope"])


def test_write_refuses_to_overwrite_and_is_atomic(tmp_path, monkeypatch):
    log = synthetic_log(1.0)
    path = write_log(log, tmp_path / "run.mcap")
    before = path.read_bytes()
    with pytest.raises(InputError, match="already exists"):
        write_log(synthetic_log(1.0, seed=5), path)
    assert path.read_bytes() == before
    write_log(synthetic_log(1.0, seed=5), path, force=True)
    assert path.read_bytes() != before

    # A write that fails midway leaves neither the final file nor a temporary one.
    import forcetune.logs.mcap.writer as mw

    calls = {"n": 0}
    real = mw.encode_block

    def failing(*args):
        calls["n"] += 1
        if calls["n"] > 5:
            raise RuntimeError("disk full")
        return real(*args)

    monkeypatch.setattr(mw, "encode_block", failing)
    with pytest.raises(RuntimeError):
        write_log(log, tmp_path / "half.mcap")
    assert os.listdir(tmp_path) == ["run.mcap"]


def test_write_rejects_what_the_layout_cannot_hold(tmp_path):
    for log, text in [
        (Log({}), "no signals"),
        (Log({"x/p": Signal("x/p", [1.0], 10.0, 0, "m")}), "topic"),
        (Log({"x_p": Signal("x_p", [1.0], 10.0, -5, "m")}), "negative"),
        (Log({"x_p": Signal("x_p", [1.0], 0.0, 0, "m")}), "not positive"),
    ]:
        with pytest.raises(InputError, match=text):
            write_log(log, tmp_path / "x.mcap")
    with pytest.raises(InputError, match="block length"):
        write_log(synthetic_log(1.0), tmp_path / "x.mcap", block_s=0)
    assert not (tmp_path / "x.mcap").exists()


def test_gap_record_and_segments():
    g = Gap("gap", 3, 10, 20, 2, "m")
    s = Signal("x", [1, 2, 3, np.nan, np.nan, 6], 100.0, 0, "m", gaps=(g,))
    assert s.segments() == [(0, 3), (5, 6)]
    assert g.to_dict()["duration_s"] == pytest.approx(1e-8)


def test_damaged_summary_or_chunk_header(written, tmp_path):
    log, path = written
    orig = path.read_bytes()
    with open(path, "rb") as fh:
        reader = make_reader(fh)
        summary = reader.get_summary()
    footer_at = len(orig) - 8 - 29
    summary_start = int.from_bytes(orig[footer_at + 9 : footer_at + 17], "little")
    # A flipped byte in the summary: its CRC fails, the data section is walked instead,
    # and nothing is lost.
    data = bytearray(orig)
    data[(summary_start + footer_at) // 2] ^= 0x01
    (tmp_path / "s.mcap").write_bytes(data)
    back = read_log(tmp_path / "s.mcap")
    assert any("summary section fails its CRC" in w for w in back.warnings)
    assert_same_log(log, back)
    # A chunk record whose length field is damaged: the walk of the data section stops
    # there; the index locates the chunks after it; only that chunk is lost.
    ix = summary.chunk_indexes[1]
    data = bytearray(orig)
    data[ix.chunk_start_offset + 3] ^= 0x40
    (tmp_path / "c.mcap").write_bytes(data)
    back = read_log(tmp_path / "c.mcap")
    assert any(f"chunk at byte {ix.chunk_start_offset} is damaged" in w for w in back.warnings)
    lost = _check_honest(log, back)
    assert 0 < lost < sum(s.n for s in log.signals.values()) / 3


def test_unchunked_and_crc_less_files(tmp_path):
    """Files other writers may produce: no chunks at all, or chunks without CRCs."""
    fs = 1000.0
    blocks = [(k * 10_000_000, fs, np.arange(10.0) + 10 * k, "N") for k in range(5)]
    want = np.arange(50.0)
    for label, kwargs, warn in [
        ("unchunked", {"use_chunking": False}, None),
        ("nocrc", {"enable_crcs": False}, "no CRC"),
    ]:
        path = tmp_path / f"{label}.mcap"
        with open(path, "wb") as fh:
            w = Writer(fh, **kwargs)
            w.start()
            sid = w.register_schema(SCHEMA_NAME, "protobuf", FILE_DESCRIPTOR_SET)
            cid = w.register_channel("/rig/f", "protobuf", sid)
            for t, rate, v, unit in blocks:
                w.add_message(cid, log_time=t, publish_time=t, data=encode_block(t, rate, v, unit))
            w.finish()
        back = read_log(path)
        assert np.array_equal(back.signals["f"].values, want), label
        assert back.signals["f"].unit == "N"
        if warn:
            assert any(warn in w for w in back.warnings)
        else:
            assert back.warnings == []


def test_check_crc_off_reads_a_damaged_chunk_unchecked(written, tmp_path):
    """With check_crc=False a chunk is used if it still decompresses: the caller asked
    for it (e.g. to look at a damaged file); by default it is skipped."""
    log, path = written
    _, end, _, _ = _data_range(path, 1)
    data = bytearray(path.read_bytes())
    # Flip a bit well inside the chunk's data, where zstd stores the (incompressible)
    # doubles as literals: the chunk still decompresses, to one wrong sample.
    data[end - 5000] ^= 0x01
    (tmp_path / "x.mcap").write_bytes(data)
    checked = read_log(tmp_path / "x.mcap")
    assert any("fails its CRC check" in w for w in checked.warnings)
    unchecked = read_log(tmp_path / "x.mcap", check_crc=False)
    assert not any("CRC" in w for w in unchecked.warnings)
    differs = [
        n
        for n, s in unchecked.signals.items()
        if not np.array_equal(s.values, log.signals[n].values)
    ]
    assert len(differs) == 1  # one flipped bit in one sample, returned as is
