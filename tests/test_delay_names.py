"""One name per delay (issue 23 item 10), the same in identify's output and --json, the
model file, tune's printed line (``test_cli_tune.py``) and the report (``test_report.py``);
each printed with what it is.  Small inputs (:func:`conftest.small_run`)."""

from __future__ import annotations

import json

import pytest

from forcetune.sysid import delay_names as dn
from forcetune.sysid.model import IdentifiedModel, load_model


def test_the_model_file_names_its_delays(small_run):
    d = json.loads((small_run / "model.json").read_text())
    m = load_model(small_run / "model.json")
    delays = d["delays"]
    assert list(delays) == [
        "phase_slope_fit", "transport", "low_frequency", "actuator_loop", "command_path"
    ]  # fmt: skip
    assert delays["actuator_loop"]["value_s"] == m.actuator.params["loop_delay_s"]
    assert delays["phase_slope_fit"]["value_s"] == m.inner_loop.tau_s
    assert delays["transport"]["value_s"] == m.inner_loop_dynamic.tau_s
    assert delays["low_frequency"]["value_s"] == m.inner_loop_dynamic.params["low_frequency_delay_s"]
    for key, entry in delays.items():
        name = next(n for n in dn.DELAY_NAMES if n.key == key)
        assert entry["name"] == name.name and entry["meaning"] == name.meaning
    # the three differ: a pure-delay fit, the model's transport delay, its group delay at 0 Hz
    values = [e["value_s"] for e in delays.values()][:3]
    assert values[1] < values[2] < values[0]
    # an older file without the section reads the same (the section is derived)
    d.pop("delays")
    assert IdentifiedModel.from_dict(d).delays() == m.delays()


def test_identify_prints_each_delay_by_its_name_with_what_it_is(cli, small_run, tmp_path):
    r = cli("identify", small_run / "run.mcap", "--out", tmp_path / "m.json")
    assert r.code == 0, r.err
    for name in (dn.PHASE_SLOPE_FIT, dn.TRANSPORT, dn.LOW_FREQUENCY):
        assert f"inner loop: {name.name}" in r.out and f"{name.name}: {name.meaning}" in r.out
    assert "delay-rational  " not in r.out and "inner loop: tau " not in r.out
    r = cli("identify", small_run / "run.mcap", "--out", tmp_path / "j.json", "--json")
    assert r.code == 0, r.err
    assert r.json()["delays"]["transport"]["name"] == "transport delay of the model"


@pytest.mark.parametrize("delay", dn.DELAY_NAMES, ids=[d.key for d in dn.DELAY_NAMES])
def test_every_name_is_one_phrase_with_its_meaning(delay):
    text = delay.describe(6.22e-3, 1e-6)
    assert text.startswith(f"{delay.name} 6.2200 +- 0.0010 ms (") and delay.meaning in text
    assert sum(d.name == delay.name for d in dn.DELAY_NAMES) == 1
