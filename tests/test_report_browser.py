"""The report in a real browser: headless Chromium (Debian's ``chromium``) driven by
``playwright-core`` (npm) opens the HTML file, draws every figure as an interactive chart,
makes no network request and logs no console message; the charts are driven as a person
would (drag to zoom a time history and an FRF, Shift+drag to pan, hover to read the
cursor, toggle a series, switch dB/linear) and what they show is compared with the data;
the print view shows the static figures, one section per page; the screenshot is not
blank; the time until every chart is drawn is measured and printed.

Set-up done by the test itself, so CI on a fresh machine runs it: ``apt-get install
chromium`` when ``/usr/bin/chromium`` is missing (as root, with apt), and
``playwright-core`` pinned into ``tests/.node/report-browser`` (git-ignored; playwright-core
downloads no browser of its own).  Skipped, with the reason, only where one of them cannot
be had.
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from nodepkgs import ensure_packages, run_json
from reportchain import build_chain, demo_sized_report

from forcetune.logs import read_log
from forcetune.pipeline.report import report
from forcetune.report import load_verify
from forcetune.report.pdf import CHROMIUM_FLAGS

HERE = Path(__file__).parent
NODE_DIR = HERE / ".node" / "report-browser"
SCRIPT = HERE / "node" / "report_browser.cjs"
CHROMIUM = Path("/usr/bin/chromium")
#: Pinned so the test means the same thing on every machine.
PACKAGES = {"playwright-core": "1.65.2"}
APT_PACKAGES = ["chromium", "fonts-dejavu-core"]


def _apt_install() -> str | None:
    """Install Chromium with apt; the reason it cannot be done, or None."""
    apt = shutil.which("apt-get")
    if apt is None:
        return "apt-get is not available to install chromium"
    if os.geteuid() != 0:
        return "not root: cannot apt-get install chromium"
    env = {**os.environ, "DEBIAN_FRONTEND": "noninteractive"}
    cmd = [apt, "install", "-y", "-q", "--no-install-recommends", *APT_PACKAGES]
    last = ""
    for attempt in range(2):
        if attempt:  # package lists missing or stale: refresh once
            subprocess.run([apt, "update", "-q"], env=env, capture_output=True, timeout=600)
        proc = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=1200)
        if proc.returncode == 0 and CHROMIUM.exists():
            return None
        lines = [ln for ln in (proc.stderr + proc.stdout).splitlines() if ln.strip()]
        last = lines[-1] if lines else f"exit {proc.returncode}"
    return f"apt-get install chromium failed: {last}"


@pytest.fixture(scope="module")
def chromium() -> str:
    if not CHROMIUM.exists():
        reason = _apt_install()
        if reason:
            pytest.skip(reason)
    return str(CHROMIUM)


@pytest.fixture(scope="module")
def browser(chromium):
    node = ensure_packages(NODE_DIR, PACKAGES, "browser test")
    # Playwright passes --headless itself; the other flags are the report's PDF printer's.
    flags = json.dumps([f for f in CHROMIUM_FLAGS if f != "--headless"])

    def run(html: Path, shot: Path, plan: list | None = None) -> dict:
        args = [chromium, html, shot, flags] + ([json.dumps(plan)] if plan else [])
        return run_json(node, SCRIPT, NODE_DIR, *args, timeout=300)

    return run


@pytest.fixture(scope="module")
def chain(tmp_path_factory):
    return build_chain(tmp_path_factory.mktemp("browser"), grid="random-odd")


@pytest.fixture(scope="module")
def full(chain, tmp_path_factory):
    return report(
        [chain.position],
        out=tmp_path_factory.mktemp("browser-report") / "report.html",
        model=chain.model,
        coefficients=chain.coeffs,
        verify=chain.verify,
    )


def _pixels(png: Path) -> np.ndarray:
    from matplotlib.image import imread

    img = imread(png)  # floats 0..1, shape (h, w, channels)
    return img[..., :3].mean(axis=2)


def _number(text: str, label: str) -> float:
    """The number after ``label`` in a readout line (``f (achieved) 45.12 N``)."""
    m = re.search(re.escape(label) + r" (-?[0-9.]+(?:e[-+]?[0-9]+)?)", text)
    assert m, (label, text)
    return float(m.group(1))


#: Results first, provenance last (issue 23 item 7).
EXPECTED = [
    "summary", "force-tracking", "scores", "frf", "distortion", "compensator",
    "time-histories", "excitation", "events", "provenance",
]  # fmt: skip


@pytest.fixture(scope="module")
def full_run(browser, chain, full, tmp_path_factory):
    """One browser session on the full report: its layout, the plan of
    :func:`test_charts_zoom_pan_and_read_the_data` acted out, then print (the two tests
    share it: a browser launch and a page render each cost seconds)."""
    shot = tmp_path_factory.mktemp("browser-shot") / "shot.png"
    return browser(full.path, shot, zoom_plan(chain)), shot


def zoom_plan(chain) -> list[dict]:
    """Zoom a force run's time history and the force-tracking FRF, read, pan, toggle."""
    key = "time-1"  # the first verify log: compensated multisine
    return [
        {"do": "zoom", "key": key, "panel": 0, "x0": 2.0, "x1": 4.0},
        {"do": "zoom", "key": key, "panel": 0, "x0": 3.0, "x1": 3.3},
        {"do": "read", "key": key, "panel": 0, "x": 3.15},
        {"do": "read", "key": key, "panel": 1, "x": 3.15},
        {"do": "pan", "key": key, "panel": 0, "x0": 3.25, "x1": 3.1},
        {"do": "reset", "key": key},
        {"do": "zoom", "key": "force-tracking", "panel": 0, "x0": 2.0, "x1": 6.0},
        {"do": "read", "key": "force-tracking", "panel": 0, "x": 3.0},
        {"do": "toggle", "key": "force-tracking", "label": "predicted: C2 = 1"},
        {"do": "db", "key": "force-tracking"},
        {"do": "read", "key": "force-tracking", "panel": 0, "x": 3.0},
    ]


def test_every_section_and_chart_renders_offline(full, full_run):
    r = full
    assert r.sections == EXPECTED
    got, shot = full_run
    print(f"\nopen time (navigation to every chart drawn): {got['openMs']} ms; page:"
          f" {got['timing']}")  # fmt: skip

    # No request but the report itself, nothing failed, nothing on the console (a CSP
    # violation, a script error or a chart that could not be drawn would be there).
    assert got["requests"] == [got["url"]], got["requests"]
    assert got["failed"] == [] and got["console"] == [], got["console"]
    lay = got["layout"]
    assert lay["chartErrors"] == []
    assert lay["scripts"] == 2  # uPlot and charts.js; the rest are JSON data blocks
    assert lay["dataBlocks"] == r.figures
    assert [s["id"] for s in lay["sections"]] == EXPECTED
    assert lay["toc"] == [f"#{k}" for k in EXPECTED]
    assert lay["width"] <= 1100  # laid out within the page width
    # The first screen: verdict, J2 after J1, worst |f/f_des| and phase error, each of the
    # tuned compensator next to C2 = 1.
    heads = {h["key"]: h for h in lay["headline"]}
    assert list(heads) == ["verdict", "j2-aligned", "magnitude", "phase"]
    assert "PASS" in heads["verdict"]["text"]
    for key in ("j2-aligned", "magnitude", "phase"):
        assert "tuned:" in heads[key]["text"] and "C2 = 1:" in heads[key]["text"], key
    figures = 0
    for s in lay["sections"]:
        assert s["heading"] and s["width"] > 500 and s["height"] > 60, s["id"]
        for f in s["figures"]:
            figures += 1
            # Drawn live (static hidden on screen), one canvas per panel, zoomable.
            assert f["live"] and not f["staticShown"], f["key"]
            assert f["canvases"] == f["panels"] >= 1 and f["zoomable"], f["key"]
            assert f["liveBox"]["width"] > 500 and f["liveBox"]["height"] > 150, f["key"]
    assert figures == r.figures
    for key in ("excitation", "frf", "force-tracking", "time-histories", "distortion"):
        assert next(s for s in lay["sections"] if s["id"] == key)["figures"], key
    # Printing: every section after the summary starts a page, and the static figures
    # (with real drawing in them) replace the live ones.
    breaks = {p["id"]: p["breakBefore"] for p in got["print"]["sections"]}
    assert breaks["summary"] != "page"
    assert all(breaks[k] == "page" for k in EXPECTED[1:])
    for f in got["print"]["figures"]:
        assert f["staticShown"] and not f["liveShown"], f["key"]
        assert f["svgWidth"] > 500 and f["paths"] > 10 and f["texts"] > 5, f["key"]
        assert f["graphics"]["width"] > 300 and f["graphics"]["height"] > 100, f["key"]
    assert got["pdf_pages"] >= len(EXPECTED)
    # Provenance comes last, collapsed on screen and open in print (issue 23 item 7); a
    # log axis labels its ticks with their values, never "0".
    assert lay["provenanceOpen"] is False and got["print"]["provenanceHeight"] > 100
    assert lay["logTicks"], "no chart with a log y axis"
    for ticks in lay["logTicks"]:
        assert ticks == ["0.000001", "0.000002", "", "0.001", "10"], ticks
    assert lay["linTicks"], "no chart with a linear y axis"
    for ticks in lay["linTicks"]:  # uPlot's own format read them "1", "1", "1"
        assert ticks == ["0.9998", "0.9999", "1.0000"], ticks

    # The screenshot is a page with content, not a blank one.
    px = _pixels(shot)
    assert px.shape[0] > 3000  # a long page: all sections laid out
    assert px.std() > 0.08
    assert np.mean(px < 0.9) > 0.02


def test_charts_zoom_pan_and_read_the_data(chain, full_run):
    """Zoom a force run's time history and the force-tracking FRF by dragging, pan with
    Shift+drag, read the cursor, toggle a series, switch to linear magnitude; what the page
    shows is what the logs and the verify file hold."""
    log = read_log(chain.force_logs["compensated_multisine"])
    fs, t0_ns, (f_des, f) = log.aligned(["f_des", "f"])
    t0 = (t0_ns - log.signals["f"].t0_ns) * 1e-9  # the log starts with these signals
    base = load_verify(chain.verify).frf["baseline"]
    k3 = int(np.argmin(np.abs(base.f_hz - 3.0)))
    got, _ = full_run
    assert got["console"] == [] and got["requests"] == [got["url"]]
    a = {i: x for i, x in enumerate(got["actions"])}
    n = f.size
    full_x = [t0, t0 + (n - 1) / fs]

    # Zoom 1: the window dragged (to a pixel of the full view: 8 s over ~850 px), drawn
    # through the min/max envelope (2 s is more samples than 2 per pixel).
    px_full = (full_x[1] - full_x[0]) / 800
    assert a[0]["x"][0] == pytest.approx(2.0, abs=2 * px_full)
    assert a[0]["x"][1] == pytest.approx(4.0, abs=2 * px_full)
    assert a[0]["envelope"] > 1
    # Zoom 2: 0.3 s, fewer samples than pixels: every sample in the window is drawn.
    lo, hi = a[1]["x"]
    assert lo == pytest.approx(3.0, abs=0.01) and hi == pytest.approx(3.3, abs=0.01)
    assert a[1]["envelope"] == 1
    i0, i1 = round((lo - t0) * fs), round((hi - t0) * fs)
    assert a[1]["points"] == i1 - i0 + 1
    # The cursor at 3.15 s reads the sample there, from the log, in N.
    r = a[2]
    k = r["readoutIndex"]
    assert r["readoutX"] == pytest.approx(t0 + k / fs, abs=1e-9)
    assert abs(r["readoutX"] - 3.15) < 0.3 / 700 + 1 / fs  # a pixel of the zoomed view
    for label, data in (("f_des (desired)", f_des), ("f (achieved)", f)):
        shown = _number(r["readout"], label)
        assert shown == pytest.approx(data[k], rel=1e-5, abs=1e-3), label
        assert r["readoutValues"][label] == pytest.approx(data[k], abs=5e-3), label
    assert " N" in r["readout"] and "t = " in r["readout"]
    # The error panel reads f - f_des at the same sample (the cursor is synced).
    err = a[3]
    assert err["readoutIndex"] == k
    assert _number(err["readout"], "f - f_des") == pytest.approx(f[k] - f_des[k], abs=5e-3)
    # Pan: Shift+drag by -0.15 s moves the window by +0.15 s (the view follows the hand).
    pan = a[4]
    assert pan["x"][0] - lo == pytest.approx(0.15, abs=0.01)
    assert pan["x"][1] - pan["x"][0] == pytest.approx(hi - lo, abs=2 / fs)
    # Reset: the whole record again, with its peaks (the envelope keeps the maximum).
    assert a[5]["x"] == pytest.approx(full_x, abs=1e-9)
    assert max(a[5]["maxDrawn"][:2]) == pytest.approx(max(np.nanmax(f), np.nanmax(f_des)), abs=1e-3)

    # FRF: zoomed on a log axis, the cursor at 3 Hz reads the verify file's C2 = 1 line.
    z = a[6]
    assert np.log10(z["x"][0]) == pytest.approx(np.log10(2.0), abs=0.01)
    assert np.log10(z["x"][1]) == pytest.approx(np.log10(6.0), abs=0.01)
    r = a[7]
    assert r["readoutX"] == pytest.approx(base.f_hz[k3])
    assert r["yLabel"] == "|f / f_des| (dB)" and r["db"] is True
    expected_db = 20 * np.log10(np.abs(base.h[k3]))
    assert _number(r["readout"], "verify: C2 = 1") == pytest.approx(expected_db, abs=1e-4)
    assert "dB" in r["readout"] and "frequency = " in r["readout"] and "Hz" in r["readout"]
    # Toggle: the series is hidden in the chart and gone from the readout.
    assert "predicted: C2 = 1" not in a[8]["shown"] and "verify: C2 = 1" in a[8]["shown"]
    r = a[10]
    assert r["db"] is False and r["yLabel"] == "|f / f_des|"
    assert _number(r["readout"], "verify: C2 = 1") == pytest.approx(abs(base.h[k3]), rel=1e-5)
    assert "predicted: C2 = 1" not in r["readoutValues"]


def test_demo_sized_report_opens_fast(browser, tmp_path_factory, tmp_path):
    """The issue's open-time target, on the demo-sized report (8 s periods, 157 lines,
    4 measured periods, a minute of random force): measured and printed."""
    _, html = demo_sized_report(tmp_path_factory)
    got = browser(html, tmp_path / "demo.png")
    size = html.stat().st_size
    print(f"\ndemo-sized report: {size / 1e6:.2f} MB, open time {got['openMs']} ms"
          f" (charts drawn at {got['timing']['readyMs']:.0f} ms after navigation)")  # fmt: skip
    assert got["console"] == [] and got["requests"] == [got["url"]]
    assert all(f["live"] for s in got["layout"]["sections"] for f in s["figures"])
    # The target is 2 s on an idle machine; a loaded CI machine gets twice that before the
    # test calls it slow.
    assert got["timing"]["readyMs"] < 4000


@pytest.fixture(scope="module")
def position_report(chromium, chain, tmp_path_factory):
    """``report`` of the position log alone, through the command line with ``--pdf``: the
    HTML the browser opens and the PDF Chromium printed (one report for both tests)."""
    from forcetune.cli import main

    out = tmp_path_factory.mktemp("position") / "r.html"
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf), contextlib.suppress(SystemExit):
        main(["report", str(chain.position), "--out", str(out), "--pdf", "--json"])
    return out, json.loads(buf.getvalue())


def test_position_log_alone(browser, position_report, tmp_path):
    """A position-mode log alone: model identified by the report, no force sections."""
    out, s = position_report
    assert s["model_origin"] == "logs"
    got = browser(out, tmp_path / "pos.png")
    assert got["requests"] == [got["url"]] and got["console"] == []
    ids = [s["id"] for s in got["layout"]["sections"]]
    assert ids == [
        "summary", "frf", "distortion", "time-histories", "excitation", "events", "provenance",
    ]  # fmt: skip
    assert got["layout"]["headline"] == []  # no force control, no headline
    assert _pixels(tmp_path / "pos.png").std() > 0.08


def test_pdf_through_chromium(position_report, chain, cli):
    out, s = position_report
    pdf = Path(s["pdf"])
    assert pdf == out.with_suffix(".pdf")
    data = pdf.read_bytes()
    assert data.startswith(b"%PDF")
    # One page per section at least (print CSS breaks before each).
    pages = data.count(b"/Type /Page") - data.count(b"/Type /Pages")
    assert pages >= len(s["sections"])
    # Both outputs exist now: a second run without --force refuses and keeps them.
    again = cli("report", chain.position, "--out", out, "--pdf")
    assert again.code == 2 and "already exists" in again.err
    assert pdf.read_bytes() == data


CAMPAIGN_SECTIONS = ["summary", "flags", "trends", "tracking", "runs", "compensators"]


def test_campaign_report_in_the_browser(browser, small_campaign, tmp_path):
    """The campaign report: offline, every chart drawn live, the trends zoomable and read at
    a run against the table, the print view static."""
    import csv

    from forcetune.parallel import ExecutorOptions
    from forcetune.pipeline.campaign import campaign_report

    out = tmp_path / "campaign.html"
    r = campaign_report(
        small_campaign.directory, out=out, run_reports=False,
        executor=ExecutorOptions(backend="serial"),
    )  # fmt: skip
    assert r.sections == CAMPAIGN_SECTIONS and r.figures == 3
    rows = list(csv.DictReader(open(Path(small_campaign.directory) / "results.csv")))
    f_n_at_3 = float(next(x["f_n_hz"] for x in rows if x["number"] == "3"))
    plan = [
        {"do": "zoom", "key": "trend-structure", "panel": 0, "x0": 2.0, "x1": 6.0},
        {"do": "read", "key": "trend-structure", "panel": 0, "x": 3.0},
        {"do": "toggle", "key": "trend-structure", "label": "f_n reference"},
        {"do": "reset", "key": "trend-structure"},
        {"do": "read", "key": "tracking", "panel": 0, "x": 7.0},
    ]
    got = browser(out, tmp_path / "campaign.png", plan)
    assert got["requests"] == [got["url"]], got["requests"]
    assert got["failed"] == [] and got["console"] == [], got["console"]
    lay = got["layout"]
    assert lay["chartErrors"] == [] and lay["scripts"] == 2
    assert [s["id"] for s in lay["sections"]] == CAMPAIGN_SECTIONS
    assert lay["width"] <= 1100  # the wide runs table scrolls inside its box
    figures = [f for s in lay["sections"] for f in s["figures"]]
    assert len(figures) == 3
    for f in figures:
        assert f["live"] and not f["staticShown"] and f["zoomable"], f["key"]
        assert f["canvases"] == f["panels"] >= 2, f["key"]
    a = got["actions"]
    assert a[0]["x"][0] == pytest.approx(2.0, abs=0.1) and a[0]["x"][1] == pytest.approx(
        6.0, abs=0.1
    )
    # The cursor at run 3 reads the identified f_n of the table (in Hz) and says "run = 3".
    assert a[1]["readoutX"] == 3.0 and "run = 3" in a[1]["readout"]
    assert a[1]["readoutValues"]["f_n identified"] == pytest.approx(f_n_at_3, rel=1e-6)
    assert "f_n reference" not in a[2]["shown"]
    assert a[3]["x"] == pytest.approx([1.0, 10.0])
    # The tracking chart at the step: far out of the spec (the fraction used > 2).
    assert a[4]["readoutValues"]["predicted on the identified model"] > 2
    # Print: each section on its page, the static figures drawn.
    breaks = {p["id"]: p["breakBefore"] for p in got["print"]["sections"]}
    assert all(breaks[k] == "page" for k in CAMPAIGN_SECTIONS[1:])
    for f in got["print"]["figures"]:
        assert f["staticShown"] and not f["liveShown"] and f["paths"] > 10, f["key"]
    px = _pixels(tmp_path / "campaign.png")
    assert px.std() > 0.08 and np.mean(px < 0.9) > 0.02
