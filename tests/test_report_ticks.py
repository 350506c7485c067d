"""Report axes whose tick labels show the value (issue 23 item 7, outside pass): a
coherence axis over 0.9995-1 read "+9.998e-1" offsets in the static figure and "1" for
every tick in the page's chart (uPlot's number format keeps three decimals)."""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from forcetune.report.charts import Chart, FrequencyAxis, Line, Panel, TimeAxis
from forcetune.report.static import figure

CHARTS_JS = Path(__file__).parents[1] / "forcetune" / "report" / "assets" / "charts.js"


def _narrow_chart(time: bool) -> Chart:
    n = 50
    coh = 0.9995 + 0.0005 * np.linspace(0, 1, n) ** 2
    axis = TimeAxis(1000.0, 1024.0, n) if time else FrequencyAxis(np.linspace(1, 20, n))
    return Chart("c", "narrow", axis, (Panel("coherence", "", (Line("coh", coh),)),))


@pytest.mark.parametrize("time", [False, True])
def test_static_linear_ticks_show_their_value(time):
    fig = figure(_narrow_chart(time))
    fig.canvas.draw()
    for axis in fig.axes[0].yaxis, fig.axes[0].xaxis:
        assert axis.get_offset_text().get_text() == ""
        ticks = [(t.get_loc(), t.label1.get_text()) for t in axis.get_major_ticks()]
        shown = [(v, s) for v, s in ticks if s]
        assert len(shown) >= 3
        for v, s in shown:
            assert float(s.replace("\u2212", "-")) == pytest.approx(v, abs=1e-9), (v, s)
    labels = [s for _, s in ticks]
    assert len(set(labels)) == len(labels)  # no two ticks read the same


def _node(script: str):
    node = shutil.which("node")
    if node is None:
        pytest.skip("node is not installed")
    stub = (
        "globalThis.window = {}; globalThis.document = {documentElement: {classList: {add() {}}},"
        " readyState: 'loading', addEventListener() {}};"
        f" require({json.dumps(str(CHARTS_JS))}); const t = window.forcetune.ticks;"
    )
    out = subprocess.run([node, "-e", stub + script], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout)


def test_live_linear_ticks_show_their_value():
    got = _node(
        "console.log(JSON.stringify(["
        " t.linear(null, [0.9996, 0.9997, 0.9998, 0.9999, 1], 1, 30, 0.0001),"
        " t.linear(null, [1000.0005, 1000.001, 1000.0015], 0, 50, 0.0005),"
        " t.linear(null, [-5000, 0, 5000, 10000], 1, 30, 5000),"
        " t.linear(null, [-0.5, -5.551115123125783e-17, 0.5], 1, 30, 0.5),"
        " t.linear(null, [2.5e-5, 5e-5, 7.5e-5], 1, 30, 2.5e-5),"
        "]))"
    )
    assert got == [
        ["0.9996", "0.9997", "0.9998", "0.9999", "1.0000"],
        ["1000.0005", "1000.0010", "1000.0015"],
        ["-5000", "0", "5000", "10000"],
        ["-0.5", "0.0", "0.5"],
        ["0.000025", "0.000050", "0.000075"],
    ]
