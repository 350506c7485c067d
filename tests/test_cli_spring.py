"""``forcetune spring``: bad input is refused before any design, in one line, exit 2."""

from __future__ import annotations

import json

import pytest


def one_line(r, code: int = 2) -> str:
    assert r.code == code, (r.code, r.out, r.err)
    lines = r.err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in r.err, r.err
    return lines[0]


@pytest.mark.parametrize(
    "args, message",
    [
        (("--k-lc", "20000", "--k-lc", "-5"), "--k-lc"),
        (("--k-lc", "nan"), "--k-lc"),
        (("--force-feedback", "sometimes"), "force"),
        (("--peak-force", "100", "--excitation", "{d}/exc.json"), "not both"),
    ],
    ids=["negative-spring", "nan-spring", "force-feedback", "excitation-and-peak"],
)
def test_bad_options_are_refused(cli, small_run, tmp_path, args, message):
    r = cli("spring", small_run / "model.json", "--rig", "paper-case1",
            *(a.format(d=small_run) for a in args))  # fmt: skip
    assert message in one_line(r)


def test_a_model_without_an_actuator_model_is_refused(cli, small_run, tmp_path):
    d = json.loads((small_run / "model.json").read_text())
    d.pop("actuator", None)
    path = tmp_path / "no-actuator.json"
    path.write_text(json.dumps(d))
    line = one_line(cli("spring", path, "--k-lc", "10000", "--mc", "0"))
    assert "actuator model" in line


def test_an_existing_table_is_not_replaced(cli, small_run, tmp_path):
    out = tmp_path / "spring.json"
    out.write_text("mine")
    line = one_line(cli("spring", small_run / "model.json", "--out", out, "--k-lc", "1e4"))
    assert "spring.json" in line and out.read_text() == "mine"
