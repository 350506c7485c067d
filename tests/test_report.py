"""``forcetune report``: what the report computes and shows, its file, and bad input.

The logs are short simulated runs of the paper rig (case 2) made by ``reportchain``; the
browser side (rendering, no network request, printing) is ``test_report_browser.py``.
"""

from __future__ import annotations

import json
import os
import re
from collections import Counter
from pathlib import Path

import designs
import linear_rig as lr
import numpy as np
import pytest
from reportchain import build_chain, demo_sized_report

from forcetune.compensator import c2_one
from forcetune.compensator.coefficients import FORMAT_FORCE_FEEDBACK, LAW_FORCE_FEEDBACK
from forcetune.errors import InputError
from forcetune.logs import Event, Log, Signal, read_log, write_log
from forcetune.pipeline.report import report
from forcetune.plotting import envelope
from forcetune.report import gather, load_verify
from forcetune.report.charts import Chart, FrequencyAxis, Line, Panel, TimeAxis
from forcetune.report.encode import pack, unpack
from forcetune.report.html import SCRIPTS, render
from forcetune.report.interactive import asset, chart_json, csp_hash
from forcetune.report.markup import presentation_attributes, round_coordinates, scope_ids
from forcetune.report.units import choose_units, engineering_power
from forcetune.rig import load_rig
from forcetune.simulator.response import inner_loop_frf, position_frf
from forcetune.verify.tracking import tracking_indices

#: Results first, provenance last (issue 23 item 7).
FULL_SECTIONS = [
    "summary", "force-tracking", "scores", "frf", "compensator", "time-histories",
    "excitation", "events", "provenance",
]  # fmt: skip


@pytest.fixture(scope="module")
def chain(tmp_path_factory):
    return build_chain(tmp_path_factory.mktemp("chain"))


@pytest.fixture(scope="module")
def full(chain, tmp_path_factory):
    out = tmp_path_factory.mktemp("full") / "report.html"
    r = report([chain.position], out=out, model=chain.model, coefficients=chain.coeffs,
               verify=chain.verify)  # fmt: skip
    return r, out.read_text(encoding="utf-8")


def _one_line_error(r) -> str:
    assert r.code == 2, (r.code, r.err)
    assert "Traceback" not in r.err and r.err.strip().count("\n") == 0, r.err
    return r.err


# -- the full report ------------------------------------------------------------------
def test_full_report_has_every_section_and_the_provenance(chain, full):
    r, text = full
    assert r.sections == FULL_SECTIONS
    found = re.findall(r'<section id="([^"]+)"', text)
    assert found == FULL_SECTIONS
    # Provenance: every file's SHA-256, the rig, the excitation id, the toolkit version,
    # in the last section, collapsed; every table scrolls inside the page when it is wider.
    provenance = text[text.index('<section id="provenance"'):]
    assert provenance.index('<details class="provenance"><summary>') < 100
    assert text.count("<table>") == text.count('<div class="table-scroll"><table>') > 10
    for log in [chain.position, *chain.force_logs.values()]:
        assert read_log(log).sha256 in provenance
    for f in (chain.model, chain.coeffs, chain.verify):
        import hashlib

        assert hashlib.sha256(f.read_bytes()).hexdigest() in text
    md = read_log(chain.position).metadata
    assert md["excitation_id"] in text and "paper-case2" in text
    assert f"forcetune {md['toolkit_version']}" in text
    # The verify verdict and the model parameters are in the summary.
    assert 'Verify: <span class="pass">PASS</span>' in text
    m = r.data.model
    # In the page's units: stiffness in kN/m, delays in ms.
    assert "k_st (kN/m)" in text and f"{m.structure.k_st / 1e3:.5g} ±" in text
    assert "phase-slope fit delay (ms)" in text and f"{1e3 * m.inner_loop.tau_s:.5g} ±" in text
    assert "transport delay of the model (ms)" in text and "the inner loop&#x27;s group delay at 0 Hz" in text
    assert r.data.model_origin == "file"
    # One static SVG and one chart description per figure.
    assert r.figures == len(re.findall(r"<figure ", text)) == len(re.findall(r"<svg", text))
    assert r.figures == len(re.findall(r'<script type="application/json" data-chart=', text))


def test_report_file_is_self_contained(full):
    _, text = full
    head = text[: text.index("</head>")]
    # Scripts: only the page's own two, inline, each allowed by its hash and nothing else.
    scripts = re.findall(r"<script>(.*?)</script>", text, flags=re.S)
    assert scripts == [asset(name) for name in SCRIPTS]
    assert not re.search(r"<script[^>]*\bsrc=", text)
    csp = re.search(r'http-equiv="Content-Security-Policy" content="([^"]+)"', head).group(1)
    rules = dict(r.strip().split(" ", 1) for r in csp.split(";"))
    assert rules["default-src"] == "'none'"
    assert rules["script-src"].split() == [csp_hash(s) for s in scripts]
    (style,) = re.findall(r"<style>(.*?)</style>", head, flags=re.S)
    assert rules["style-src"] == csp_hash(style)
    assert "unsafe" not in csp and "http" not in csp
    # No style attribute anywhere (the policy would block it): the SVGs use presentation
    # attributes, and no <style> but the page's own.
    assert ' style="' not in text and text.count("<style") == 1
    # Data blocks are data: JSON that parses, with no way to close the block early.
    for block in re.findall(
        r'<script type="application/json" data-chart="[^"]+">(.*?)</script>', text, flags=re.S
    ):
        json.loads(block)
        assert "<" not in block
    # Nothing to fetch: every href/src is a fragment of the page itself (the SVG namespace
    # URIs in xmlns attributes are names, never fetched).
    refs = re.findall(r'\b(?:href|src)="([^"]*)"', text)
    assert refs and all(r.startswith("#") for r in refs), [r for r in refs if r[:1] != "#"]
    assert "@import" not in text and "url(http" not in text and "url(//" not in text
    assert "fetch(" not in scripts[1] and "XMLHttpRequest" not in scripts[1]
    # Element ids are unique across the inline SVGs, and every reference resolves.
    ids = re.findall(r'\bid="([^"]+)"', text)
    assert not [k for k, n in Counter(ids).items() if n > 1]
    targets = {r[1:] for r in refs} | set(re.findall(r"url\(#([^)]+)\)", text))
    assert targets <= set(ids)
    # Printable: one section per page, figures kept whole, the static figures in print.
    assert "section { break-before: page; }" in text
    assert "figure, table, .verdict, .headline { break-inside: avoid; }" in text
    assert "figure.chart .static, html.js figure.chart .static { display: block; }" in text


def test_one_unit_per_quantity_across_the_page(full):
    """Displacement in mm everywhere (excitation, time histories, limit tables), force in
    N, stiffness in kN/m; every chart's axes and every table header say so."""
    _, text = full
    charts = {
        m.group(1): json.loads(m.group(2))
        for m in re.finditer(r'data-chart="([^"]+)">(.*?)</script>', text, flags=re.S)
    }
    units = {}
    for c in charts.values():
        for p in c["panels"]:
            for line in p["lines"]:
                name = line["label"].split(" ")[0]
                if name in ("x_cmd", "x_p", "x_st", "f", "f_des"):
                    units.setdefault(name, set()).add(p["unit"])
    assert units["x_cmd"] == {"mm"} and units["x_p"] == {"mm"} and units["x_st"] == {"mm"}
    assert units["f"] == {"N"} and units["f_des"] == {"N"}
    # The excitation's time signal (an x_cmd in m in the excitation file) is in mm too.
    exc = charts["excitation-0-time"]["panels"][0]
    assert exc["unit"] == "mm" and exc["axis"] == "x_cmd (mm)"
    assert "peak, RMS (mm)" in text and "stroke (mm)" in text
    assert " (m)<" not in text and "(N/m)" not in text  # no second unit for either
    # Every panel's axis label carries its unit (or is a ratio: |f/f_des|, coherence).
    for c in charts.values():
        for p in c["panels"]:
            assert p["unit"] == "" or p["axis"].endswith(f"({p['unit']})"), p["axis"]
        assert c["x"]["unit"] in ("s", "Hz", "%", "deg"), c["key"]


def test_scores_show_the_aligned_errors_first_next_to_c2_one(chain, full):
    """J2 and J3 after J1 before the raw ones, explained in one line, tuned next to C2 = 1:
    the verify file's figures in the comparison, and the headline says the same."""
    r, text = full
    v = json.loads(chain.verify.read_text())
    scores = text[text.index('<section id="scores"') :]
    scores = scores[: scores.index("</section>")]
    assert "J2 and J3 after J1 are the error left once f_des is delayed by J1" in scores
    assert scores.index("J2 after J1 (%)") < scores.index("J2 raw (%)")
    head = re.search(r"<thead><tr><th></th><th>(.*?)</th><th>(.*?)</th></tr>", scores)
    assert head.groups() == ("tuned", "C2 = 1")
    row = re.search(r"<tr><th>J2 after J1 \(%\)</th>(.*?)</tr>", scores) or re.search(
        r"<tr><td>J2 after J1 \(%\)</td>(.*?)</tr>", scores
    )
    cells = re.findall(r'<td class="num">([^<]*)</td>', row.group(1))
    expected = [100 * v["nrms_error_aligned"], 100 * v["baseline"]["nrms_error_aligned"]]
    assert [float(c) for c in cells] == pytest.approx(expected, rel=1e-2)
    # Compensation shows (case 2, a short random run): the aligned error of the tuned loop
    # is below C2 = 1's.
    assert expected[0] < expected[1]
    hl = text[text.index('id="headline"') :]
    hl = hl[: hl.index('data-headline="magnitude"')]
    assert f"tuned: {100 * v['nrms_error_aligned']:.3g} %" in hl
    assert f"C2 = 1: {100 * v['baseline']['nrms_error_aligned']:.3g} %" in hl
    rows = {s.run: s for s in r.data.scores}
    assert rows["verify (compensated)"].nrms_error_aligned == v["nrms_error_aligned"]
    assert rows["compensated-random.mcap"].nrms_error_aligned is not None


def test_force_tracking_chart_follows_the_field_conventions(full):
    """Log-frequency axis, magnitude that switches to dB, phase in degrees with the
    designed delay's phase, and the phase error against it."""
    r, text = full
    ft = r.data.force
    c = json.loads(
        re.search(r'data-chart="force-tracking">(.*?)</script>', text, flags=re.S).group(1)
    )
    assert c["x"]["kind"] == "frequency" and c["x"]["log"] is True and c["x"]["unit"] == "Hz"
    mag, err, phase, perr = c["panels"]
    assert (
        mag["magnitude"] and mag["axis_db"] == "|f / f_des| (dB)" and mag["axis"] == "|f / f_des|"
    )
    assert phase["unit"] == "deg" and perr["unit"] == "deg" and err["unit"] == "%"
    x = np.array(c["x"]["values"])
    tau = ft.designed_delay_s
    delay = next(line for line in phase["lines"] if line["label"].startswith("designed delay"))
    np.testing.assert_allclose(delay["y"], -360 * x * tau, rtol=1e-6, atol=1e-6)
    curve = next(cv for cv in ft.curves if cv.label == "verify: compensated")
    line = next(line for line in perr["lines"] if line["label"] == "verify: compensated")
    y = np.array([np.nan if v is None else v for v in line["y"]])
    at = np.searchsorted(x, curve.frf.f_hz)
    expected = np.degrees(np.angle(curve.frf.h * np.exp(2j * np.pi * curve.frf.f_hz * tau)))
    np.testing.assert_allclose(y[at], expected, atol=1e-5)
    assert np.nanmax(np.abs(y)) == pytest.approx(curve.tracking.phase_error_max_deg, abs=1e-5)
    # The spec band is drawn on the magnitude and the phase error.
    assert mag["regions"][0]["y0"] == pytest.approx(1 - ft.spec.magnitude)
    assert perr["regions"][0]["y1"] == pytest.approx(ft.spec.phase_deg)


def test_force_tracking_curves_meet_the_physics(full):
    """The compensated run meets the case-2 target (+-1 %, 2 deg); C2 = 1 drops to about
    0.81 at 3 Hz (the simulated rig's anchor, README: 0.807); predictions from the model
    agree with the measured curves."""
    r, _ = full
    ft = r.data.force
    curves = {c.label: c for c in ft.curves}
    assert set(curves) == {
        "verify: compensated", "verify: C2 = 1", "predicted: compensated", "predicted: C2 = 1",
    }  # fmt: skip
    comp = curves["verify: compensated"].tracking
    assert 0.99 < comp.magnitude_min and comp.magnitude_max < 1.01
    assert comp.phase_error_max_deg < 2.0 and comp.spec_ratio <= 1.0
    base = curves["verify: C2 = 1"].tracking
    # 0.3 % noise per line (8 N lines, 1 N sensor noise, 3 periods): 1 % is 3 sigma.
    assert base.magnitude_min == pytest.approx(0.807, abs=0.01)
    assert base.magnitude_min_hz == pytest.approx(3.0)
    pred = curves["predicted: C2 = 1"].tracking
    assert pred.magnitude_min == pytest.approx(base.magnitude_min, abs=0.01)
    assert ft.designed_delay_s == pytest.approx(load_verify(r.data.verify.source).designed_delay_s)


@pytest.fixture(scope="module")
def force_feedback_report(tmp_path_factory):
    """The report of a verify run of the robust force-feedback design on paper-case1
    (``tests/designs.py``), with its model: a ``forcetune.coefficients/2`` file."""
    from forcetune.pipeline.verify import verify

    d = tmp_path_factory.mktemp("force-feedback")
    coeffs = designs.robust(1).coefficients.save(d / "coeffs.json")
    model = designs.simulated_model(1).save(d / "model.json")
    verify(coeffs, lr.rig(1), period_s=4.0, periods=4, transient_periods=2, random_period_s=8.0,
           out_dir=d / "verify")  # fmt: skip
    out = d / "report.html"
    r = report([], out=out, model=model, coefficients=coeffs, verify=d / "verify" / "verify.json")
    return r, out.read_text(encoding="utf-8")


def test_report_of_a_force_feedback_design(force_feedback_report):
    """The compensator section states the third filter and the law; the force-tracking
    prediction (model and coefficients, G_f fed the force) is what verify measured."""
    r, text = force_feedback_report
    assert "compensator" in r.sections and "force-tracking" in r.sections
    comp = text[text.index('<section id="compensator"') :]
    comp = comp[: comp.index("</section>")]
    assert FORMAT_FORCE_FEEDBACK in comp and LAW_FORCE_FEEDBACK in comp
    assert re.search(r"G_f \(force feedback\)</t[dh]><td>\d+ num / \d+ den coefficients \(m/N\),"
                     r" filter stable", comp)  # fmt: skip
    assert 'Verify: <span class="pass">PASS</span>' in text
    curves = {c.label: c for c in r.data.force.curves}
    measured, predicted = curves["verify: compensated"], curves["predicted: compensated"]
    assert measured.tracking.spec_ratio <= 1.0 and predicted.tracking.spec_ratio <= 1.0
    # The prediction at the measured lines, against the measurement's own noise (6 of its
    # standard deviations: the largest of ~80 complex Gaussian deviations is ~2).
    f = measured.frf.f_hz
    at = np.isin(predicted.frf.f_hz, f)
    assert at.sum() == f.size
    diff = np.abs(measured.frf.h - predicted.frf.h[at])
    assert np.max(diff) < 6 * np.median(measured.frf.std)


def test_tracking_scores_from_the_logs_match_the_rig_physics(chain, full):
    """J1-J3 computed by the report from the random-force logs against the simulator's own
    closed loop: the force it predicts for that f_des (exact lifted model, sensor noise
    aside) plus the load cell's noise (1 N RMS, 16-bit ADC over +-10 kN)."""
    r, _ = full
    rows = {s.run: s for s in r.data.scores}
    for prefix in ("compensated", "baseline"):
        log = read_log(chain.force_logs[f"{prefix}_random"])
        fs, _, (f_des, _) = log.aligned(["f_des", "f"])
        c = gather([log]).logs[0].coefficients  # what the run used (C2 = 1 with the model's k_lc)
        n = f_des.size
        bins = np.fft.rfftfreq(4 * n, 1 / fs)[:-1]  # below Nyquist
        h = (
            position_frf("paper-case2", bins, "meas_f")
            * c.g_r.frequency_response(bins, fs)
            / (1 - c.g_y.frequency_response(bins, fs) * position_frf("paper-case2", bins, "meas_x_st"))
        )  # fmt: skip
        y = np.fft.irfft(np.fft.rfft(f_des, 4 * n) * np.append(h, 0), 4 * n)[:n]
        noise2 = 1.0**2 + (20000 / 2**16) ** 2 / 12
        j2 = np.sqrt(np.mean((y - f_des) ** 2) + noise2) / np.sqrt(np.mean(f_des**2))
        ideal = tracking_indices(y, f_des, fs, periodic=False)
        row = rows[Path(chain.force_logs[f"{prefix}_random"]).name]
        assert row.source == "log samples"
        # J2: the noise's share is known to ~2 % of its 2 % contribution; 0.5 % is ample.
        assert row.nrms_error == pytest.approx(j2, rel=5e-3)
        # J1: sensor noise moves the correlation peak by far less than 0.05 ms.
        assert row.delay_ms == pytest.approx(ideal.delay_ms, abs=0.05)
        # J3: one noise sample (4 sigma = 4 N) can move the peak error.
        assert abs(row.peak_error - ideal.peak_error) < 4.0 / np.max(np.abs(f_des))
    # The compensated force arrives late by the designed delay (the inner loop is a delay
    # only to within 0.74 deg over the band: 0.2 ms at 10 Hz).
    j1 = rows["compensated-random.mcap"].delay_ms
    assert j1 == pytest.approx(1e3 * r.data.verify.designed_delay_s, abs=0.3)
    # The verify file's figures are shown as recorded.
    v = r.data.verify.compensated
    assert rows["verify (compensated)"].nrms_error == v.nrms_error


def test_json_summary(cli, chain, tmp_path):
    out = tmp_path / "r.html"
    res = cli("report", chain.position, "--coeffs", chain.coeffs, "--out", out, "--json")
    assert res.code == 0, res.err
    s = res.json()
    assert list(s) == [
        "out", "pdf", "size_bytes", "sections", "figures", "logs", "verify_logs", "model",
        "model_origin", "coefficients", "verify", "verify_pass", "hybrid", "events", "warnings",
        "wall_s",
    ]  # fmt: skip
    assert s["out"] == str(out) and s["size_bytes"] == out.stat().st_size and s["pdf"] is None
    assert s["model_origin"] == "logs" and s["verify_pass"] is None and s["hybrid"] is None
    # A designed compensator and a model: its predicted tracking is shown.
    assert "compensator" in s["sections"] and "force-tracking" in s["sections"]
    assert "scores" not in s["sections"]  # no force run, no J1-J3


# -- reports of less ------------------------------------------------------------------
def test_position_log_alone_identifies_the_rig(chain):
    log = read_log(chain.position)
    d = gather([log])
    assert d.model_origin == "logs" and d.force is None and not d.scores
    rig = load_rig("paper-case2")
    # A 3-period, 40-line run still gets m and k to 0.5 % (identification's own accuracy).
    assert d.model.structure.m_st == pytest.approx(rig.structure.m_st, rel=5e-3)
    assert d.model.structure.k_st == pytest.approx(rig.structure.k_st, rel=5e-3)
    assert [x.excitation.id for x in d.excitations] == [log.metadata["excitation_id"]]
    checks = {c.quantity: c for c in d.excitations[0].checks}
    assert set(checks) == {"stroke", "velocity", "acceleration"} and checks["stroke"].ok
    assert {c.quantity for c in d.logs[0].peaks} == {"stroke", "force", "valve"}


def test_refused_identification_falls_back_to_measured_frfs(chain):
    """A limit event inside the measured periods: identify refuses the log; the report
    says why and still shows the FRFs measured from it."""
    log = read_log(chain.position)
    t0 = log.signal("x_p").t0_ns
    log.events.append(Event(t0 + 4 * 10**9, "velocity", "test event", "x_p", 1.2, 1.0))
    d = gather([log])
    assert d.model is None
    assert any("no model identified" in w.message and "velocity event" in w.message
               for w in d.warnings)  # fmt: skip
    text, info = render(d)
    assert "frf" in info["sections"] and "test event" in text  # the event is listed
    frfs = {rel: frf for _, rel, frf in d.frfs}
    assert set(frfs) == {"inner_loop", "structure", "compliance"}
    il = frfs["inner_loop"]
    # x_p noise 1 um on 2 mm of command over 40 lines: well under 0.5 % per line.
    np.testing.assert_allclose(il.h, inner_loop_frf("paper-case2", il.f_hz), rtol=5e-3)
    assert frfs["compliance"].h.real.mean() == pytest.approx(19440.0, rel=5e-3)


def test_force_log_without_verify(chain):
    """A compensated force run alone: the spec is forcetune's default, tau_d comes from the
    coefficients attached to the log, J1-J3 from its samples."""
    log = read_log(chain.force_logs["compensated_multisine"])
    d = gather([log])
    assert d.model is None  # a force run is not identified by the report
    (curve,) = d.force.curves
    assert curve.compensation == "compensated" and curve.kind == "measured"
    tau = d.logs[0].coefficients.delay["designed_delay_s"]
    assert d.force.designed_delay_s == tau and "default spec" in d.force.spec_source
    assert curve.tracking.spec_ratio < 1.0
    (row,) = d.scores
    assert row.window.startswith("3 measured periods")


def test_odd_grid_reports_distortion_levels(tmp_path):
    """Random-odd grid: the detection lines are analysed; on the linear simulator the
    odd-line level stays within the noise (nothing detected)."""
    from forcetune.excitation import design_multisine
    from forcetune.simulator import simulate

    ms = design_multisine(period_s=2.0, periods=3, grid="random-odd", phase_method="schroeder",
                          fade_s=1.0)  # fmt: skip
    log = simulate("paper-case2", ms, seed=2).log
    d = gather([log], identify_model=False)
    rows = {r["channel"]: r for r in d.distortion}
    assert set(rows) == {"x_p", "f", "x_st"}
    assert rows["x_p"]["odd_lines"] > 5 and rows["x_p"]["odd_db"] is None


# -- figures and helpers ----------------------------------------------------------------
def test_envelope_keeps_every_peak_and_gaps():
    rng = np.random.default_rng(0)
    x = rng.standard_normal(100_003)
    x[5000:6000] = np.nan
    t = np.arange(x.size) / 1024.0
    to, xo = envelope(t, x, bins=1000)
    assert xo.size <= 2000 and np.all(np.diff(to) >= 0)
    assert np.nanmax(xo) == np.nanmax(x) and np.nanmin(xo) == np.nanmin(x)
    # Each chunk's extremes are there: the envelope bounds the signal chunk by chunk.
    assert np.isnan(xo).sum() >= 2 * 8  # whole NaN chunks stay NaN (the line breaks)
    short = np.arange(20.0)
    ts, xs = envelope(short, short, bins=10)  # 2 bins or fewer samples: unchanged
    assert np.array_equal(ts, short) and np.array_equal(xs, short)


def test_long_records_are_carried_as_their_envelope_within_the_budget(chain):
    """A page whose logs hold more samples than it carries: the long records travel as
    the min/max of every k samples (every peak kept), the zoom on the largest error with
    its samples."""
    from forcetune.report.figures import time_history_budget, time_history_charts

    e = gather([read_log(chain.force_logs["compensated_multisine"])]).logs[0]
    _, _, (f_des, f) = e.log.aligned(["f_des", "f"])
    assert time_history_budget([e]) is None  # a short run: every sample
    cap = time_history_budget([e], total=4000)
    assert cap == 2000  # two signals share the 4000 samples
    main, zoom = time_history_charts(e, choose_units({}), "t", cap)
    k = int(np.ceil(2 * f.size / cap))
    assert main.axis.samples_per_point == k and main.axis.n <= cap + 2
    assert main.axis.sample_rate_hz == pytest.approx(2 * 1024.0 / k)
    assert "min/max of every" in main.title
    y = main.panels[0].lines[1].y
    assert np.nanmax(y) == np.nanmax(f) and np.nanmin(y) == np.nanmin(f)
    err = main.panels[1].lines[0]
    assert err.difference_of is None  # the envelope of f - f_des, not a difference of two
    assert np.nanmax(err.y) == pytest.approx(np.nanmax(f - f_des))
    assert zoom.axis.samples_per_point == 1 and zoom.axis.sample_rate_hz == 1024.0
    assert chart_json(main)["x"]["per_point"] == k


def test_tracking_indices_of_a_delayed_sine():
    """f = f_des delayed by tau: J2 = 2 sin(w tau / 2) / 1 exactly (RMS over whole cycles),
    J3 the same for a sine, J1 = tau to a hundredth of a sample (parabolic peak)."""
    fs, f0, tau = 1024.0, 4.0, 5.3e-3
    t = np.arange(int(10 * fs)) / fs  # 40 whole cycles
    f_des = 100 * np.sin(2 * np.pi * f0 * t)
    f = 100 * np.sin(2 * np.pi * f0 * (t - tau))
    s = tracking_indices(f, f_des, fs, periodic=False)
    expected = 2 * np.sin(np.pi * f0 * tau)
    assert s.nrms_error == pytest.approx(expected, rel=1e-6)
    assert s.peak_error == pytest.approx(expected, rel=1e-3)  # sampled peak of the sine
    # A sine's correlation peak is a cosine: the parabola through 3 samples is off by
    # ~(w dt)^2/24 of a sample, far below 0.01 sample.
    assert s.delay_s * fs == pytest.approx(tau * fs, abs=0.01)
    assert s.correlation == pytest.approx(1.0, abs=1e-3)
    with pytest.raises(InputError, match="zero throughout"):
        tracking_indices(f[:100], np.zeros(100), fs, periodic=False)


def test_svg_ids_are_scoped():
    svg = ('<?xml version="1.0"?>\n<svg><defs><path id="m1"/><clipPath id="p2"/></defs>'
           '<use xlink:href="#m1"/><g clip-path="url(#p2)" id="figure_1"/></svg>')  # fmt: skip
    out = scope_ids(svg, "f3-")
    assert out.startswith("<svg")
    assert 'id="f3-m1"' in out and 'xlink:href="#f3-m1"' in out and "url(#f3-p2)" in out
    assert 'id="figure_1"' not in out


def test_svg_styles_become_presentation_attributes():
    svg = ('<svg><defs><style type="text/css">*{stroke-linejoin: round; stroke-linecap: butt}'
           '</style></defs><path d="M 1.234567 2.5 L 3.999999 -4.123456" style="fill: none;'
           ' stroke: #1f77b4; stroke-width: 1.5"/><text style="font-size: 10px; font-family:'
           " 'DejaVu Sans'\">a</text></svg>")  # fmt: skip
    out = round_coordinates(presentation_attributes(svg))
    assert "style" not in out
    assert out.startswith('<svg stroke-linejoin="round" stroke-linecap="butt">')
    assert (
        '<path d="M 1.23 2.5 L 3.99 -4.12" fill="none" stroke="#1f77b4" stroke-width="1.5"/>' in out
    )
    assert 'font-family="&#x27;DejaVu Sans&#x27;"' in out and 'font-size="10px"' in out


def test_page_units_one_engineering_prefix_per_quantity():
    assert [engineering_power(v) for v in (4.9e-3, 78.0, 27320.0, 0.0, 1e-4, 999.0)] == [
        -3, 0, 3, 0, -6, 0,
    ]  # fmt: skip
    u = choose_units({"displacement": [4.9e-3, 1e-4], "force": [78.0], "stiffness": [27320.0],
                      "compliance": [1.8e-3], "pressure": [2.1e6]})  # fmt: skip
    assert [u.symbol(q) for q in ("displacement", "force", "stiffness", "compliance", "pressure")] == [
        "mm", "N", "kN/m", "mm/N", "MPa",
    ]  # fmt: skip
    assert u.scale("displacement") == 1e3 and u.scale("stiffness") == 1e-3
    # Fixed by convention whatever the values: delays in ms, time in s, mass in kg.
    assert (u.symbol("delay"), u.symbol("time"), u.symbol("mass"), u.symbol("frequency")) == (
        "ms", "s", "kg", "Hz",
    )  # fmt: skip
    assert u.label("x_cmd", "displacement") == "x_cmd (mm)" and u.label("zeta", "ratio") == "zeta"
    # A quantity the page does not show keeps its SI unit.
    assert u.symbol("velocity") == "m/s"


def test_packed_signals_come_back_at_full_resolution():
    rng = np.random.default_rng(1)
    q = 20000 / 2**16  # a 16-bit ADC over +-10 kN
    adc = np.round((50 * np.sin(np.arange(50_000) / 40) + rng.normal(0, 1, 50_000)) / q) * q
    adc[1000:1010] = np.nan
    p = pack(adc)
    assert p.exact and p.step == pytest.approx(q) and p.nan == [(1000, 10)]
    back = unpack(p.to_json())
    assert np.array_equal(np.isnan(back), np.isnan(adc))
    np.testing.assert_allclose(back, adc, rtol=0, atol=1e-9)
    assert len(p.data) < 1.5 * adc.size  # about 1 byte a sample, against 8
    smooth = np.cumsum(rng.normal(size=20_000))  # not on any grid
    p = pack(smooth)
    assert not p.exact
    assert p.step == pytest.approx(np.ptp(smooth) / 65534)
    assert np.max(np.abs(unpack(p) - smooth)) <= p.step / 2 * (1 + 1e-9)
    assert (
        unpack(pack(np.full(10, np.nan))).size == 10
        and np.isnan(unpack(pack(np.full(10, np.nan)))).all()
    )
    assert np.array_equal(unpack(pack(np.full(7, 3.5))), np.full(7, 3.5))


def test_chart_json_of_a_time_and_a_frequency_chart():
    t = Chart("t", "t", TimeAxis(0.5, 1024.0, 300),
              (Panel("force", "N", (Line("f", np.arange(300.0)), Line("e", np.ones(300), difference_of=("f", "f")))),))  # fmt: skip
    d = chart_json(t)
    assert d["x"] == {
        "kind": "time",
        "t0": 0.5,
        "fs": 1024.0,
        "n": 300,
        "label": "time",
        "unit": "s",
        "per_point": 1,
    }
    np.testing.assert_array_equal(unpack(d["panels"][0]["lines"][0]["y"]), np.arange(300.0))
    assert d["panels"][0]["lines"][1]["y"] == {"difference": ["f", "f"]}
    f = np.array([0.5, 1.0, 2.0])
    c = Chart("c", "c", FrequencyAxis(f), (Panel("|H|", "", (Line("m", np.array([1.0, np.nan, 0.5])),), magnitude=True),))  # fmt: skip
    d = chart_json(c)
    assert d["x"]["values"] == [0.5, 1.0, 2.0] and d["x"]["log"] is True and d["x"]["unit"] == "Hz"
    assert d["panels"][0]["lines"][0]["y"] == [1.0, None, 0.5]
    assert d["panels"][0]["axis_db"] == "|H| (dB)"
    with pytest.raises(ValueError, match="positive frequencies"):
        FrequencyAxis(np.array([0.0, 1.0]))
    with pytest.raises(ValueError, match="points"):
        Chart("c", "c", FrequencyAxis(f), (Panel("a", "", (Line("m", np.ones(2)),)),))
    with pytest.raises(ValueError, match="difference"):
        Chart(
            "c",
            "c",
            FrequencyAxis(f),
            (Panel("a", "", (Line("m", np.ones(3), difference_of=("x", "m")),)),),
        )


# -- bad input ----------------------------------------------------------------------------
def test_log_without_usable_signals(cli, tmp_path):
    sig = Signal("u", np.zeros(100), 1024.0, 0, "V")
    path = write_log(Log({"u": sig}, metadata={"mode": "position"}), tmp_path / "u.mcap")
    err = _one_line_error(cli("report", path, "--out", tmp_path / "r.html"))
    assert "no signal the report can use" in err and "u.mcap" in err
    assert not (tmp_path / "r.html").exists()


def test_model_of_another_rig_is_refused(cli, chain, tmp_path):
    d = json.loads(chain.model.read_text())
    d["provenance"]["rig"] = "paper-case1"
    other = tmp_path / "other-model.json"
    other.write_text(json.dumps(d))
    err = _one_line_error(cli("report", chain.position, "--model", other, "--out", tmp_path / "r.html"))  # fmt: skip
    assert "other-model.json" in err and "'paper-case1'" in err and "'paper-case2'" in err
    assert not (tmp_path / "r.html").exists()


def test_coefficients_at_another_rate_are_refused(cli, chain, tmp_path):
    c2_one(19440.0, 2048.0).save(tmp_path / "c2k.json")
    err = _one_line_error(
        cli("report", chain.position, "--coeffs", tmp_path / "c2k.json", "--out", tmp_path / "r.html")
    )  # fmt: skip
    assert "c2k.json" in err and "2048 Hz" in err and "1024 Hz" in err


def test_verify_of_another_rig_and_malformed_verify_files(cli, chain, tmp_path):
    d = json.loads(chain.verify.read_text())
    d["rig"]["name"] = "lab-rig"
    bad_rig = chain.verify.parent / "other-rig.json"
    bad_rig.write_text(json.dumps(d))
    try:
        err = _one_line_error(cli("report", chain.position, "--verify", bad_rig, "--out", tmp_path / "a.html"))  # fmt: skip
        assert "'lab-rig'" in err
    finally:
        bad_rig.unlink()
    d = json.loads(chain.verify.read_text())
    del d["baseline"]["peak_error"]
    (tmp_path / "v.json").write_text(json.dumps(d))
    err = _one_line_error(cli("report", "--verify", tmp_path / "v.json", "--out", tmp_path / "b.html"))  # fmt: skip
    assert "baseline.peak_error" in err
    (tmp_path / "w.json").write_text(json.dumps({"format": "forcetune.model/1"}))
    err = _one_line_error(cli("report", "--verify", tmp_path / "w.json", "--out", tmp_path / "c.html"))  # fmt: skip
    assert "not a forcetune.verify/1 file" in err
    for key, value, message in (
        ("frf", "x", "frf must be a table"),
        ("logs", ["a"], "logs must be a table"),
        ("warnings", "abc", "warnings must be a list"),
        ("rig", 3, "rig must be a table"),
    ):
        d = json.loads(chain.verify.read_text())
        d[key] = value
        (tmp_path / "t.json").write_text(json.dumps(d))
        err = _one_line_error(cli("report", "--verify", tmp_path / "t.json", "--out", tmp_path / "d.html"))  # fmt: skip
        assert message in err


def test_nothing_to_report_and_missing_files(cli, tmp_path):
    assert "nothing to report" in _one_line_error(cli("report", "--out", tmp_path / "r.html"))
    err = _one_line_error(cli("report", tmp_path / "none.mcap", "--out", tmp_path / "r.html"))
    assert "none.mcap does not exist" in err


def test_existing_output_is_kept_without_force(cli, chain, tmp_path):
    out = tmp_path / "r.html"
    out.write_text("the lab's own notes")
    err = _one_line_error(cli("report", chain.position, "--out", out))
    assert "already exists" in err and out.read_text() == "the lab's own notes"
    res = cli("report", chain.position, "--out", out, "--force")
    assert res.code == 0, res.err
    assert out.read_text().startswith("<!DOCTYPE html>")
    assert [p.name for p in tmp_path.iterdir()] == ["r.html"]  # no temporary left behind
    # An ordinary file for the lab to share: the umask's permissions, not mkstemp's 0600.
    umask = os.umask(0)
    os.umask(umask)
    assert out.stat().st_mode & 0o777 == 0o666 & ~umask


def test_pdf_without_chromium_is_a_clear_error(cli, chain, tmp_path, monkeypatch):
    monkeypatch.setenv("FORCETUNE_CHROMIUM", str(tmp_path / "no-such-browser"))
    out = tmp_path / "r.html"
    err = _one_line_error(cli("report", chain.position, "--out", out, "--pdf"))
    assert "--pdf needs headless Chromium" in err
    assert not out.exists()  # refused before any work


def test_demo_sized_report_stays_under_5_mb(tmp_path_factory):
    """The issue's size target on a demo-sized test: 8 s periods (157 lines), 4 measured
    periods, a minute of random force, position log + model + coefficients + verify with
    its 4 force logs; every sample of every time history is in it."""
    c, html = demo_sized_report(tmp_path_factory)
    size = html.stat().st_size
    print(f"\ndemo-sized report: {size / 1e6:.2f} MB")
    assert size < 5e6
    text = html.read_text()
    assert re.findall(r'<section id="([^"]+)"', text) == FULL_SECTIONS
    charts = {
        m.group(1): json.loads(m.group(2))
        for m in re.finditer(r'data-chart="([^"]+)">(.*?)</script>', text, flags=re.S)
    }
    # The compensated multisine's force at full resolution: exact (the ADC's grid).
    log = read_log(c.force_logs["compensated_multisine"])
    _, _, (f_des, f) = log.aligned(["f_des", "f"])
    main = charts["time-1"]
    assert main["x"]["n"] == f.size > 40_000  # 5 periods of 8 s
    lines = {line["label"]: line for line in main["panels"][0]["lines"]}
    assert lines["f (achieved)"]["y"]["exact"]
    np.testing.assert_allclose(unpack(lines["f (achieved)"]["y"]), f, rtol=0, atol=1e-9)
    packed = lines["f_des (desired)"]["y"]
    assert np.max(np.abs(unpack(packed) - f_des)) <= packed["step"] / 2 * (1 + 1e-9)
    # The error is carried as f - f_des, not as a third signal.
    assert main["panels"][1]["lines"][0]["y"] == {"difference": ["f (achieved)", "f_des (desired)"]}
    # The static (print) figure stays small whatever the run's length: drawn through its
    # envelope.
    static = re.search(
        r'<figure id="fig-time-1".*?<div class="static">(.*?)</div>', text, flags=re.S
    )
    assert len(static.group(1)) < 250_000


def test_foreign_csv_log_through_a_channel_map(cli, tmp_path):
    """A controller's CSV export (no metadata, no attachments) read with --map: the
    report shows what it can, provenance and time histories."""
    data = Path(__file__).parents[1] / "data"
    out = tmp_path / "csv.html"
    res = cli("report", data / "rig-controller.csv", "--map", data / "rig-controller-map.toml",
              "--out", out, "--json")  # fmt: skip
    assert res.code == 0, res.err
    assert res.json()["sections"] == ["summary", "time-histories", "events", "provenance"]
    text = out.read_text()
    assert "rig-controller.csv" in text and "x_cmd [m] from cmd_mm" in text  # its mapping
    # what is known of a foreign log, not "(?)" and "-" (issue 23 item 12, outside pass)
    assert "<td>rig-controller.csv (CSV)</td>" in text and "(?)" not in text
    assert "<th>rig</th><td>not recorded in the log</td>" in text
    err = _one_line_error(cli("report", data / "rig-controller.csv", "--out", tmp_path / "x.html"))
    assert "channel map" in err


def test_verify_logs_that_are_missing_are_a_warning(chain, tmp_path):
    """A verify file copied without its logs: the report still shows its figures and says
    which time histories are missing."""
    moved = tmp_path / "verify.json"
    moved.write_bytes(chain.verify.read_bytes())
    r = report([chain.position], out=tmp_path / "r.html", verify=moved)
    assert r.data.verify_logs == [] and r.data.verify.passed is True
    missing = [w.message for w in r.data.warnings if w.source == "verify"]
    assert sum("not found" in m for m in missing) == 4
    assert "force-tracking" in r.sections and "scores" in r.sections


def test_limit_events_are_listed_and_flag_the_frf():
    """C2 = 1 at 200 N on the resonant case drives the piston past its velocity limit (the
    structure's 3 Hz resonance needs more flow than the valve has): the events are listed,
    the FRF of those periods is flagged, the valve peak is shown over its limit."""
    from forcetune.excitation import design_multisine
    from forcetune.simulator import simulate

    ms = design_multisine(kind="force", peak=200.0, period_s=2.0, periods=3,
                          phase_method="schroeder", fade_s=1.0)  # fmt: skip
    log = simulate("paper-case1", ms, mode="force", seed=0).log
    assert log.events
    d = gather([log])
    notes = [w.message for w in d.warnings]
    assert any("during the measured periods" in m and "velocity" in m for m in notes)
    peaks = {c.quantity: c for c in d.logs[0].peaks}
    assert not peaks["valve"].ok and peaks["stroke"].ok
    text, _ = render(d)
    assert f"{len(log.events)} event(s)" in text
    assert all(e.message in text for e in log.events[:3])


def test_a_value_without_a_standard_deviation_is_shown_alone():
    """An outside pass read "low-frequency delay (ms) | 6.0149 ± -" in the summary."""
    from forcetune.report.markup import pm

    assert pm(6.0149e-3, None, 5, 1e3) == "6.0149"
    assert pm(6.0149e-3, float("nan"), 5, 1e3) == "6.0149"
    assert pm(6.0149e-3, 1.2e-5, 5, 1e3) == "6.0149 ± 0.012"
    assert pm(None, 1.0) == "-"
