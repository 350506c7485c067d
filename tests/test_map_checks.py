"""Map sanity checks in identify (issue 13 item 6): each usual map fault is named."""

from __future__ import annotations

from dataclasses import replace

import mapfaults as mf
import pytest

simulator = pytest.importorskip("forcetune.simulator", reason="needs forcetune.simulator")

from forcetune.errors import InputError  # noqa: E402
from forcetune.excitation import design_multisine, write_excitation  # noqa: E402
from forcetune.pipeline.identify import identify  # noqa: E402
from forcetune.rig import load_rig  # noqa: E402
from forcetune.sysid.plausibility import RIG_WARN, unit_factor  # noqa: E402


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    d = tmp_path_factory.mktemp("mapfaults")
    ms = design_multisine(
        sample_rate_hz=1024.0,
        period_s=4.0,
        band_hz=(0.5, 20.0),
        periods=3,
        transient_periods=1,
        phase_method="schroeder",
        kind="position",
        peak=2e-3,
    )
    write_excitation(ms, d / "exc", formats=())
    log = simulator.simulate(load_rig("paper-case2"), ms, seed=3).log
    return {"dir": d, "log": log, "csv": mf.write_csv(log, d / "run.csv"), "exc": d / "exc.json"}


def _identify(cli, run, fault, *extra):
    mp = run["dir"] / f"{fault}.toml"
    mp.write_text(mf.map_text(None if fault == "right" else fault))
    out = run["dir"] / f"{fault}-model.json"
    r = cli(
        "identify",
        run["csv"],
        "--map",
        mp,
        "--excitation",
        run["exc"],
        "--out",
        out,
        "--no-dynamic",
        "--force",
        *extra,
    )
    return r, mp


#: fault: (words the message must hold, the map line it must name).
EXPECT = {
    "f_kN_as_N": (["f is read in the wrong unit", "kN read as N"], "[signals.f] scale = 1 "),
    "x_cmd_mm_as_m": (
        ["x_cmd is read in the wrong unit", "mm read as m"],
        "[signals.x_cmd] scale = 1 ",
    ),
    "swap": (["x_p and x_st are swapped"], "[signals.x_p] scale = 0.001 (column 'struct_mm')"),
    "f_sign": (["the sign of f is flipped"], "[signals.f] scale = -1000"),
}


@pytest.mark.parametrize("fault", mf.FAULTS)
def test_each_map_fault_is_refused_naming_the_map_line(cli, run, fault):
    extra = ("--rig", "paper-case2") if fault == "f_kN_as_N" else ()
    r, mp = _identify(cli, run, fault, *extra)
    assert r.code == 2, r.out
    words, line = EXPECT[fault]
    err = r.err.strip()
    assert "\n" not in err and "Traceback" not in err
    for w in words:
        assert w in err, err
    assert f"{mp} line" in err and line in err, err


def test_f_in_kN_without_a_rig_is_named_by_its_column(cli, run):
    """Without a rig file only the column's unit name can tell: a warning, on stderr."""
    r, mp = _identify(cli, run, "f_kN_as_N", "--json")
    assert r.code == 0, r.err
    (w,) = r.json()["quality"]["map_checks"]["warnings"]
    assert "'force_kN', in kN by its name, with scale 1" in w and "to SI is 1000" in w
    assert f"{mp} line" in w and w in r.err and w in r.json()["quality"]["warnings"]


def test_right_map_passes_without_map_warning(cli, run):
    r, _ = _identify(cli, run, "right", "--rig", "paper-case2", "--json")
    assert r.code == 0, r.err
    checks = r.json()["quality"]["map_checks"]
    assert checks["warnings"] == [] and r.err == ""
    # The position loop's low-frequency gain is 1 to the leak flow's 0.2 %.
    assert checks["spectra"]["inner_gain_low"] == pytest.approx(1.0, abs=2e-3)
    assert all(v == pytest.approx(1.0, rel=1e-2) for v in checks["rig"]["ratio"].values())


def test_rig_disagreement_is_a_warning_then_a_refusal(cli, run):
    rig = load_rig("paper-case2")
    log = run["log"]
    # k_lc 3x the rig file's: beyond RIG_WARN, within RIG_REFUSE -> a warning, exit 0.
    soft = replace(rig, compliance=replace(rig.compliance, k_lc=rig.compliance.k_lc / 3))
    model = identify([log], rig=soft, dynamic=False).model
    (w,) = model.quality["map_checks"]["warnings"]
    assert w in model.warnings and "k_lc" in w and f"more than {RIG_WARN:g}x" in w
    assert "[compliance]" in w and "/rig/x_p" in w
    # All three force-carrying parameters off by 1000 -> the force channel, refused.
    big = replace(
        rig,
        structure=replace(
            rig.structure, m_st=rig.structure.m_st * 1e3, k_st=rig.structure.k_st * 1e3
        ),
        compliance=replace(rig.compliance, k_lc=rig.compliance.k_lc * 1e3),
    )
    with pytest.raises(InputError, match=r"f is read in the wrong unit.*/rig/f"):
        identify([log], rig=big, dynamic=False)


def test_x_p_scale_points_at_x_p(run):
    """x_p read 1000x too large while x_cmd matches the excitation: x_p's scale."""
    log = run["log"]
    sig = dict(log.signals)
    sig["x_p"] = replace(sig["x_p"], values=sig["x_p"].values * 1e3)
    with pytest.raises(
        InputError, match=r"x_p is read 99\d\.\d \(mm read as m\?\) x too large.*/rig/x_p"
    ):
        identify([replace(log, signals=sig)], dynamic=False)


def test_attached_rig_is_the_default(run):
    checks = identify([run["log"]], dynamic=False).model.quality["map_checks"]
    assert checks["rig"]["rig"].startswith("the rig attached to") and checks["warnings"] == []


def test_unit_names():
    assert unit_factor(1e-3, "force").endswith("(kN read as N?)")
    assert unit_factor(25.0, "length").endswith("(mm read as in?)")
    assert unit_factor(3.0, "length") == "3"


def test_report_names_the_fault(run):
    """report identifies from the logs: a refused identification is a note naming the map."""
    from forcetune.report.gather import gather

    log = run["log"]
    sig = dict(log.signals)
    sig["f"] = replace(sig["f"], values=-sig["f"].values)
    data = gather([replace(log, signals=sig)])
    notes = [n.message for n in data.warnings if "no model identified" in n.message]
    assert data.model is None and len(notes) == 1
    assert "the sign of f is flipped" in notes[0] and "/rig/f" in notes[0]
