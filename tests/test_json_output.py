"""``--json``: exactly one JSON document on stdout, whatever the exit status (issue 23 item 1).

Every command runs its refusal paths here (usage errors, bad input, stated refusals with
exit 1) and stdout is parsed with :func:`json.loads`, which refuses a second document
("Extra data").  The demo's own ``--json`` run is in ``test_demo.py`` (its module fixture
runs the demo through the command line).  Small inputs only (:func:`conftest.small_run`).
"""

from __future__ import annotations

import json

import pytest

from forcetune.cli.app import COMMANDS


def one_document(r) -> dict:
    """stdout as its one JSON object; an error object agrees with the exit status and
    repeats stderr's one line."""
    doc = json.loads(r.out)  # "Extra data" for a second document
    assert isinstance(doc, dict), r.out
    if "error" in doc:
        assert doc["exit_status"] == r.code != 0, (doc, r.code)
        assert r.err.strip().splitlines()[-1] == doc["error"]
    return doc


#: Invocations per command: (arguments, expected exit status).  ``{d}`` is the small run's
#: directory, ``{t}`` a fresh directory for outputs.
CASES = {
    "campaign": [
        (("campaign", "add", "{t}/c", "{d}/run.mcap"), 0),
        (("campaign", "add", "{t}/c", "{d}/run.mcap", "{d}/missing.mcap"), 2),
        (("campaign", "status", "{t}/not-a-campaign"), 2),
        (("campaign", "run", "{t}/not-a-campaign", "--serial"), 2),
        (("campaign", "run", "{t}/c", "--serial", "--workers", "2"), 2),
        (("campaign", "report", "{t}/not-a-campaign", "--serial"), 2),
        (("campaign", "remove", "{t}/not-a-campaign", "r0001"), 2),
    ],
    "demo": [
        (("demo", "--rig", "no-such-rig", "--out", "{t}/d"), 2),
        (("demo", "--magnitude-tol", "nan", "--out", "{t}/d"), 2),
    ],
    "drive": [
        (("drive", "{d}/missing.csv", "--out", "{t}/d"), 2),
        (("drive", "{d}/exc.json", "--model", "{d}/model.json", "--out", "{t}/d"), 2),
    ],
    "excite": [
        (("excite", "--period", "1", "--band", "1", "5", "--periods", "2", "--phases",
          "schroeder", "--fade", "0.5", "--out", "{t}/e"), 0),
        (("excite", "--period", "1", "--band", "1", "5", "--periods", "2", "--phases",
          "schroeder", "--fade", "0.5", "--peak", "0.01", "--stroke", "0.005", "--out", "{t}/e"), 2),
        (("excite", "--periods", "many"), 2),
    ],
    "export": [
        (("export", "{d}/exc.json", "--out", "{t}/p.mcap"), 2),
    ],
    "identify": [
        (("identify", "{d}/run.mcap", "--band", "30", "40", "--out", "{t}/m.json"), 2),
        (("identify",), 2),
    ],
    "info": [
        (("info", "{d}/run.mcap"), 0),
        (("info", "{d}/exc.json"), 2),
    ],
    "iterate": [
        (("iterate", "{t}/no-drive", "{d}/run.mcap"), 2),
    ],
    "report": [
        (("report", "{d}/run.mcap", "--model", "{d}/missing.json", "--out", "{t}/r.html"), 2),
    ],
    "rigs": [
        (("rigs",), 0),
        (("rigs", "--show", "no-such-rig"), 2),
    ],
    "simulate": [
        (("simulate", "-e", "{d}/missing.json", "--out", "{t}/r.mcap"), 2),
        (("simulate", "-e", "{d}/exc.json", "--mode", "sideways", "--out", "{t}/r.mcap"), 2),
    ],
    "spring": [
        # a spring that is not a stiffness; a model identified without its actuator model
        (("spring", "{d}/model.json", "--k-lc", "-5", "--out", "{t}/s.json"), 2),
    ],
    "tune": [
        # (refused because the spec cannot be met: test_a_refused_tune_... below)
        # refused: the paper's Smith form is unstable on case 1 (exit 1)
        (("tune", "{d}/model.json", "--form", "smith", "--mc", "0", "--equalise", "off",
          "--out", "{t}/c.json"), 1),
        (("tune", "{d}/model.json", "--fs", "nan", "--out", "{t}/c.json"), 2),
    ],
    "verify": [
        # C2 = 1 fails the spec: exit 1 with the summary as its one document
        (("verify", "{d}/c2.json", "--rig", "paper-case1", "--period", "1", "--periods", "2",
          "--band", "1", "20", "--random-period", "0", "--out", "{t}/v"), 1),
        (("verify", "{d}/c2.json", "--rig", "no-such-rig"), 2),
    ],
}  # fmt: skip


def test_every_command_is_covered():
    assert set(CASES) == set(COMMANDS)


@pytest.mark.parametrize(
    "args, code",
    [case for cases in CASES.values() for case in cases],
    ids=[f"{name}-{i}" for name, cases in CASES.items() for i in range(len(cases))],
)
def test_stdout_is_one_json_document(cli, small_run, tmp_path, args, code):
    r = cli(*(a.format(d=small_run, t=tmp_path) for a in args), "--json")
    assert r.code == code, (r.code, r.err)
    one_document(r)


def test_a_refused_tune_carries_its_attainability_in_the_one_object(cli, small_run, tmp_path):
    # A spec no rig meets on its drifted corners: +-0.01 % and 0.01 deg there too.  Today's
    # predictive form alone (the robust synthesis takes 206 s to give up on this spec).
    r = cli("tune", small_run / "model.json", "--spec-magnitude", "0.0001", "--spec-phase", "0.01",
            "--robust-spec", "0.0001", "0.01", "--form", "predictive", "--mc", "0",
            "--out", tmp_path / "c.json", "--json")  # fmt: skip
    doc = one_document(r)
    assert r.code == 1 and doc["met"] is False and doc["requested_band_hz"] == [1.0, 20.0]
    assert "limiting_factor" in doc and "not met" in doc["error"]
    # The levers and the attainability travel in the same object.
    assert isinstance(doc["levers"], list) and doc["attainability"]["met"] is False
    assert list(tmp_path.iterdir()) == []
