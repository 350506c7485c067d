"""The report in a real browser: headless Chromium (Debian's ``chromium``) driven by
``playwright-core`` (npm) opens the HTML file, renders every section and figure, makes no
network request, prints one section per page, and its screenshot is not blank.

Set-up done by the test itself, so CI on a fresh machine runs it: ``apt-get install
chromium`` when ``/usr/bin/chromium`` is missing (as root, with apt), and
``playwright-core`` pinned into ``tests/.node/report-browser`` (git-ignored; playwright-core
downloads no browser of its own).  Skipped, with the reason, only where one of them cannot
be had.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from nodepkgs import ensure_packages, run_json
from reportchain import build_chain

from forcetune.pipeline.report import report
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

    def run(html: Path, shot: Path) -> dict:
        return run_json(node, SCRIPT, NODE_DIR, chromium, html, shot, flags, timeout=180)

    return run


@pytest.fixture(scope="module")
def chain(tmp_path_factory):
    return build_chain(tmp_path_factory.mktemp("browser"), grid="random-odd")


def _pixels(png: Path) -> np.ndarray:
    from matplotlib.image import imread

    img = imread(png)  # floats 0..1, shape (h, w, channels)
    return img[..., :3].mean(axis=2)


def test_every_section_renders_offline(browser, chain, tmp_path):
    r = report(
        [chain.position],
        out=tmp_path / "report.html",
        model=chain.model,
        coefficients=chain.coeffs,
        verify=chain.verify,
    )
    expected = [
        "summary", "provenance", "excitation", "frf", "distortion", "compensator",
        "force-tracking", "time-histories", "scores", "events",
    ]  # fmt: skip
    assert r.sections == expected
    got = browser(r.path, tmp_path / "shot.png")

    # No request but the report itself: nothing fetched from anywhere.
    assert got["requests"] == [got["url"]], got["requests"]
    assert got["failed"] == [] and got["console"] == []
    lay = got["layout"]
    assert lay["scripts"] == 0
    assert [s["id"] for s in lay["sections"]] == expected
    assert lay["toc"] == [f"#{k}" for k in expected]
    # Laid out within the page width (no horizontal overflow at 1100 px).
    assert lay["width"] <= 1100
    figures = 0
    for s in lay["sections"]:
        assert s["heading"] and s["width"] > 500 and s["height"] > 60, s["id"]
        for f in s["figures"]:
            figures += 1
            # Each figure is an SVG drawn at the column width with real content in it.
            assert f["svg"]["width"] > 500 and f["svg"]["height"] > 150, (s["id"], f["key"])
            # Drawn extent in the SVG's own units (pt of a 9 in wide figure: 648).
            g = f["graphics"]
            assert g["width"] > 300 and g["height"] > 100, (s["id"], f["key"])
            assert f["paths"] > 10 and f["texts"] > 5, (s["id"], f["key"])
    assert figures == r.figures
    for key in ("excitation", "frf", "force-tracking", "time-histories", "distortion"):
        assert next(s for s in lay["sections"] if s["id"] == key)["figures"], key
    # Printing: every section after the summary starts a page.
    breaks = {p["id"]: p["breakBefore"] for p in got["print"]}
    assert breaks["summary"] != "page"
    assert all(breaks[k] == "page" for k in expected[1:])
    assert got["pdf_pages"] >= len(expected)

    # The screenshot is a page with content, not a blank one.
    px = _pixels(tmp_path / "shot.png")
    assert px.shape[0] > 3000  # a long page: all sections laid out
    assert px.std() > 0.08
    assert np.mean(px < 0.9) > 0.02


def test_position_log_alone(browser, chain, tmp_path):
    """A position-mode log alone: model identified by the report, no force sections."""
    r = report([chain.position], out=tmp_path / "pos.html")
    assert r.data.model_origin == "logs"
    got = browser(r.path, tmp_path / "pos.png")
    assert got["requests"] == [got["url"]]
    ids = [s["id"] for s in got["layout"]["sections"]]
    assert ids == [
        "summary", "provenance", "excitation", "frf", "distortion", "time-histories", "events",
    ]  # fmt: skip
    assert _pixels(tmp_path / "pos.png").std() > 0.08


def test_pdf_through_chromium(chromium, chain, tmp_path, cli):
    out = tmp_path / "r.html"
    res = cli("report", chain.position, "--out", out, "--pdf", "--json")
    assert res.code == 0, res.err
    s = res.json()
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
