"""forcetune's MCAP logs: write_log / read_log round trips, layout, damage, gaps."""

from __future__ import annotations

import numpy as np
import pytest
from logsynth import synthetic_log

from forcetune.logs import Log, read_log, write_log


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


@pytest.mark.parametrize("fs", [1024.0, 2048.0, 1000.0, 4096.0 / 3])
@pytest.mark.parametrize("block_s", [0.5, 0.013, 10.0])
def test_round_trip_is_exact(tmp_path, fs, block_s):
    log = synthetic_log(3.3, fs)
    path = write_log(log, tmp_path / "run.mcap", block_s=block_s, chunk_size=64 * 1024)
    back = read_log(path)
    assert_same_log(log, back)
    assert back.warnings == []
    assert back.source == str(path)
    assert len(back.sha256) == 64
