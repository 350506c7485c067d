"""The bundled foreign-logger example, end to end (issue 23 items 8 and 9).

``data/rig-controller.csv`` is a multisine test exported by a rig controller logging at
1000 Hz (mm, kN, tension positive), with the excitation that was played and the lab's
rig file; README step 4 on it: ``info --suggest-map``, the user's one edit (the force's
sign, which no column name states), ``identify``, ``tune``.
"""

from __future__ import annotations

import importlib.util
import json
import tomllib
from pathlib import Path

import numpy as np
import pytest

from forcetune.excitation import load_excitation
from forcetune.logs.channel_map import load_channel_map, parse_channel_map
from forcetune.rig import load_rig

DATA = Path(__file__).resolve().parents[1] / "data"
CSV = DATA / "rig-controller.csv"
EXCITATION = DATA / "rig-controller-excitation.json"
RIG = DATA / "rig-controller-rig.toml"


def _maker():
    spec = importlib.util.spec_from_file_location("make_rig_controller", DATA / "make_rig_controller.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _csv_values(text: str) -> np.ndarray:
    return np.array([[float(v) for v in line.split(";")] for line in text.splitlines()[2:]])


def test_the_shipped_files_are_what_their_script_makes():
    maker = _maker()
    made = maker.make()
    for name in ("rig-controller-rig.toml", "rig-controller-map.toml"):
        assert (DATA / name).read_text(encoding="utf-8") == made[name], name
    # The crest-factor search may end on a neighbouring design with another numpy or CPU
    # (the maker's docstring): the same lines, rate and periods, a crest factor within 1e-3.
    shipped = load_excitation(EXCITATION)
    designed = json.loads(made["rig-controller-excitation.json"])
    assert shipped.sample_rate_hz == designed["sample_rate_hz"] == 1000.0
    assert shipped.lines.tolist() == designed["lines"]
    assert (shipped.periods, shipped.transient_periods) == (designed["periods"], 3)
    assert abs(shipped.crest_factor / designed["crest_factor"] - 1) < 1e-3
    # The log is the simulation of the shipped excitation, to the CSV's last printed digit
    # (one unit of it where the rounding falls the other way).
    again = maker.make(played=shipped)
    text = CSV.read_text(encoding="utf-8")
    assert text.splitlines()[:2] == again["rig-controller.csv"].splitlines()[:2]
    a, b = _csv_values(text), _csv_values(again["rig-controller.csv"])
    assert a.shape == b.shape
    last_digit = np.array([1e-3, 1e-4, 1e-4, 1e-4, 1e-5])  # s, mm, mm, mm, kN
    assert np.all(np.abs(a - b) <= 1.01 * last_digit)
    assert CSV.stat().st_size < 400_000  # a few hundred kB
    assert load_rig(RIG).controller.outer_rate_hz == 1000.0


def _signal_table(m) -> dict:
    return {k: (s.column, s.scale, s.offset, s.unit) for k, s in m.signals.items()}


def test_readme_step_4_suggest_edit_identify_tune(cli, tmp_path):
    # 1. info --suggest-map places every column by its name and unit suffix, in CSV keys
    r = cli("info", CSV, "--suggest-map", tmp_path / "map.toml")
    assert r.code == 0, r.err
    text = (tmp_path / "map.toml").read_text()
    assert "topic" not in text.replace("# ", "") and "field =" not in text
    starter = parse_channel_map(tomllib.loads(text), "map.toml")  # valid as written
    assert _signal_table(starter) == {
        "x_cmd": ("cmd_mm", 0.001, 0.0, "m"),
        "x_p": ("piston_mm", 0.001, 0.0, "m"),
        "x_st": ("struct_mm", 0.001, 0.0, "m"),
        "f": ("force_kN", 1000.0, 0.0, "N"),
    }
    # 2. as written, identify finds the rig unphysical and names the map line to check
    args = ("--excitation", EXCITATION, "--out", tmp_path / "model.json")
    r = cli("identify", CSV, "--map", tmp_path / "map.toml", *args)
    assert r.code == 2 and "would be if the sign of f is flipped" in r.err, r.err
    line = r.err.split("map.toml line ")[1].split(":")[0]
    assert text.splitlines()[int(line) - 1].startswith("scale = 1000.0")
    # 3. the one edit: the load cell logs tension positive
    edited = text.replace("scale = 1000.0", "scale = -1000.0")
    (tmp_path / "map.toml").write_text(edited)
    shipped = load_channel_map(DATA / "rig-controller-map.toml")
    assert _signal_table(load_channel_map(tmp_path / "map.toml")) == _signal_table(shipped)
    # 4. identify: the lab's rig (paper-case2) within a few tenths of a percent, no warning
    r = cli("identify", CSV, "--map", tmp_path / "map.toml", *args, "--json")
    assert r.code == 0, r.err
    m = r.json()
    rig = load_rig(RIG)
    true = {"m_st": rig.structure.m_st, "k_st": rig.structure.k_st,
            "zeta": rig.structure.zeta}  # fmt: skip
    for key, value in true.items():
        assert m["structure"][key] == pytest.approx(value, rel=5e-3), key
    assert m["compliance"]["k_lc"] == pytest.approx(rig.compliance.k_lc, rel=5e-3)
    assert m["provenance"]["sample_rate_hz"] == pytest.approx(1000.0)
    assert m["quality"]["warnings"] == []
    # 5. tune for the lab's rig at its 1000 Hz
    r = cli("tune", tmp_path / "model.json", "--rig", RIG, "--mc", "0",
            "--out", tmp_path / "coeffs.json", "--json")  # fmt: skip
    assert r.code == 0, r.err
    assert r.json()["sample_rate_hz"] == 1000.0 and (tmp_path / "coeffs.json").is_file()


@pytest.mark.parametrize(
    "name, signal",
    [
        ("cmd_mm", "x_cmd"), ("piston_mm", "x_p"), ("struct_mm", "x_st"), ("force_kN", "f"),
        ("LVDT_in", "x_p"), ("load_lbf", "f"), ("Load Cell", "f"), ("force_cmd_kN", "f_des"),
        ("valve_cmd_V", "u"), ("pressure_bar", "dp"), ("time_s", None), ("piston_kN", None),
    ],
)  # fmt: skip
def test_the_map_guesser_places_by_name_and_unit(name, signal):
    from forcetune.logs.suggest import _guess

    assert _guess(name) == signal


def _ms_variant(path: Path) -> Path:
    """The bundled CSV as another exporter writes it: a sample counter first, then the
    time in milliseconds in a column named with its unit in brackets."""
    lines = CSV.read_text().splitlines()
    head = [ln for ln in lines if ln.startswith("#")]
    rows = [ln.split(";") for ln in lines[len(head) + 1 :]]
    out = [*head, "sample;Time [ms];cmd_mm;piston_mm;struct_mm;force_kN"]
    out += [";".join([str(i), f"{1e3 * float(r[0]):.3f}", *r[1:]]) for i, r in enumerate(rows)]
    path.write_text("\n".join(out) + "\n")
    return path


def test_suggest_map_takes_a_time_column_named_with_its_unit_in_brackets(cli, tmp_path):
    """Issue 23 item 9 (outside pass): "Time [ms]" was not seen as the time column."""
    from forcetune.logs import open_log

    csv = _ms_variant(tmp_path / "ms.csv")
    r = cli("info", csv, "--suggest-map", tmp_path / "map.toml", "--json")
    assert r.code == 0, r.err
    s = r.json()
    assert s["time_column"] == "Time [ms]" and s["topics"][0]["rate_hz"] == pytest.approx(1000)
    m = tomllib.loads((tmp_path / "map.toml").read_text())
    assert m["time"] == {"source": "Time [ms]", "unit": "ms"}
    assert "x_cmd" in m["signals"] and "sample" not in str(m["signals"])
    log = open_log(csv, tmp_path / "map.toml")
    assert log.signals["x_p"].sample_rate_hz == pytest.approx(1000.0)


def test_info_on_a_csv_names_columns_not_topics(cli, tmp_path):
    """Issue 23 item 9 (outside pass): `info` on a CSV headed its sources "topic"."""
    r = cli("info", CSV, "--map", DATA / "rig-controller-map.toml")
    assert r.code == 0, r.err
    header = next(ln for ln in r.out.splitlines() if ln.startswith("signal "))
    assert header.split()[:2] == ["signal", "column"], header
    r = cli("info", CSV, "--suggest-map")
    first, header = r.out.splitlines()[:2]
    assert "messages" not in first and "schema" not in first and " rows " in first, first
    assert header.split()[0] == "column", header


def test_a_report_of_the_csv_names_its_format_and_the_rig_given_to_identify(cli, tmp_path):
    """Issue 23 item 12 (outside pass): "logs: rig-controller.csv (?)", rig "-" and the
    model's provenance rig null although identify was given --rig."""
    shipped = DATA / "rig-controller-map.toml"
    model = tmp_path / "model.json"
    r = cli("identify", CSV, "--map", shipped, "--excitation", EXCITATION, "--rig", RIG,
            "--out", model, "--json")  # fmt: skip
    assert r.code == 0, r.err
    prov = r.json()["provenance"]
    assert prov["rig"] == load_rig(RIG).name
    assert prov["rig_source"] == f"given to identify: --rig {RIG}"
    r = cli("report", CSV, "--map", shipped, "--model", model, "--out", tmp_path / "r.html")
    assert r.code == 0, r.err
    page = (tmp_path / "r.html").read_text()
    assert "<td>rig-controller.csv (CSV)</td>" in page and "(?)" not in page
    assert f"<th>rig</th><td>{load_rig(RIG).name} (given to identify: --rig {RIG})</td>" in page
