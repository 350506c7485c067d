"""Advice that names its remedy, and labels that say what they show (issue 23 items 11, 12).

Small runs: a 2 s multisine on paper-case1 (whose structure rings down in 5.3 s) for the
transient, and one short verify whose logs the report then reads.
"""

from __future__ import annotations

import re

import matplotlib
import pytest

from forcetune.excitation import design_multisine, write_excitation
from forcetune.pipeline.identify import identify
from forcetune.pipeline.simulate import simulate_to_log

matplotlib.use("Agg")


def _identify_with(tmp_path, transient_periods: int):
    ms = design_multisine(period_s=2.0, band_hz=(1.0, 20.0), periods=4,
                          transient_periods=transient_periods, phase_method="schroeder",
                          fade_s=1.0)  # fmt: skip
    stem = tmp_path / f"t{transient_periods}"
    write_excitation(ms, stem, formats=())
    run = simulate_to_log(stem.with_suffix(".mcap"), rig="paper-case1",
                          excitation=stem.with_suffix(".json"))  # fmt: skip
    model = identify([run.path], out=stem.with_name(stem.name + "-model.json")).model
    return [w for w in model.warnings if "start-up transient" in w]


def test_the_transient_warning_names_the_transient_periods_that_remove_it(tmp_path):
    [warning] = _identify_with(tmp_path, 1)
    m = re.search(r"`forcetune excite --transient-periods (\d+)` \(now 1; the structure decays"
                  r" with 2 m_st/c_st = ([0-9.]+) s", warning)  # fmt: skip
    assert m, warning
    n, decay = int(m[1]), float(m[2])
    assert decay == pytest.approx(2 * 77.1 / 29.2, rel=0.03)
    assert n > 2  # 2 s periods against a 5.3 s decay: one more period is far from enough
    assert _identify_with(tmp_path, n) == []  # the remedy removes it


@pytest.fixture(scope="module")
def verified(small_run, tmp_path_factory):
    """``verify`` of C2 = 1 with a short random-force record, its human output and out dir."""
    from forcetune.cli import main

    out = tmp_path_factory.mktemp("verify") / "v"
    import contextlib
    import io

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        with contextlib.suppress(SystemExit):
            main(["verify", str(small_run / "c2.json"), "--rig", "paper-case1", "--period", "1",
                  "--periods", "2", "--band", "1", "20", "--random-period", "2", "--out",
                  str(out)])  # fmt: skip
    return buf.getvalue(), out


def test_verify_shows_j2_after_j1_first_and_says_the_raw_one_holds_the_delay(verified):
    text, _ = verified
    rows = [line.split("  ")[0] for line in text.splitlines()]
    order = [r for r in rows if re.match(r"J\d (after|delay|raw)", r)]
    assert order == ["J2 after J1 delay (%)", "J3 after J1 delay (%)", "J1 delay (ms)",
                     "J2 raw (%, delay in it)", "J3 raw (%, delay in it)"]  # fmt: skip
    assert "raw, the designed delay is in them" in text


def test_the_report_does_not_warn_about_a_record_made_to_hold_one_period(
    cli, small_run, verified, tmp_path
):
    _, out = verified
    r = cli("report", "--verify", out / "verify.json", "--model", small_run / "model.json",
            "--out", tmp_path / "r.html", "--json")  # fmt: skip
    assert r.code == 0, r.err
    assert not [w for w in r.json()["warnings"] if "at least 2" in w], r.out
    page = (tmp_path / "r.html").read_text()
    assert "random force record (one period of band-limited noise)" in page
    assert "force multisine" in page  # the multisine runs keep their title
    # the summary names the model file (it showed the option, "--model")
    assert "from the model file model.json" in page and "--model" not in page


def test_simulate_says_which_rig_it_used_when_none_is_given(cli, small_run, tmp_path):
    r = cli("simulate", "-e", small_run / "exc.json", "--out", tmp_path / "r.mcap")
    assert r.code == 0, r.err
    assert r.out.startswith("paper-case1 (the default rig: no --rig given):")
    r = cli("simulate", "-e", small_run / "exc.json", "--rig", "paper-case2", "--out",
            tmp_path / "s.mcap", "--json")  # fmt: skip
    assert r.json()["rig"] == "paper-case2" and r.json()["rig_given"] is True


def test_the_rigs_table_names_every_column(cli):
    header = cli("rigs").out.splitlines()[0].split()
    assert header[-1] == "description"


def test_the_excitation_plot_keeps_its_spectrum_axis_near_the_lines(small_run):
    from forcetune.excitation import load_excitation
    from forcetune.excitation.export import plot_excitation
    from forcetune.excitation.spectrum import SPECTRUM_FLOOR

    ms = load_excitation(small_run / "exc.json")
    ax = plot_excitation(ms).axes[1]
    lo, hi = ax.get_ylim()
    weakest = min(ms.amplitudes)
    assert lo >= 0.4 * SPECTRUM_FLOOR * weakest and hi <= 3 * max(ms.amplitudes)


def test_the_report_spectrum_keeps_its_axis_near_the_lines_as_excite_plot_does(small_run):
    """Issue 23 item 12 (outside pass): the report's amplitude spectrum ran down to 1e-13,
    the non-excited bins' rounding noise; it is floored by the rule `excite --plot` uses."""
    import numpy as np

    from forcetune.excitation import load_excitation
    from forcetune.excitation.spectrum import SPECTRUM_FLOOR
    from forcetune.report.figures import excitation_charts
    from forcetune.report.units import choose_units

    ms = load_excitation(small_run / "exc.json")
    units = choose_units({})
    [panel] = excitation_charts(ms, units, "exc")[1].panels
    values = np.concatenate([ln.y for ln in panel.lines])
    values = values[np.isfinite(values)]
    scale = units.scale(units.signal(ms.signal_name))
    weakest = scale * min(ms.amplitudes)
    assert values.min() >= 0.99 * SPECTRUM_FLOOR * weakest, values.min() / values.max()
    assert "0.001 of the weakest line" in panel.lines[0].label


def test_the_excitation_plot_legend_covers_no_line(small_run):
    """Issue 23 item 12 (outside pass): `excite --plot`'s legend sat on the spectrum."""
    from forcetune.excitation import load_excitation
    from forcetune.excitation.export import plot_excitation

    fig = plot_excitation(load_excitation(small_run / "exc.json"))
    fig.canvas.draw()
    ax = fig.axes[1]
    legend = ax.get_legend().get_window_extent()
    assert not legend.overlaps(ax.get_window_extent()), (legend, ax.get_window_extent())
    for other in fig.axes[0], fig.axes[0].title:  # nor the time signal above it
        assert not legend.overlaps(other.get_window_extent())


def test_the_two_period_warning_names_the_periods(small_run):
    from forcetune.sysid.model import load_model

    warnings = load_model(small_run / "model.json").warnings
    assert any("only 2 measured periods" in w and "`forcetune excite --periods 4`" in w
               for w in warnings), warnings  # fmt: skip


def test_the_low_coherence_warning_names_the_level_that_lifts_it():
    import numpy as np

    from forcetune.pipeline.identify import (
        COHERENCE_THRESHOLD,
        LOW_COHERENCE_FRACTION,
        _level_remedy,
    )

    coh = np.linspace(0.3, 0.99, 40)
    k = float(re.search(r"excite at ([0-9.]+) times the level", _level_remedy(coh))[1])
    snr = coh / (1 - coh) * k**2  # the power ratio grows with the square of the level
    lifted = snr / (1 + snr)
    assert np.mean(lifted < COHERENCE_THRESHOLD - 1e-3) <= LOW_COHERENCE_FRACTION
    assert np.mean(coh < COHERENCE_THRESHOLD) > LOW_COHERENCE_FRACTION


def test_an_inconclusive_verdict_names_the_force_and_periods_that_settle_it():
    from types import SimpleNamespace

    from forcetune.verify.runs import _settle_remedy

    check = SimpleNamespace(multisine=SimpleNamespace(excitation=SimpleNamespace(peak=80.0, periods=4)))
    # 0.2 below 1.1, twice the distance to 1: twice the force, with the 1.25 to spare
    text = _settle_remedy(check, 0.9, 1.3, 1.1)
    assert "a peak force 2.5 times larger (--peak-force 200 N)" in text
    assert "6.25 times the measured periods (--periods 25)" in text
    # An asymmetric band (an outside pass: 0.18-1.03 about 0.56) is settled by its side
    # towards 1, never by less force or fewer periods than the run had.
    check = SimpleNamespace(multisine=SimpleNamespace(excitation=SimpleNamespace(peak=50.97, periods=16)))
    text = _settle_remedy(check, 0.18, 1.03, 0.56)
    k = float(re.search(r"a peak force ([0-9.]+) times larger", text)[1])
    assert k == pytest.approx(1.25 * 0.47 / 0.44, rel=1e-2) and k > 1
    assert int(re.search(r"--periods (\d+)", text)[1]) > 16


def test_user_facing_delay_labels_use_the_delay_names_not_tau(small_run, verified):
    """Issue 23 item 10 (outside pass): "tau" left in labels where each delay has a name."""
    from forcetune.report.figures import inner_loop_chart
    from forcetune.sysid.model import load_model
    from forcetune.sysid.plot import plot_inner_loop

    tau = re.compile(r"\btau\b")
    text, _ = verified
    assert not tau.search(text), text
    model = load_model(small_run / "model.json")
    labels = {ln.label for p in inner_loop_chart(model).panels for ln in p.lines}
    assert any(lb.startswith("pure delay: phase-slope fit delay ") for lb in labels), labels
    fig = plot_inner_loop(model)
    shown = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    shown += [ax.get_ylabel() for ax in fig.axes]
    assert not [s for s in [*labels, *shown] if tau.search(s)], (labels, shown)


def test_the_demo_tracking_table_shows_j2_after_j1_first(capsys):
    """Issue 23 item 11 (outside pass): the demo's table put the raw J2 first."""
    from forcetune.cli.demo import _tracking_table

    run = {"magnitude_min": 0.99, "magnitude_max": 1.01, "phase_error_max_deg": 1.0,
           "nrms_error": 0.35, "nrms_error_aligned": 0.032, "delay_ms": 5.3, "pass": True}  # fmt: skip
    _tracking_table({"compensated": run, "baseline": {**run, "pass": False}})
    header, _, tuned, _ = capsys.readouterr().out.splitlines()
    cols = re.split(r"\s{2,}", header.strip())
    assert cols.index("J2 after J1") < cols.index("J1, ms") < cols.index("J2 raw (delay in it)")
    assert re.search(r"3\.2 %\s+5\.300\s+35\.0 %\s+PASS", tuned), tuned
