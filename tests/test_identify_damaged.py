"""``identify`` on truncated logs: a refusal, or the intact log's model -- never a wrong one.

A simulated position run of the paper rig (case 1: the lightly damped structure, whose
start-up transient makes a period taken for another visible) is written as forcetune's
native MCAP (small chunks, so a cut leaves some of them) and as a controller CSV export
read through a channel map, then cut at random bytes.  Whatever ``open_log`` and
``identify`` make of what is left must be a one-line refusal (InputError) or a model whose
``tau_s, m_st, c_st, k_st, k_lc`` are each within 3 of its own standard deviations of the
intact log's model.

CI draws a handful of cuts per kind (native bytes, CSV lines, CSV bytes; plus fixed ones,
among them the issue's ``head -n 34001``); ``FORCETUNE_DAMAGE_EXAMPLES=N`` draws N per
kind, and ``benchmarks/identify_truncated.py`` runs many more and prints the distribution.
"""

from __future__ import annotations

import os

import damage
import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from forcetune.errors import InputError
from forcetune.excitation import design_multisine
from forcetune.logs import open_log, write_log
from forcetune.pipeline.identify import identify
from forcetune.rig import load_rig
from forcetune.simulator import simulate

EXAMPLES = int(os.environ.get("FORCETUNE_DAMAGE_EXAMPLES", "4"))
N_SIGMA = 3.0
PARAMETERS = ("tau_s", "m_st", "c_st", "k_st", "k_lc")


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """The intact logs (native and CSV), their excitation and their models."""
    d = tmp_path_factory.mktemp("damaged")
    ms = design_multisine(
        period_s=8.0, band_hz=(0.5, 20.0), periods=4, fade_s=2.0, phase_method="schroeder"
    )
    log = simulate(load_rig("paper-case1"), ms, seed=3).log
    native = write_log(log, d / "run.mcap", chunk_size=1 << 16).read_bytes()
    (d / "map.toml").write_text(damage.CONTROLLER_MAP)
    data = {"mcap": native, "csv": damage.controller_csv(log)}
    intact = {}
    for fmt, blob in data.items():
        path = d / f"intact.{fmt}"
        path.write_bytes(blob)
        intact[fmt] = damage.parameter_arrays(
            identify(_read(path, d), excitation=ms, dynamic=False).model
        )
    return {"dir": d, "excitation": ms, "data": data, "intact": intact}


def _read(path, d):
    return [open_log(path, d / "map.toml" if path.suffix == ".csv" else None)]


def _check_cut(run, tmp_path, fmt: str, keep: int) -> str:
    """Cut the ``fmt`` log to its first ``keep`` bytes; 'refused' or 'model'."""
    path = tmp_path / f"cut.{fmt}"
    path.write_bytes(run["data"][fmt][:keep])
    try:
        model = identify(_read(path, run["dir"]), excitation=run["excitation"], dynamic=False)
    except InputError as exc:
        text = str(exc)
        assert "\n" not in text and text, text
        return "refused"
    p, s = damage.parameter_arrays(model.model)
    p0, _ = run["intact"][fmt]
    z = (p - p0) / s
    worst = int(np.argmax(np.abs(z)))
    assert np.all(np.abs(z) <= N_SIGMA), (
        f"{fmt} cut at {keep} of {len(run['data'][fmt])} bytes: {PARAMETERS[worst]} is"
        f" {z[worst]:+.2f} std from the intact log's model"
        f" (periods {model.model.provenance['periods']})"
    )
    return "model"


def test_fixed_cuts_give_the_intact_model_or_a_refusal(run, tmp_path):
    csv = run["data"]["csv"]
    head_34001 = len(b"\n".join(csv.split(b"\n")[:34001])) + 1  # `head -n 34001 log.csv`
    assert _check_cut(run, tmp_path, "csv", head_34001) == "model"  # 3 whole periods
    assert _check_cut(run, tmp_path, "csv", len(csv) // 2) == "refused"  # 21 s: 1 period
    native = run["data"]["mcap"]
    assert _check_cut(run, tmp_path, "mcap", int(0.8 * len(native))) == "model"
    assert _check_cut(run, tmp_path, "mcap", 300) == "refused"


@settings(
    max_examples=EXAMPLES,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
@given(where=st.floats(0.0, 1.0))
@example(where=0.999)
@example(where=0.7)
@pytest.mark.parametrize("cut", ["mcap", "csv-lines", "csv-bytes"])
def test_a_truncated_log_gives_the_intact_model_or_a_refusal(run, tmp_path, cut, where):
    """A cut anywhere in the native log; in the CSV after a whole line (``head -n``) or at
    any byte (the reader refuses a row cut short of its columns)."""
    fmt = cut.split("-")[0]
    data = run["data"][fmt]
    keep = int(where * len(data))
    if cut == "csv-lines":
        keep = data.rfind(b"\n", 0, keep) + 1
    _check_cut(run, tmp_path, fmt, keep)
