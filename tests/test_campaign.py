"""forcetune campaign: the directory, runs cached by their log's SHA-256, drift flags at the
right run, predicted tracking, the table, bad input, the executors.

The campaign is tests/campaignsynth.py's ``SMALL`` (8 short identification runs of a
softening structure with a step in the inner-loop delay, 2 force runs), built once for
the session (conftest ``small_campaign``); a test that changes it works on a copy.
"""

from __future__ import annotations

import dataclasses
import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from campaignsynth import SMALL, LogJob, expected_windows, true_changes, write_run

from forcetune.campaign.config import PARAMETERS, DriftRules, parse_config
from forcetune.campaign.directory import CampaignDirectory
from forcetune.campaign.drift import TRACKING, IdentifiedRun, analyse_drift
from forcetune.campaign.work import CompensatorChoice, compensator_in_force
from forcetune.compensator import load_coefficients
from forcetune.errors import InputError
from forcetune.parallel import ExecutorOptions
from forcetune.pipeline.campaign import add_to_campaign, campaign_status, run_campaign
from forcetune.pipeline.identify import identify
from forcetune.pipeline.tune import TuneOptions
from forcetune.pipeline.tune import design as tune_design
from forcetune.rig import load_rig

SERIAL = ExecutorOptions(backend="serial")


@pytest.fixture(scope="module")
def processed(small_campaign):
    """The campaign processed once (serially)."""
    return run_campaign(small_campaign.directory, executor=SERIAL)


def _copy(campaign, tmp_path: Path, logs: bool = False, cache: bool = True, keep=None) -> Path:
    """The campaign's settings, registry, compensators and (``cache``) cached results in a
    new directory; with ``logs``, its logs copied too (and registered there instead); with
    ``keep``, only those runs registered."""
    src, dst = Path(campaign.directory), tmp_path / "copy"
    dst.mkdir(parents=True)
    for name in ("campaign.toml", "runs.json"):
        shutil.copy(src / name, dst / name)
    shutil.copytree(src / "compensators", dst / "compensators")
    if cache and (src / "cache").is_dir():
        shutil.copytree(src / "cache", dst / "cache")
    if keep is not None:
        reg = json.loads((dst / "runs.json").read_text())
        reg["runs"] = [r for r in reg["runs"] if r["id"] in keep]
        (dst / "runs.json").write_text(json.dumps(reg))
    if logs:
        shutil.copytree(Path(campaign.identification[0]).parent, tmp_path / "logs")
        text = (dst / "runs.json").read_text()
        old = str(Path(campaign.identification[0]).parent)
        (dst / "runs.json").write_text(text.replace(old, str(tmp_path / "logs")))
    return dst


def _flags_at(result) -> dict[str, int]:
    """Identification-run place (1-based) of each flag."""
    ident = [r.id for r in result.runs if r.kind == "identification"]
    return {f.parameter: ident.index(f.run.run_id) + 1 for f in result.drift.flags}


# -- the target: every change found at the right run -----------------------------------
def test_every_change_is_flagged_at_the_right_run(small_campaign, processed):
    r = processed
    assert not r.failed and len(r.runs) == 10
    assert [x.kind for x in r.runs].count("force") == 2
    coeffs = load_coefficients(small_campaign.coefficients)
    lines = np.array(r.runs[0].record["model"]["frf"]["inner_loop"]["f_hz"])
    truth = true_changes(small_campaign.design, coeffs, lines)
    drift = r.drift.to_dict()
    windows = expected_windows(truth, drift)
    got = _flags_at(r)
    # f_n and k_st at run 3, zeta at run 5, the delay and the predicted tracking at the
    # step (run 6); the mass and k_lc, which do not change, never.
    assert windows["m_st"] is None and windows["k_lc"] is None
    assert "m_st" not in got and "k_lc" not in got
    for name in ("f_n", "k_st", "zeta", "tau_s", TRACKING):
        lo, hi = windows[name]
        assert lo <= got[name] <= hi, (name, got[name], windows[name])
    assert windows["tau_s"] == (6, 6) and got["tau_s"] == 6
    assert (got["f_n"], got["zeta"]) == (3, 5)
    # Every flag says re-tune before the next force run, and names it.
    force_ids = [x.id for x in r.runs if x.kind == "force"]
    for f in r.drift.flags:
        msg = f.describe()
        assert "re-tune before the next force run" in msg
        nxt = next(x.id for x in r.runs if x.kind == "force" and x.number > f.run.number)
        assert f.next_force_run == nxt and nxt in msg
        assert set(f.stale_force_runs) <= set(force_ids)
    assert r.drift.pending and r.summary()["re_tune"]
    # The delay's threshold is the compensator's robustness range (+-0.29 ms here), not a
    # number from the settings.
    tau = r.drift.references["c01"].thresholds["tau_s"]
    assert not tau.relative and tau.value == pytest.approx(2.9e-4, rel=0.05)
    assert "robustness range" in tau.basis


def test_predicted_tracking_agrees_with_the_force_runs(processed):
    """The compensator predicted on the model before each force run against what the force
    run measured (both judged against the designed delay and the design's spec)."""
    rows = {row["run"]: row for row in processed.rows}
    force = [x for x in processed.runs if x.kind == "force"]
    before, after = (rows[x.id] for x in force)
    assert before["verdict"] == "pass" and after["verdict"] == "fail"
    for row in (before, after):
        assert row["measured_spec_ratio"] == pytest.approx(row["predicted_spec_ratio"], rel=0.4)
        assert row["j1_delay_s"] > 0 and 0 < row["j2_nrms_error_aligned"] < 0.1
    # After the step the compensator is predicted (and measured) far out of its spec.
    assert after["predicted_spec_ratio"] > 2 and after["measured_spec_ratio"] > 2


# -- the cache -----------------------------------------------------------------------------
def test_a_rerun_with_nothing_new_does_no_work(small_campaign, processed):
    again = run_campaign(small_campaign.directory, executor=SERIAL)
    s = again.summary()
    assert s["processed"] == [] and s["cached"] == 10 and s["executor"] == "nothing to process"
    assert [x.record for x in again.runs] == [x.record for x in processed.runs]
    assert [f.to_dict() for f in again.drift.flags] == [f.to_dict() for f in processed.drift.flags]
    status = campaign_status(small_campaign.directory)
    assert status.summary()["new"] == [] and status.rows == again.rows


def test_changes_redo_only_the_runs_they_change(small_campaign, processed, tmp_path):
    d = _copy(small_campaign, tmp_path, logs=True)
    first = run_campaign(d, executor=SERIAL)
    assert first.summary()["processed"] == []  # the logs moved, their contents did not
    # Another content under a log's name: that run only, found by its SHA-256 (a content
    # the campaign has seen is not identified again: the result is the log's).
    logs = tmp_path / "logs"
    run = {Path(x.entry.log).name: x for x in first.runs}
    shutil.copy(logs / "id-0004.mcap", logs / "id-0005.mcap")
    r = run_campaign(d, executor=SERIAL)
    assert r.summary()["processed"] == []
    assert any("same log content" in n for n in r.summary()["notes"])
    again = {Path(x.entry.log).name: x for x in r.runs}
    assert again["id-0005.mcap"].record["model"] == run["id-0004.mcap"].record["model"]
    job = LogJob(
        SMALL.rig_of(4), SMALL.excitation(), str(logs / "id-0005.mcap"), 999, SMALL.time_ns(5)
    )
    (logs / "id-0005.mcap").unlink()
    write_run(job)  # the same run with other noise
    r = run_campaign(d, executor=SERIAL)
    assert r.summary()["processed"] == [run["id-0005.mcap"].id] and not r.summary()["notes"]
    # A threshold changes the flags, not the results: nothing is processed again.
    cfg = (d / "campaign.toml").read_text().replace("f_n = 0.015", "f_n = 0.2")
    (d / "campaign.toml").write_text(cfg)
    r = run_campaign(d, executor=SERIAL)
    assert r.summary()["processed"] == [] and "f_n" not in {f.parameter for f in r.drift.flags}
    # A re-tune on the last identified run, registered for the runs after it: the force
    # runs are evaluated again (their compensator could have changed), the identification
    # runs are not, and nothing stands against the new compensator.
    last = r.runs[-1]
    rig = load_rig(small_campaign.design.rig)
    coeffs = tune_design(
        identify([last.log]).model, TuneOptions(form="predictive", mc_draws=0), rig=rig,
        force=True,
    ).coefficients  # fmt: skip
    coeffs.save(tmp_path / "retuned.json")
    add_to_campaign(d, coefficients=tmp_path / "retuned.json", label="re-tuned")
    r = run_campaign(d, executor=SERIAL)
    assert sorted(r.summary()["processed"]) == sorted(x.id for x in r.runs if x.kind == "force")
    assert not r.drift.pending and not r.summary()["re_tune"]


def _records(directory: Path) -> dict[str, dict]:
    """The cached records by key, without the one thing in them that is not a result: when
    each model was made (its provenance's ``created``)."""
    out = {}
    for p in (Path(directory) / "cache").glob("*.json"):
        if p.name != "hashes.json":
            d = json.loads(p.read_text())
            if "model" in d:
                assert d["model"]["provenance"].pop("created")
            out[p.name] = d
    return out


def test_the_executors_give_the_same_records_bit_for_bit(
    small_campaign, processed, dask_scheduler, tmp_path
):
    keep = {"r0001", "r0003", "r0004", "r0007"}  # identification and force, before and after
    local_dir = _copy(small_campaign, tmp_path / "local", cache=False, keep=keep)
    local = run_campaign(local_dir, executor=ExecutorOptions(workers=2))
    assert local.executor == "2 local worker processes"
    assert sorted(local.summary()["processed"]) == sorted(keep)
    dask_dir = _copy(small_campaign, tmp_path / "dask", cache=False, keep=keep)
    dask = run_campaign(dask_dir, executor=ExecutorOptions.choose(scheduler=dask_scheduler))
    serial = _records(small_campaign.directory)
    for d in (local_dir, dask_dir):
        got = _records(d)
        assert len(got) == 4
        assert got == {k: serial[k] for k in got}  # every number (JSON keeps 17 digits)
    assert dask.rows == local.rows


# -- the table ---------------------------------------------------------------------------
def test_the_table_loads_in_pandas(small_campaign, processed):
    import pandas as pd

    t = pd.read_csv(Path(small_campaign.directory) / "results.csv")
    assert len(t) == 10 and list(t["number"]) == list(range(1, 11))
    assert t["f_n_hz"].dtype == float and t["tau_s"].dtype == float
    ident = t[t["kind"] == "identification"]
    assert ident["f_n_hz"].notna().all() and ident["f_n_hz"].is_monotonic_decreasing
    models = [x.record["model"] for x in processed.runs if x.kind == "identification"]
    assert list(ident["zeta"]) == [m["structure"]["zeta"] for m in models]  # exact: repr
    force = t[t["kind"] == "force"]
    assert set(force["verdict"]) == {"pass", "fail"} and force["j3_peak_error"].notna().all()
    assert set(t["flagged"].dropna()) >= {"f_n;k_st", "zeta", "tau_s;tracking"}


def test_the_parquet_table_where_pyarrow_is_there(small_campaign, processed):
    pq = pytest.importorskip("pyarrow.parquet")
    t = pq.read_table(Path(small_campaign.directory) / "results.parquet").to_pydict()
    assert t["run"] == [row["run"] for row in processed.rows]


# -- drift, unit by unit ---------------------------------------------------------------------
def test_the_compensator_in_force():
    c = (
        CompensatorChoice("c01", "a", "x", None, 1),  # after the first run registered
        CompensatorChoice("c02", "b", "y", 5_000, 0),  # from t = 5000 ns
        CompensatorChoice("c03", "c", "z", None, 9),  # after the 9th
    )
    assert compensator_in_force(c, 0, 1) is None
    assert compensator_in_force(c, 0, 2).id == "c01"
    assert compensator_in_force(c, 5_000, 2).id == "c02"
    assert compensator_in_force(c, 6_000, 10).id == "c03"  # registered last wins


def test_drift_needs_a_change_beyond_its_threshold_and_its_noise(processed):
    """Models made from one identified model: a change just beyond the threshold but within
    twice its standard deviation is not flagged, a larger one is, and it clears when the
    rig comes back; another compensator is another reference."""
    model = processed.runs[0].record["model"]

    def scaled(f_n: float, std: float = 1.0) -> dict:
        m = json.loads(json.dumps(model))
        st = m["structure"]
        st["f_n_hz"] = model["structure"]["f_n_hz"] * f_n
        st["f_n_hz_std"] = model["structure"]["f_n_hz"] * 0.001 * std
        return m

    runs = [
        IdentifiedRun("a", 1, 1, None, scaled(1.0)),
        IdentifiedRun("b", 2, 2, None, scaled(1.018, std=2.0)),  # 1.8 % +- 0.28 %: within
        IdentifiedRun("c", 3, 3, None, scaled(1.025)),  # 2.5 % +- 0.14 %: beyond
        IdentifiedRun("d", 4, 4, None, scaled(1.03)),  # still: no new flag
        IdentifiedRun("e", 5, 5, None, scaled(1.0)),  # back
        IdentifiedRun("f", 6, 6, "c09", scaled(1.05)),  # another reference: run f itself
    ]
    rules = DriftRules(thresholds={**DriftRules().thresholds, "f_n": 0.015})
    a = analyse_drift(runs, [], {}, rules)
    flags = [f for f in a.flags if f.parameter == "f_n"]
    assert [(f.run.run_id, f.cleared_at) for f in flags] == [("c", "e")]
    assert a.points[-1].reference == "run f" and not a.pending
    assert set(PARAMETERS) >= {p for p in a.points[0].changes}


def test_settings_are_strict(tmp_path):
    with pytest.raises(InputError, match=r"\[drift\] unknown key 'f_nn'"):
        parse_config('format = "forcetune.campaign/1"\n[drift]\nf_nn = 0.1\n')
    with pytest.raises(InputError, match=r"tau_s = -1"):
        parse_config('format = "forcetune.campaign/1"\n[drift]\ntau_s = -1\n')
    cfg = parse_config('format = "forcetune.campaign/1"\n[drift]\ntau_s = 0.0005\n')
    assert cfg.drift.tau_s == 0.0005 and parse_config(cfg.to_toml()) == cfg


# -- the command line ----------------------------------------------------------------------
def test_cli_status_run_json_and_exit_statuses(small_campaign, processed, cli):
    d = small_campaign.directory
    r = cli("campaign", "status", d, "--json")
    assert r.code == 1  # a re-tune is due
    s = r.json()  # one JSON document
    assert s["runs"] == 10 and s["re_tune"] and len(s["advice"]) == len(processed.drift.pending)
    r = cli("campaign", "run", d, "--serial")
    assert r.code == 1 and "RE-TUNE" in r.out and "10 from the cache" in r.out
    assert "re-tune before the next force run" in r.out


def test_bad_input_is_one_line_and_loses_nothing(small_campaign, processed, tmp_path, cli):
    d = _copy(small_campaign, tmp_path)
    assert cli("campaign", "run", d, "--serial").code == 1
    before = (d / "results.csv").read_bytes()
    # A scheduler that cannot be reached: one line, nothing processed or written.
    r = cli(
        "campaign", "run", d, "--scheduler", "tcp://127.0.0.1:9", "--connect-timeout", "1", "--json"
    )
    assert r.code == 2 and len(r.err.strip().splitlines()) == 1
    assert "cannot reach the Dask scheduler at tcp://127.0.0.1:9" in r.err
    assert r.json()["exit_status"] == 2 and (d / "results.csv").read_bytes() == before
    # A truncated log, a CSV without its map, a log removed after it was added, a map that
    # is not there: each named in one line, the other runs processed and kept.
    good = small_campaign.identification[1]
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(Path(good).read_bytes()[:4000])
    csv = tmp_path / "export.csv"
    csv.write_text("time_s,x\n0,1\n")
    gone = tmp_path / "gone.mcap"
    shutil.copy(good, gone)
    r = cli("campaign", "add", d, cut, csv, gone, tmp_path / "never.mcap", "--json")
    assert (
        r.code == 2
        and "never.mcap does not exist" in r.err
        and len(r.err.strip().splitlines()) == 1
    )
    assert [x["what"] for x in r.json()["runs"]] == ["added"] * 3
    r = cli("campaign", "add", d, good, "--map", tmp_path / "nomap.toml")
    assert r.code == 2 and "channel map" in r.err and "does not exist" in r.err
    gone.unlink()
    r = cli("campaign", "run", d, "--serial", "--json")
    assert r.code == 2
    errors = r.err.strip().splitlines()
    assert len(errors) == 4 and all(e.startswith("forcetune: error: run r00") for e in errors[:3])
    assert (
        "cut.mcap" in errors[0]
        and "export.csv" in errors[1]
        and "gone.mcap does not exist" in errors[2]
    )
    last = "forcetune: error: 3 bad inputs (each named above); everything else was done"
    assert errors[3] == last
    s = r.json()
    assert s["error"] == last and s["exit_status"] == 2
    assert {f["log"].rsplit("/", 1)[-1] for f in s["failed"]} == {
        "cut.mcap",
        "export.csv",
        "gone.mcap",
    }
    assert s["cached"] == 10 and s["runs"] == 13
    table = (d / "results.csv").read_text().splitlines()
    assert len(table) == 14 and sum(",failed," in line for line in table) == 3
    # The other runs' results and flags are all still there.
    assert {f["parameter"] for f in s["flags"]} == {f.parameter for f in processed.drift.flags}
    # Removed, the campaign is whole again.
    ids = [f["run"] for f in s["failed"]]
    assert cli("campaign", "remove", d, *ids).code == 0
    assert cli("campaign", "run", d, "--serial").code == 1


def test_add_refuses_an_output_that_is_an_input(small_campaign, tmp_path, cli):
    d = tmp_path / "new"
    d.mkdir()
    target = d / "runs.json"
    shutil.copy(small_campaign.identification[0], target)
    r = cli("campaign", "add", d, target)
    assert r.code == 2 and "is an input of this command" in r.err
    assert not (d / "campaign.toml").exists()


def test_add_refuses_a_file_no_reader_takes(tmp_path, cli):
    """An outside pass registered garbage.bin at exit 0; only `campaign run` failed it."""
    d = tmp_path / "c"
    junk = tmp_path / "garbage.bin"
    junk.write_bytes(b"\x00\x01 not a log" * 40)
    r = cli("campaign", "add", d, junk)
    assert r.code == 2 and "garbage.bin: not a log forcetune reads (no MCAP magic" in r.err
    assert len(r.err.strip().splitlines()) == 1


def test_the_registry_keeps_paths_relative_inside_the_campaign(tmp_path):
    d = CampaignDirectory(tmp_path / "c")
    assert d.stored(tmp_path / "c" / "logs" / "a.mcap") == "logs/a.mcap"
    assert d.stored(tmp_path / "elsewhere.mcap") == str(tmp_path / "elsewhere.mcap")
    assert d.resolve("logs/a.mcap") == tmp_path / "c" / "logs" / "a.mcap"


def test_a_run_registered_twice_is_updated_not_duplicated(small_campaign, tmp_path):
    d = _copy(small_campaign, tmp_path)
    log = small_campaign.identification[2]
    r = add_to_campaign(d, [log])
    assert [w for _, w in r.runs] == ["unchanged"]
    r = add_to_campaign(d, [log], label="again")
    assert [w for _, w in r.runs] == ["updated"]
    assert len(CampaignDirectory(d).registry().runs) == 10
    assert dataclasses.replace(r.runs[0][0], label="") == next(
        e for e in CampaignDirectory(small_campaign.directory).registry().runs if e.log == str(log)
    )


def test_run_reports_are_linked_and_kept_while_unchanged(small_campaign, processed, tmp_path):
    """A campaign of one identification and one force run: each run's own report is
    written and linked from the campaign report; a second report writes none again."""
    from forcetune.pipeline.campaign import campaign_report, remove_runs

    keep = {"r0001", "r0004"}
    d = _copy(small_campaign, tmp_path)
    remove_runs(d, [e.id for e in CampaignDirectory(d).registry().runs if e.id not in keep])
    r = campaign_report(d, executor=SERIAL)
    assert sorted(p.parent.name for p in r.run_reports) == sorted(keep) and not r.report_failures
    html = (d / "report.html").read_text()
    for run in keep:
        link = f'href="runs/{run}/report.html"'
        assert link in html
        page = (d / "runs" / run / "report.html").read_text()
        assert page.startswith("<!DOCTYPE html>") and "forcetune test report" in page
    force_page = (d / "runs" / "r0004" / "report.html").read_text()
    assert 'id="force-tracking"' in force_page  # judged with the compensator it ran with
    again = campaign_report(d, executor=SERIAL)
    assert again.run_reports == [] and (d / "report.html").read_text().count("runs/r000") >= 2
