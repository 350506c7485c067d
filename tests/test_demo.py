"""`forcetune demo`: the whole chain on a bundled rig, its summary, artefacts and overwrites."""

from __future__ import annotations

import contextlib
import io
import json
import os

import pytest

from forcetune.cli import main
from forcetune.compensator.coefficients import FORMAT, FORMAT_FORCE_FEEDBACK
from forcetune.excitation import load_excitation
from forcetune.logs import read_log
from forcetune.pipeline.demo import SETTLED_TRANSIENT_PERIODS, start_up_transient
from forcetune.sysid.model import load_model


@pytest.fixture(scope="module")
def case2(tmp_path_factory):
    """One demo run of paper-case2 without the report (the report has its own tests),
    through the command line with --json: its summary is stdout's one JSON document."""
    out = tmp_path_factory.mktemp("demo")
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        try:
            main(["demo", "--rig", "paper-case2", "--out", str(out), "--no-report", "--json"])
        except SystemExit as exc:
            code = exc.code
    return json.loads(buf.getvalue()), out, code


def test_demo_identifies_the_rig_and_passes_the_case2_target(case2):
    s, _, code = case2
    assert code == 0
    assert s["pass"] and s["spec"] == {"magnitude": 0.01, "phase_deg": 2.0}
    # Issue 5's accuracy targets (m, k 0.3 %, k_lc 0.5 %, zeta 2 % for case 2).
    p = s["parameters"]
    for name, tol in (("m_st", 3e-3), ("k_st", 3e-3), ("k_lc", 5e-3), ("zeta", 0.02)):
        assert abs(p[name]["error"]) < tol, name
    # The identified delay is the pure-delay fit of the simulator's own inner loop.
    assert abs(p["tau_s"]["identified"] - p["tau_s"]["true"]) < 5 * p["tau_s"]["std"] + 2e-6
    ft = s["force_tracking"]
    assert 0.99 <= ft["compensated"]["magnitude_min"] and ft["compensated"]["magnitude_max"] <= 1.01
    # C2 = 1 drops at the structure's resonance as physics.md predicts (0.82 continuous,
    # 0.807 on the discrete rig with its 0.37 ms of extra hold delay).
    assert ft["baseline_at_hz"] == pytest.approx(3.0, abs=0.2)
    assert 0.78 < ft["baseline"]["magnitude_min"] < 0.83 and not ft["baseline"]["pass"]
    # Compensation removes most of what the delay cannot explain.
    assert ft["compensated"]["nrms_error_aligned"] < 0.5 * ft["baseline"]["nrms_error_aligned"]
    files = s["files"]
    assert load_model(files["model"]).structure.m_st == pytest.approx(77.1, rel=3e-3)
    # The file tune wrote is the design's: version 2 (G_f) with force feedback, else 1; the
    # design keeps the drifted rigs within the robust spec (issue 20's 95 % rule).
    coeffs = json.loads(open(files["coefficients"]).read())
    tuned = s["tune"]
    assert coeffs["format"] == tuned["format"] == (
        FORMAT_FORCE_FEEDBACK if tuned["force_feedback"] else FORMAT
    )
    assert ("G_f" in coeffs) == tuned["force_feedback"]
    assert tuned["robust_fraction"] <= 1.0 and tuned["within_robust_spec_fraction"] >= 0.95
    assert read_log(files["verify_force-multisine"]).mode == "force"
    assert "report" not in files
    assert set(s["steps_s"]) == {"excite", "simulate", "identify", "tune", "verify"}
    # Every artefact is listed (issue 15), and the demo's own excitation has settled the
    # structure before its measured periods: identify does not warn of a transient.
    assert files["excitation_csv"].endswith("excitation.csv") and os.path.isfile(files["excitation_csv"])
    # A first run whose identification shows a start-up transient is excited again with
    # more transient periods (and the notes say so); the model kept shows none.
    periods = load_excitation(files["excitation"]).transient_periods
    assert periods in (1, SETTLED_TRANSIENT_PERIODS)
    assert len(s["notes"]) == (periods != 1) and all("excited again" in n for n in s["notes"])
    assert start_up_transient(load_model(files["model"])) is None
    assert not [w for w in s["warnings"] if "start-up transient" in w]
    # The effective-force step played the bundled record (the lag test below leaves it out).
    assert s["force_history"] is not None and s["force_history"]["runs"]


def test_demo_refuses_to_replace_artefacts_without_force(cli, case2):
    _, out, _ = case2
    before = (out / "coeffs.json").read_bytes()
    r = cli("demo", "--rig", "paper-case2", "--out", out, "--no-report")
    assert r.code == 2 and "already exists" in r.err and len(r.err.strip().splitlines()) == 1
    assert (out / "coeffs.json").read_bytes() == before


def test_demo_cli_json_and_bad_rig(cli, tmp_path):
    r = cli("demo", "--rig", "no-such-rig", "--out", tmp_path / "d", "--json")
    assert r.code == 2 and "no-such-rig" in r.err
    assert not (tmp_path / "d").exists()
