"""Per-sample plot topics for Foxglove and PlotJuggler (issue 13 item 5)."""

from __future__ import annotations

import json
from dataclasses import replace

import mapfaults as mf
import numpy as np
import pytest
from logsynth import synthetic_log
from mcap.reader import make_reader

from forcetune.logs import open_log, write_log
from forcetune.logs.mcap.plot_topics import PLOT_SCHEMA_NAME, PLOT_TOPIC, plot_channel_map


def plot_messages(path, topic=PLOT_TOPIC):
    """(schema, channel, message) of a topic, by the official mcap reader."""
    with open(path, "rb") as fh:
        return list(make_reader(fh).iter_messages(topics=[topic]))


def sample_times(sig):
    return sig.t0_ns + np.round(np.arange(sig.n) * 1e9 / sig.sample_rate_hz).astype(np.int64)


def test_every_sample_is_a_json_message_at_its_time(tmp_path):
    log = synthetic_log(duration_s=1.0)
    p = write_log(log, tmp_path / "plot.mcap", plot_decimate=1)
    msgs = plot_messages(p)
    sig = log.signals["x_p"]
    assert len(msgs) == sig.n
    schema, channel, _ = msgs[0]
    assert schema.name == PLOT_SCHEMA_NAME and schema.encoding == "jsonschema"
    assert channel.message_encoding == "json"
    props = json.loads(schema.data)["properties"]
    assert set(props) == {"timestamp", *log.signals}
    assert all(props[n]["type"] == ["number", "null"] for n in log.signals)
    times = np.array([m.log_time for _, _, m in msgs])
    assert np.array_equal(times, sample_times(sig))
    assert np.array_equal([m.publish_time for _, _, m in msgs], times)
    docs = [json.loads(m.data) for _, _, m in msgs]
    for name, s in log.signals.items():  # repr round-trips: bit-identical
        assert np.array_equal([d[name] for d in docs], s.values), name
    stamp = [d["timestamp"]["sec"] * 10**9 + d["timestamp"]["nsec"] for d in docs]
    assert np.array_equal(stamp, times)


def test_forcetune_reads_the_blocks_and_the_map_reads_the_samples(tmp_path):
    log = synthetic_log(duration_s=1.0)
    p = write_log(log, tmp_path / "plot.mcap", plot_decimate=1)
    back = open_log(p)
    assert back.warnings == [] and set(back.signals) == set(log.signals)
    for name, s in log.signals.items():
        assert np.array_equal(back.signals[name].values, s.values), name
    for source in ("log_time", "timestamp"):
        m = tmp_path / f"{source}.toml"
        m.write_text(plot_channel_map({"x_p": "m", "f": "N"}, time=source))
        ps = open_log(p, m)
        assert set(ps.signals) == {"x_p", "f"}
        for name in ("x_p", "f"):
            got, want = ps.signals[name], log.signals[name]
            assert np.array_equal(got.values, want.values) and got.t0_ns == want.t0_ns
            assert got.sample_rate_hz == pytest.approx(want.sample_rate_hz, rel=1e-9)


def test_nonfinite_values_are_null_and_other_time_bases_get_their_own_topic(tmp_path):
    log = synthetic_log(duration_s=0.5)
    sig = dict(log.signals)
    v = sig["f"].values.copy()
    v[3] = np.nan
    sig["f"] = replace(sig["f"], values=v)
    sig["u"] = replace(sig["u"], sample_rate_hz=512.0, values=sig["u"].values[::2])
    p = write_log(replace(log, signals=sig), tmp_path / "p.mcap", plot_decimate=1)
    docs = [json.loads(m.data) for _, _, m in plot_messages(p)]
    assert docs[3]["f"] is None and "u" not in docs[0]
    other = plot_messages(p, PLOT_TOPIC + "_2")
    assert len(other) == sig["u"].n and set(json.loads(other[0][2].data)) == {"timestamp", "u"}


def test_simulate_foxglove_option(cli, tmp_path):
    from forcetune.excitation import design_multisine, write_excitation

    ms = design_multisine(
        sample_rate_hz=1024.0, period_s=2.0, band_hz=(1.0, 20.0), periods=1,
        transient_periods=1, phase_method="schroeder", kind="position", peak=1e-3,
    )  # fmt: skip
    write_excitation(ms, tmp_path / "exc", formats=())
    out = tmp_path / "run.mcap"
    r = cli("simulate", "--excitation", tmp_path / "exc.json", "--out", out, "--foxglove",
            "--plot-decimate", "8")  # fmt: skip
    assert r.code == 0, r.err
    n = open_log(out).signals["x_p"].n
    assert len(plot_messages(out)) == -(-n // 8)


def test_export_a_csv_through_its_map(cli, tmp_path):
    log = synthetic_log(duration_s=1.0, channels=[(n, "m") for n in ("x_cmd", "x_p", "x_st")]
                        + [("f", "N")])  # fmt: skip
    csv = mf.write_csv(log, tmp_path / "run.csv")
    mp = tmp_path / "map.toml"
    mp.write_text(mf.map_text(None))
    out = tmp_path / "run.mcap"
    r = cli("export", csv, "--map", mp, "--out", out, "--decimate", "4", "--json")
    assert r.code == 0, r.err
    s = r.json()
    n = log.signals["x_p"].n
    assert s["plot_messages"] == -(-n // 4) and s["plot_topics"] == {
        PLOT_TOPIC: ["x_cmd", "x_p", "x_st", "f"]
    }
    msgs = plot_messages(out)
    dt = np.diff([m.log_time for _, _, m in msgs])
    assert np.all(np.abs(dt - 4e9 / 1024) <= 1)  # every 4th sample's time, to the ns
    back = open_log(out)  # the block topics, as read from the CSV through the map
    src = open_log(csv, mp)
    for name in src.signals:
        assert np.array_equal(back.signals[name].values, src.signals[name].values)
    again = cli("export", csv, "--map", mp, "--out", out)
    assert again.code == 2 and "exists" in again.err
    r = cli("export", csv, "--map", mp, "--out", csv, "--force")
    assert r.code == 2 and csv.read_text().startswith("time_s")
