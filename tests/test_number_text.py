"""Text that becomes a number: one strict grammar (forcetune.number_text), and no file a
user gives (CSV, amplitude tables, model, coefficient and excitation files, event
payloads, run metadata) turns a string into a number any other way."""

from __future__ import annotations

import json

import numpy as np
import pytest

from forcetune.errors import InputError
from forcetune.number_text import is_number, parse_number, parse_numbers

NUMBERS = {
    "0": 0.0,
    "-0.25": -0.25,
    "+3.": 3.0,
    ".5": 0.5,
    "1e-3": 1e-3,
    "6.02E+23": 6.02e23,
    " 7 ": 7.0,
    "\t-1.5e2": -150.0,
    "00012": 12.0,
    "1e-400": 0.0,  # correctly rounded: underflow is a rounding, not a different number
}
NOT_NUMBERS = [
    "",
    " ",
    "1_000",
    "١",  # Arabic-Indic digit one
    "１",  # fullwidth digit one
    "nan",
    "NaN",
    "inf",
    "-Infinity",
    "1e999",  # beyond float64: not read as infinity
    "0x10",
    "1,000.5",
    "1.2.3",
    "--1",
    "+-1",
    "1e",
    "e5",
    ".",
    "1 2",
    "\u00a01",  # no-break space
    "1\r",
    "1\x0c",
    "½",
]


@pytest.mark.parametrize("text", list(NUMBERS))
def test_numbers_of_the_grammar(text):
    v = parse_number(text)
    assert v == NUMBERS[text] and np.signbit(v) == np.signbit(NUMBERS[text])
    assert is_number(text)


@pytest.mark.parametrize("text", NOT_NUMBERS)
def test_everything_else_is_not_a_number(text):
    assert not is_number(text)
    with pytest.raises(ValueError, match=r"not a number|out of the range"):
        parse_number(text, what="x")


def test_decimal_comma_only_where_declared():
    assert parse_number("-1,5e3", decimal=",") == -1500.0
    assert not is_number("1,5") and not is_number("1.5", decimal=",")
    with pytest.raises(ValueError):
        parse_number("1,5", decimal=";")


def test_cells_in_bulk_agree_with_one_at_a_time():
    rng = np.random.default_rng(0)
    cells = [
        repr(x) for x in (rng.standard_normal(500) * 10.0 ** rng.integers(-20, 20, 500)).tolist()
    ]
    v, missing, bad = parse_numbers(cells)  # the one-regex fast path
    assert np.array_equal(v, [float(c) for c in cells]) and not missing.any() and not bad.any()
    mixed = [*cells[:5], *NOT_NUMBERS, "NaN", "-9999", *NUMBERS]
    v, missing, bad = parse_numbers(mixed, missing=["", "NaN", "-9999"])
    for i, c in enumerate(mixed):
        if c.strip(" \t") in ("", "NaN", "-9999"):
            assert missing[i] and not bad[i] and np.isnan(v[i]), c
        elif is_number(c):
            assert v[i] == parse_number(c) and not missing[i] and not bad[i], c
        else:
            assert bad[i] and not missing[i] and np.isnan(v[i]), c


# -- files: a string where a number belongs is refused, never converted ---------------------


def test_json_files_refuse_numbers_written_as_strings(tmp_path):
    from synthetic import excitation

    from forcetune.compensator import c2_one
    from forcetune.compensator.coefficients import load_coefficients
    from forcetune.excitation.multisine import load_excitation

    ms = excitation(period_s=2.0, periods=2)
    d = json.loads(ms.to_json())
    for key, bad in (
        ("amplitudes", [str(a) for a in d["amplitudes"]]),
        ("lines", [1.5] * len(d["lines"])),
    ):
        p = tmp_path / f"exc-{key}.json"
        p.write_text(json.dumps({**d, key: bad}))
        with pytest.raises(InputError, match=key) as exc:
            load_excitation(p)
        assert "\n" not in str(exc.value)
    c = json.loads(c2_one(19440.0, 1024.0).to_json())
    for edit, what in (
        (lambda c: c["G_r"].__setitem__("num", ["5.144e-05"]), "num"),
        (lambda c: c.__setitem__("sample_rate_hz", "1024"), "sample_rate_hz"),
        (lambda c: c["delay"].__setitem__("order", "3"), "order"),
        (lambda c: c.__setitem__("sample_rate_hz", float("nan")), "sample_rate_hz"),
    ):
        bad = json.loads(json.dumps(c))
        edit(bad)
        p = tmp_path / "coeffs.json"
        p.write_text(json.dumps(bad))
        with pytest.raises(InputError, match=what):
            load_coefficients(p)


def test_model_file_refuses_numbers_written_as_strings(tmp_path):
    from synthetic import PaperRig, excitation, synthetic_log

    from forcetune.pipeline.identify import identify
    from forcetune.sysid.model import load_model

    ms = excitation(period_s=2.0, periods=3)
    path = tmp_path / "model.json"
    identify([synthetic_log(PaperRig(zeta_st=0.17), ms, 1)], dynamic=False, out=path)
    good = json.loads(path.read_text())
    assert load_model(path).structure.m_st == good["structure"]["m_st"]
    for edit, what in (
        (lambda d: d["structure"]["covariance"][0].__setitem__(0, "1e-3"), "covariance"),
        (lambda d: d["covariance"]["matrix"][1].__setitem__(1, "0.0"), "matrix"),
        (
            lambda d: d["frf"]["inner_loop"].__setitem__(
                "re", ["1"] * len(d["frf"]["inner_loop"]["re"])
            ),
            "re",
        ),
        (lambda d: d["structure"].__setitem__("band_hz", ["0.5", "20"]), "band_hz"),
        (lambda d: d["frf"]["structure"].__setitem__("periods", 2.5), "periods"),
    ):
        bad = json.loads(path.read_text())
        edit(bad)
        p = tmp_path / "bad-model.json"
        p.write_text(json.dumps(bad))
        with pytest.raises(InputError, match=what) as exc:
            load_model(p)
        assert "\n" not in str(exc.value)


def test_amplitude_table_is_read_by_the_grammar(tmp_path):
    from forcetune.excitation.spectrum import load_amplitudes

    p = tmp_path / "amps.txt"
    p.write_text("frequency_hz, amplitude\n0.5, 1.0\n1.0, 0.5\n")
    assert np.array_equal(load_amplitudes(p), [[0.5, 1.0], [1.0, 0.5]])
    for bad in ("1_0", "١", "nan", "0x1"):
        p.write_text(f"frequency_hz, amplitude\n0.5, 1.0\n1.0, {bad}\n")
        with pytest.raises(InputError, match="line 3"):
            load_amplitudes(p)


def test_event_payloads_are_not_converted():
    from forcetune.logs import Event

    ok = {"time_ns": 5, "kind": "stroke", "message": "m", "value": 0.05, "limit": 0.05}
    assert Event.from_dict(ok) == Event(5, "stroke", "m", None, 0.05, 0.05)
    for key, bad in (
        ("time_ns", "5"),
        ("time_ns", 5.5),
        ("time_ns", True),
        ("value", "0.05"),
        ("kind", 3),
    ):
        with pytest.raises(ValueError, match=key):
            Event.from_dict({**ok, key: bad})
