"""The lab's own formats: RPC III, TDMS and HDF5 logs in and out, RPC III / MCAP excitations.

Round trips (float64 bit-identical where the format holds float64; RPC III float32 exact to
float32, 16-bit within half a step), reading other labs' files through a channel map
(names, units, scales), damaged files (one line, exit 2, or the complete part with a
stated loss), ``--suggest-map`` on each format, and identify on an exported run giving the
MCAP log's model.
"""

from __future__ import annotations

import json
import tomllib

import numpy as np
import pytest

from forcetune.errors import InputError
from forcetune.excitation import design_multisine, load_excitation
from forcetune.logs import EXCITATION_ATTACHMENT, Event, Log, Signal, open_log
from forcetune.logs.formats.rpc3 import INT_FULL_SCALE, write_rpc3
from forcetune.logs.formats.save import save_log

FS = 256.0
N = 3 * 256 + 17  # not a whole number of RPC frames


def _log(nan=False) -> Log:
    rng = np.random.default_rng(4)
    spec = [("x_cmd", 1e-3, "m"), ("x_p", 1e-3, "m"), ("f", 500.0, "N"), ("x_st", 1e-4, "m")]
    sigs = {k: Signal(k, rng.standard_normal(N) * s, FS, 0, u) for k, s, u in spec}
    if nan:
        sigs["f"].values[100:103] = np.nan
    return Log(
        sigs,
        metadata={"mode": "position", "rig": "lab-1", "sample_rate_hz": "256.0"},
        attachments={"notes.txt": b"run 12\n"},
        events=[Event(1_000_000, "stroke", "near the end stop", "x_p", 0.1, 0.12)],
    )


@pytest.mark.parametrize("suffix", [".h5", ".tdms"])
def test_float64_formats_round_trip_bit_identical(tmp_path, suffix):
    log = _log(nan=True)
    back = open_log(save_log(log, tmp_path / f"run{suffix}"))
    assert list(back.signals) == list(log.signals)
    for k, s in log.signals.items():
        b = back.signals[k]
        assert b.values.tobytes() == s.values.tobytes(), k  # NaNs included
        assert (b.sample_rate_hz, b.t0_ns, b.unit) == (FS, 0, s.unit)
    assert [g.kind for g in back.signals["f"].gaps] == ["nonfinite"]
    assert back.metadata == log.metadata
    if suffix == ".h5":  # HDF5 keeps attachments and events too
        assert back.attachments == log.attachments
        assert [e.to_dict() for e in back.events] == [e.to_dict() for e in log.events]
    assert back.warnings == []


def test_rpc3_float_and_16_bit_round_trip(tmp_path):
    log = _log()
    back = open_log(save_log(log, tmp_path / "run.rsp"))
    for k, s in log.signals.items():  # FLOATING_POINT: each value its nearest float32
        assert np.array_equal(back.signals[k].values, s.values.astype(np.float32).astype(float))
        assert back.signals[k].n == N and back.signals[k].sample_rate_hz == FS
    chans = [(k, s.values, s.unit) for k, s in log.signals.items()]
    p = write_rpc3(tmp_path / "run16.rsp", chans, FS, data_type="int16", frames_per_group=2)
    back = open_log(p)
    for k, s in log.signals.items():  # SHORT_INTEGER: within half a step of SCALE
        lsb = np.max(np.abs(s.values)) / INT_FULL_SCALE
        err = np.max(np.abs(back.signals[k].values - s.values))
        assert err <= 0.5 * lsb * (1 + 1e-9), k
        assert err > 0.1 * lsb  # it is quantised (the test can fail)
    # The same file big-endian (FORMAT BINARY_IEEE_BIG_END) reads to the same values.
    data = bytearray(p.read_bytes())
    head = int(bytes(data[128 + 32 : 256]).rstrip(b"\x00")) * 512  # NUM_HEADER_BLOCKS
    value = b"BINARY_IEEE_BIG_END".ljust(96, b"\x00")
    data[32:128] = value
    data[head:] = np.frombuffer(bytes(data[head:]), "<i2").astype(">i2").tobytes()
    # another tool's file: no forcetune CRC (it covers FORMAT and the stored bytes)
    (tmp_path / "big.rsp").write_bytes(bytes(data).replace(b"FORCETUNE_CRC", b"OTHERTOOL_CRC"))
    big = open_log(tmp_path / "big.rsp")
    for k in log.signals:
        assert np.array_equal(big.signals[k].values, back.signals[k].values), k


def _foreign_rpc(tmp_path, **kw):
    rng = np.random.default_rng(1)
    raw = {"Command": rng.standard_normal(N), "LVDT": rng.standard_normal(N)}
    raw["Load"] = rng.standard_normal(N) * 3
    chans = [("Command", raw["Command"], "mm"), ("LVDT", raw["LVDT"], "mm")]
    chans += [("Load", raw["Load"], "kN"), ("Temp", 20 + raw["Load"], "degC")]
    p = write_rpc3(tmp_path / "lab.tim", chans, FS, pts_per_frame=64, frames_per_group=4, **kw)
    return p, raw


def _map(tmp_path, body: str):
    p = tmp_path / "map.toml"
    p.write_text('format = "forcetune.channel_map/1"\n' + body)
    return p


FOREIGN_MAP = """
[signals.x_cmd]
channel = "Command"
raw_unit = "mm"
scale = 0.001
[signals.f]
channel = "Load"
raw_unit = "kN"
scale = 1000.0
"""


def test_foreign_rpc3_through_a_map(tmp_path):
    p, raw = _foreign_rpc(tmp_path)
    with pytest.raises(InputError, match=r"no channel named by a forcetune signal.*--suggest-map"):
        open_log(p)
    log = open_log(p, _map(tmp_path, FOREIGN_MAP))
    np.testing.assert_allclose(log.signals["x_cmd"].values, raw["Command"] * 1e-3, rtol=1e-7)
    np.testing.assert_allclose(log.signals["f"].values, raw["Load"] * 1e3, rtol=1e-7)
    assert log.signals["f"].topic == "Load" and log.signals["f"].n == N
    wrong = FOREIGN_MAP.replace('raw_unit = "kN"', 'raw_unit = "N"')
    with pytest.raises(InputError, match=r"'Load' is in 'kN'.*raw_unit = 'N'"):
        open_log(p, _map(tmp_path, wrong))
    silent = FOREIGN_MAP.replace('raw_unit = "kN"\nscale = 1000.0', "scale = 1.0")
    log = open_log(p, _map(tmp_path, silent))
    assert any("'Load' is in 'kN'" in w and "check the scale" in w for w in log.warnings)
    with pytest.raises(InputError, match=r"no channel 'Stroke'.*'Command', 'LVDT'"):
        open_log(p, _map(tmp_path, FOREIGN_MAP.replace("Load", "Stroke")))


def test_foreign_tdms_groups_and_time_channel(tmp_path):
    from nptdms import ChannelObject, GroupObject, TdmsWriter

    t = np.arange(N) / FS + 5.0
    f = np.sin(t)
    p = tmp_path / "daq.tdms"
    with TdmsWriter(p) as w:
        w.write_segment([
            GroupObject("Analog", {}),
            ChannelObject("Analog", "Time", t, {"unit_string": "s"}),
            ChannelObject("Analog", "Force", f, {"unit_string": "kN"}),
            ChannelObject("Other", "Force", f * 2, {"unit_string": "kN"}),
        ])  # fmt: skip
    body = '[time]\nsource = "Time"\n[signals.f]\nchannel = "Analog/Force"\nscale = 1000.0\n'
    log = open_log(p, _map(tmp_path, body))
    s = log.signals["f"]
    assert s.sample_rate_hz == pytest.approx(FS, rel=1e-9) and s.t0_ns == 5_000_000_000
    np.testing.assert_array_equal(s.values, f * 1000.0)
    with pytest.raises(InputError, match=r"'Force' .* is in several groups"):
        open_log(p, _map(tmp_path, body.replace("Analog/Force", "Force")))
    with pytest.raises(InputError, match="states no sample interval"):
        open_log(p, _map(tmp_path, body.split("[signals")[1].join(["[signals", ""])))


def test_foreign_hdf5_columns_and_attributes(tmp_path):
    import h5py

    a = np.random.default_rng(2).standard_normal((N, 3))
    p = tmp_path / "daq.h5"
    with h5py.File(p, "w") as h:
        ds = h.create_dataset("daq/data", data=a)
        ds.attrs["units"] = "mm"
        h["daq"].attrs["dt"] = 1 / FS
    body = '[signals.x_p]\nchannel = "/daq/data[2]"\nscale = 0.001\n'
    log = open_log(p, _map(tmp_path, body))
    np.testing.assert_array_equal(log.signals["x_p"].values, a[:, 2] * 0.001)
    assert log.signals["x_p"].sample_rate_hz == FS


def test_damaged_files_one_line_exit_2(tmp_path, cli):
    good = save_log(_log(), tmp_path / "run.rsp")
    data = good.read_bytes()
    cases = {
        "short.rsp": data[:300],
        "header.rsp": data[:600],
        "garbage.tdms": b"not a tdms file at all" * 10,
        "cut.h5": save_log(_log(), tmp_path / "x.h5").read_bytes()[:3000],
        "notrpc.drv": b"\x00" * 1024,
    }
    bad = bytearray(data)
    i = bad.index(b"DELTA_T")
    bad[i + 32 : i + 40] = b"0.0x1\x00\x00\x00"
    cases["delta.rsp"] = bytes(bad)
    expect = {
        "short.rsp": "shorter than an RPC III header",
        "header.rsp": "truncated in its RPC III header",
        "garbage.tdms": "not a TDMS file",
        "cut.h5": "not a readable HDF5 file",
        "notrpc.drv": "not an RPC III file",
        "delta.rsp": "DELTA_T = '0.0x1' is not a number",
    }
    for name, content in cases.items():
        p = tmp_path / name
        p.write_bytes(content)
        r = cli("info", p)
        assert r.code == 2, name
        lines = r.err.strip().splitlines()
        assert len(lines) == 1 and name in lines[0] and expect[name] in lines[0], r.err
        assert "Traceback" not in r.err


def test_truncated_data_gives_the_complete_part_and_says_so(tmp_path, capfd):
    log = _log()
    chans = [(k, s.values, s.unit) for k, s in log.signals.items()]
    data = write_rpc3(tmp_path / "run.rsp", chans, FS, pts_per_frame=64).read_bytes()
    cut = tmp_path / "cut.rsp"
    cut.write_bytes(data[: len(data) - 5000])  # 4 channels x 64 float32 = 1 kB a group
    back = open_log(cut)
    n = back.signals["f"].n
    head = len(data) - -(-N // 64) * 1024  # the header: the rest is 13 groups
    assert n == 64 * ((len(data) - 5000 - head) // 1024) and 0 < n < N
    np.testing.assert_array_equal(
        back.signals["f"].values, log.signals["f"].values[:n].astype(np.float32)
    )
    assert any(f"first {n} of {N} samples" in w for w in back.warnings)
    t = save_log(log, tmp_path / "run.tdms")
    cut = tmp_path / "cut.tdms"
    cut.write_bytes(t.read_bytes()[:-100])
    capfd.readouterr()
    back = open_log(cut)
    assert capfd.readouterr().err == ""  # npTDMS's messages are the log's warnings
    assert any("truncated: channel forcetune/x_st" in w for w in back.warnings)
    assert any("npTDMS" in w for w in back.warnings)
    assert back.signals["x_st"].n < N and back.signals["x_cmd"].n == N


@pytest.mark.parametrize("suffix", [".tim", ".tdms", ".h5"])
def test_suggest_map_places_the_channels_and_reads(tmp_path, cli, suffix):
    p, raw = _foreign_rpc(tmp_path, data_type="int16")
    if suffix != ".tim":  # the same channels in the other formats
        rpc = open_log(p, _map(tmp_path, FOREIGN_MAP))
        chans = {"Command": ("mm", raw["Command"]), "LVDT": ("mm", raw["LVDT"])}
        chans["Load"] = ("kN", rpc.signals["f"].values / 1e3)
        p = tmp_path / f"lab{suffix}"
        if suffix == ".tdms":
            from nptdms import ChannelObject, TdmsWriter

            with TdmsWriter(p) as w:
                w.write_segment([
                    ChannelObject("g", k, v, {"unit_string": u, "wf_increment": 1 / FS})
                    for k, (u, v) in chans.items()
                ])  # fmt: skip
        else:
            import h5py

            with h5py.File(p, "w") as h:
                for k, (u, v) in chans.items():
                    h[k] = v
                    h[k].attrs["unit"] = u
                    h[k].attrs["sample_rate_hz"] = FS
    out = tmp_path / "suggested.toml"
    r = cli("info", p, "--suggest-map", out)
    assert r.code == 0, r.err
    m = tomllib.loads(out.read_text())
    sig = m["signals"]
    assert {k: (v["channel"].strip("/").split("/")[-1], v["raw_unit"], v["scale"], v["unit"])
            for k, v in sig.items()} == {
        "x_cmd": ("Command", "mm", 0.001, "m"), "x_p": ("LVDT", "mm", 0.001, "m"),
        "f": ("Load", "kN", 1000.0, "N"),
    }  # fmt: skip
    log = open_log(p, out)
    assert log.signals["f"].sample_rate_hz == FS and log.warnings == []
    np.testing.assert_allclose(log.signals["x_p"].values, raw["LVDT"] * 1e-3, atol=2e-7)


def test_excite_writes_rpc3_drive_files_and_mcap(tmp_path, cli):
    stem = tmp_path / "exc"
    fast = ["--fs", "256", "--period", "2", "--band", "1", "20", "--starts", "2", "--periods", "1"]
    r = cli("excite", *fast, "--out", stem, "--format", "rpc", "--format", "rpc16",
            "--format", "mcap", "--json")  # fmt: skip
    assert r.code == 0, r.err
    files = r.json()["files"]
    assert [f.rsplit("/", 1)[-1] for f in files] == [
        "exc.json",
        "exc.drv",
        "exc.i16.drv",
        "exc.mcap",
    ]
    ms = load_excitation(f"{stem}.json")
    x = ms.signal()
    drv = open_log(f"{stem}.drv")
    assert np.array_equal(drv.signals["x_cmd"].values, x.astype(np.float32).astype(float))
    assert drv.signals["x_cmd"].sample_rate_hz == 256.0
    assert b"DRIVE" in (tmp_path / "exc.drv").read_bytes()[:4096]
    i16 = open_log(f"{stem}.i16.drv").signals["x_cmd"].values
    assert np.max(np.abs(i16 - x)) <= 0.5 * np.max(np.abs(x)) / INT_FULL_SCALE * (1 + 1e-9)
    mc = open_log(f"{stem}.mcap")
    assert mc.signals["x_cmd"].values.tobytes() == x.tobytes()
    assert json.loads(mc.attachments[EXCITATION_ATTACHMENT]) == json.loads(ms.to_json())
    assert mc.metadata["excitation_id"] == ms.id and mc.warnings == []
    r = cli("excite", *fast, "--out", stem, "--format", "rpc")
    assert r.code == 2 and "exists" in r.err  # nothing replaced without --force


def test_identify_on_exported_runs_gives_the_mcap_model(tmp_path, cli):
    from forcetune.excitation import write_excitation

    ms = design_multisine(
        sample_rate_hz=1024.0, period_s=2.0, band_hz=(1.0, 20.0), periods=2,
        transient_periods=1, phase_method="schroeder", peak=2e-3, fade_s=0.5,
    )  # fmt: skip
    write_excitation(ms, tmp_path / "exc", formats=())
    models = {}
    for fmt, suffix in (("mcap", ".mcap"), ("hdf5", ".h5"), ("rpc", ".rsp")):
        log = tmp_path / f"run{suffix}"
        r = cli("simulate", "--rig", "paper-case2", "-e", tmp_path / "exc.json", "--seed", "7",
                "--format", fmt, "--out", log)  # fmt: skip
        assert r.code == 0, r.err
        extra = ["--excitation", tmp_path / "exc.json"] if fmt == "rpc" else []
        r = cli("identify", log, *extra, "--out", tmp_path / f"model-{fmt}.json", "--json")
        assert r.code == 0, r.err
        d = r.json()
        models[fmt] = [d["structure"][k] for k in ("m_st", "c_st", "k_st")]
        models[fmt].append(d["compliance"]["k_lc"])
    assert models["hdf5"] == models["mcap"]  # float64 bit-identical: the same model
    # RPC III float32 (relative 6e-8 per sample, far below the 1 um / 1 N sensor noise)
    np.testing.assert_allclose(models["rpc"], models["mcap"], rtol=1e-5)


def test_run_metadata_is_checked_against_the_signals(tmp_path):
    log = _log()
    log.metadata["sample_rate_hz"] = "1000"
    back = open_log(save_log(log, tmp_path / "run.h5"))
    assert "sample_rate_hz" not in back.metadata and back.metadata["rig"] == "lab-1"
    assert any("run metadata sample_rate_hz = '1000'" in w for w in back.warnings)


def test_hdf5_checksums_refuse_a_damaged_value(tmp_path):
    log = _log()
    p = save_log(log, tmp_path / "run.h5")
    data = bytearray(p.read_bytes())
    i = data.find(log.signals["x_p"].values[500:501].tobytes())
    assert i > 0
    data[i + 2] ^= 0x08  # one bit of one value: still a valid float64
    (tmp_path / "bad.h5").write_bytes(bytes(data))
    with pytest.raises(InputError, match=r"dataset /signals/x_p cannot be read \(damaged"):
        open_log(tmp_path / "bad.h5")


@pytest.mark.parametrize("suffix", [".rsp", ".tdms"])
def test_crc_refuses_a_damaged_value_of_forcetune_files(tmp_path, suffix):
    log = _log()
    p = save_log(log, tmp_path / f"run{suffix}")
    data = bytearray(p.read_bytes())
    v = log.signals["x_p"].values[500:501]
    i = data.find((v.astype("<f4") if suffix == ".rsp" else v).tobytes())
    assert i > 0
    data[i + 1] ^= 0x04  # one bit of one value: still a valid number
    (tmp_path / f"bad{suffix}").write_bytes(bytes(data))
    with pytest.raises(InputError, match=r"x_p.* fails its CRC-32.*damaged"):
        open_log(tmp_path / f"bad{suffix}")
    # a foreign file without the CRC reads as it says (the format has no checksum)
    if suffix == ".rsp":
        text = bytes(data).replace(b"FORCETUNE_CRC32.CHAN_", b"OTHERTOOL_CRC32.CHAN_")
        (tmp_path / "foreign.rsp").write_bytes(text)
        back = open_log(tmp_path / "foreign.rsp")
        assert back.signals["x_p"].values[500] != np.float32(v[0])
