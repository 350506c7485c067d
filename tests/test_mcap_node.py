"""Independent-reader test: a log written by forcetune, read by ``@mcap/core`` (npm; the
TypeScript MCAP implementation Foxglove uses) through its indexed reader, the protobuf
messages decoded by ``protobufjs`` from the schema's FileDescriptorSet.

The npm packages are installed by the test itself into ``tests/.node/`` (git-ignored),
pinned, so CI on a fresh machine runs it.  Skipped, with the reason, only when node or
npm is not installed.
"""

from __future__ import annotations

import base64
from pathlib import Path

import numpy as np
import pytest
from logsynth import synthetic_log
from nodepkgs import ensure_packages, run_json

from forcetune.logs import read_log, write_log

HERE = Path(__file__).parent
NODE_DIR = HERE / ".node"
SCRIPT = HERE / "node" / "read_mcap.cjs"
#: Pinned so the test means the same thing on every machine.  fzstd is @mcap/core's
#: zstd decompress handler (pure JavaScript, no WebAssembly to load).
PACKAGES = {"@mcap/core": "2.2.2", "protobufjs": "8.8.1", "fzstd": "0.1.1"}


@pytest.fixture(scope="module")
def node_reader():
    node = ensure_packages(NODE_DIR, PACKAGES, "@mcap/core cross-check")

    def run(path: Path) -> dict:
        return run_json(node, SCRIPT, NODE_DIR, path)

    return run


@pytest.mark.parametrize("fs", [1024.0, 2048.0])
def test_mcap_core_reads_the_same_numbers(node_reader, tmp_path, fs):
    log = synthetic_log(4.0, fs)
    path = write_log(log, tmp_path / "run.mcap", chunk_size=64 * 1024)
    ours = read_log(path)
    got = node_reader(path)

    assert got["library"].startswith("forcetune/")
    assert len(got["chunks"]) > 1 and set(got["chunks"]) == {"zstd"}
    assert set(got["channels"]) == {f"/rig/{n}" for n in log.signals}
    for name, sig in log.signals.items():
        ch = got["channels"][f"/rig/{name}"]
        assert (ch["schema"], ch["schema_encoding"], ch["message_encoding"]) == (
            "forcetune.SignalBlock",
            "protobuf",
            "protobuf",
        )
        # JSON carries doubles in their shortest round-trip form: the comparison is exact.
        values = np.array(ch["values"], dtype=np.float64)
        assert np.array_equal(values, sig.values), name
        assert np.array_equal(values, ours.signals[name].values), name
        i = 0
        for b in ch["blocks"]:
            t = sig.t0_ns + round(i * 1e9 / fs)
            assert int(b["log_time"]) == int(b["publish_time"]) == int(b["start_time_ns"]) == t
            assert (b["sample_rate_hz"], b["unit"]) == (fs, sig.unit)
            i += b["n"]
        assert i == sig.n
    assert [e["event"] for e in got["events"]] == [e.to_dict() for e in log.events]
    assert [int(e["log_time"]) for e in got["events"]] == [e.time_ns for e in log.events]
    assert got["metadata"] == [{"name": "forcetune.run", "metadata": log.metadata}]
    atts = {a["name"]: a for a in got["attachments"]}
    assert {n: base64.b64decode(a["data"]) for n, a in atts.items()} == log.attachments
    assert {n: a["media_type"] for n, a in atts.items()} == ours.attachment_media_types
