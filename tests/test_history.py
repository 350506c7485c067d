"""Force histories in: strict numbers, file formats, bad records, conditioning, the bundled record."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from forcetune.errors import InputError
from forcetune.history import BUNDLED, ColumnMap, load_history, read_record
from forcetune.history.conditioning import remove_baseline, resample, taper
from forcetune.history.kanai_tajimi import KanaiTajimi, bundled_record_text
from forcetune.history.numbers import parse_number
from forcetune.history.peer import format_at2, parse_at2
from forcetune.history.units import STANDARD_GRAVITY

DATA = Path(__file__).resolve().parent.parent / "data"


@pytest.mark.parametrize("text, value", [("1.5", 1.5), ("-.5e3", -500.0), (" 2 ", 2.0),
                                         ("+3.", 3.0), ("1E-2", 0.01)])  # fmt: skip
def test_numbers_accepted(text, value):
    assert parse_number(text, "x") == value


@pytest.mark.parametrize(
    "text", ["1_000", "\u0661\u0662", "nan", "inf", "1e999", "1,5", "0x10", "", "1 0", "\u00a01"]
)
def test_numbers_refused(text):
    # float() takes the first five; none of them is a number in a record.
    with pytest.raises(InputError, match=r"^where: .* (not a number|out of the range)"):
        parse_number(text, "where")


def _csv(path: Path, header: str, rows) -> Path:
    path.write_text(header + "\n" + "\n".join(",".join(str(c) for c in r) for r in rows) + "\n")
    return path


def test_csv_force_history_units_and_columns(tmp_path):
    t = np.arange(200) / 100.0
    f = np.sin(2 * np.pi * t)
    rec = read_record(_csv(tmp_path / "a.csv", "time_s,f_des_N", zip(t, f, strict=True)))
    assert rec.sample_rate_hz == pytest.approx(100.0, rel=1e-12)
    assert np.allclose(rec.values, f)
    rec = read_record(_csv(tmp_path / "b.csv", "t_ms,F (kN),other", zip(1e3 * t, f, f, strict=True)),
                      columns=ColumnMap(time="t_ms", value="F (kN)", time_unit="ms"))  # fmt: skip
    assert np.allclose(rec.values, 1e3 * f) and rec.sample_rate_hz == pytest.approx(100.0)
    # no header: two columns of time and value, the unit given
    path = tmp_path / "c.txt"
    path.write_text("\n".join(f"{a} {b}" for a, b in zip(t, f, strict=True)))
    rec = read_record(path, "ground-motion", ColumnMap(value_unit="g"))
    assert rec.quantity == "acceleration" and np.allclose(rec.values, STANDARD_GRAVITY * f)


@pytest.mark.parametrize(
    "rows, message",
    [
        (
            [(0, 1), (0.01, "1_000"), (0.02, 3)],
            r"line 3, column 'f_des_N': '1_000' is not a number",
        ),
        ([(0, 1), (0.01, ""), (0.02, 3)], r"line 3: no value in column 'f_des_N'.*gaps"),
        ([(0, 1), (0.02, 2), (0.01, 3)], r"line 4: time goes back"),
        ([(0, 1), (0.01, 2), (0.01, 3)], r"line 4: time repeats"),
        (
            [(0, 1), (0.01, 2), (0.02, 2), (0.05, 3), (0.06, 3)],
            r"line 5: a gap of 0.03 s .*2 sample",
        ),
        ([(0, 1), (0.01, 2), (0.0135, 2), (0.0235, 3), (0.0335, 3)], r"not uniformly sampled"),
    ],
)
def test_bad_csv_records_are_one_line(tmp_path, rows, message):
    with pytest.raises(InputError, match=message) as exc:
        read_record(_csv(tmp_path / "r.csv", "time_s,f_des_N", rows))
    assert "\n" not in str(exc.value)


def test_acceleration_needs_its_unit(tmp_path):
    path = _csv(tmp_path / "g.csv", "time_s,a_g", [(0, 0.1), (0.01, 0.2)])
    with pytest.raises(InputError, match="unit of column 'a_g' is not stated"):
        read_record(path, "ground-motion")  # "a_g" is the ground acceleration, not a value in g


def test_npz_and_mat(tmp_path):
    from scipy.io import savemat

    x = np.linspace(0, 1, 50)
    np.savez(tmp_path / "a.npz", time_s=np.arange(50) / 200.0, f_des=x, sample_rate_hz=200.0)
    rec = read_record(tmp_path / "a.npz")
    assert rec.sample_rate_hz == pytest.approx(200.0) and np.allclose(rec.values, x)
    savemat(tmp_path / "b.mat", {"f_des_kN": x[:, None], "sample_rate_hz": 100.0})
    rec = read_record(tmp_path / "b.mat")
    assert rec.sample_rate_hz == 100.0 and np.allclose(rec.values, 1e3 * x)
    np.savez(tmp_path / "c.npz", time_s=np.arange(50) / 200.0, f_des=x, sample_rate_hz=100.0)
    with pytest.raises(InputError, match="rate mismatch"):
        read_record(tmp_path / "c.npz")


def test_at2_round_trip_and_damage(tmp_path):
    a = np.sin(np.arange(23) / 3.0) * 0.1
    text = format_at2(a, 0.01, "TEST EVENT")
    g, dt, header = parse_at2(text, "t.AT2")
    assert dt == 0.01 and header["event"] == "TEST EVENT"
    assert np.max(np.abs(g - a)) <= 0.5e-7 * np.max(np.abs(a))  # 8 significant digits (E15.7)
    old = text.replace("NPTS=      23, DT= 0.01 SEC", "   23    0.0100    NPTS, DT")
    assert np.array_equal(parse_at2(old, "old.AT2")[0], g)
    lines = text.splitlines()
    with pytest.raises(InputError, match=r"20 value\(s\).*NPTS = 23.*truncated"):
        parse_at2("\n".join(lines[:-1]), "t.AT2")
    with pytest.raises(InputError, match=r"line 5: '1_0E-3' is not a number"):
        parse_at2(text.replace(lines[4].split()[0], "1_0E-3", 1), "t.AT2")
    with pytest.raises(InputError, match="units of g"):
        parse_at2(text.replace("UNITS OF G", "UNITS OF CM/S/S"), "t.AT2")
    path = tmp_path / "r.AT2"
    path.write_bytes(text.replace("TEST", "T\u00c9ST").encode("utf-8"))
    with pytest.raises(InputError, match="not ASCII"):
        read_record(path)


def test_conditioning_steps():
    fs = 200.0
    t = np.arange(4000) / fs
    band_limited = np.sin(2 * np.pi * 3.1 * t) * np.exp(-(((t - 10) / 3) ** 2))
    up, step = resample(band_limited, fs, 1024.0)
    t2 = np.arange(up.size) / 1024.0
    # band-limited interpolation is exact but for the record's value at its ends (e^-11)
    assert up.size == 20480 and "128/25" in step.description
    assert (
        np.max(np.abs(up - np.sin(2 * np.pi * 3.1 * t2) * np.exp(-(((t2 - 10) / 3) ** 2)))) < 1e-5
    )
    ramp = 0.3 + 0.02 * t
    out, step = remove_baseline(band_limited + ramp, fs, "linear", "m/s^2")
    assert np.allclose(step.params["coefficients"], [0.3, 0.02], atol=2e-3)
    assert np.max(np.abs(out - band_limited)) < 2e-3
    tapered, step = taper(np.ones(1000), fs, 0.5)
    assert tapered[0] == 0 and tapered[-1] == 0 and tapered[500] == 1
    assert abs(tapered[1] - tapered[0]) < 1e-3  # zero slope at the ends
    with pytest.raises(InputError, match="longer than half"):
        taper(np.ones(100), fs, 0.5)


def test_ground_motion_effective_force_and_rate(tmp_path):
    t = np.arange(400) / 200.0
    a = 0.1 * np.sin(2 * np.pi * 2 * t) * np.sin(np.pi * t / 2) ** 2
    path = _csv(tmp_path / "gm.csv", "time_s,accel [g]", zip(t, a, strict=True))
    h = load_history(path, 200.0, kind="ground-motion", mass_kg=50.0, baseline="none", taper_s=0)
    assert np.allclose(h.f_des, -50.0 * STANDARD_GRAVITY * a)
    assert h.peak_ground_acceleration == pytest.approx(STANDARD_GRAVITY * np.max(np.abs(a)))
    with pytest.raises(InputError, match="needs the mass"):
        load_history(path, 200.0, kind="ground-motion")
    with pytest.raises(
        InputError, match=r"200 Hz but the rig's outer rate is 1024 Hz \(a rate mismatch"
    ):
        load_history(path, 1024.0, kind="ground-motion", mass_kg=50.0, resample_to_rate=False)
    h = load_history(path, 1024.0, kind="ground-motion", mass_kg=50.0)
    assert [s.name for s in h.steps] == ["baseline", "resample", "taper", "effective_force"]
    assert h.n == 2048 and h.summary()["conditioning"][1]["to_hz"] == 1024.0


def test_bundled_record_is_the_generator_output():
    g, dt, header = parse_at2((DATA / "kanai-tajimi.AT2").read_text(encoding="ascii"), "data")
    expected = BUNDLED.generate()
    assert dt == BUNDLED.dt_s and g.size == BUNDLED.samples
    assert np.max(np.abs(g - expected)) <= 1e-7 * BUNDLED.pga_g  # the file's 8 digits
    assert (DATA / "kanai-tajimi.AT2").read_text(encoding="ascii") == bundled_record_text()
    assert np.max(np.abs(g)) == pytest.approx(0.35, rel=1e-6)
    assert "SYNTHETIC" in header["event"] and "seed 7" in header["event"]


def test_kanai_tajimi_spectrum_and_seed():
    kt = KanaiTajimi(duration_s=200.0, strong_end_s=200.0, rise_s=1.0, seed=3)
    a = kt.generate()
    assert np.array_equal(
        a, KanaiTajimi(duration_s=200.0, strong_end_s=200.0, rise_s=1.0, seed=3).generate()
    )
    # The stationary record's periodogram, averaged over 1 Hz bands, follows the model's
    # spectrum: 400 DFT lines per band give a relative scatter of 1/sqrt(200) = 7 %.
    spec = np.abs(np.fft.rfft(a)) ** 2
    f = np.fft.rfftfreq(a.size, kt.dt_s)
    edges = np.arange(1.0, 14.0)
    ratio = []
    for lo in edges:
        sel = (f >= lo) & (f < lo + 1)
        ratio.append(np.mean(spec[sel]) / np.mean(kt.spectrum(f[sel])))
    ratio = np.array(ratio) / np.median(ratio)
    assert np.all(np.abs(ratio - 1) < 0.25)
