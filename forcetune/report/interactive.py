"""The interactive drawing of a chart: its JSON for the page's script, and the script.

The page carries `uPlot <https://github.com/leeoniya/uPlot>`_ (vendored in
``assets/``, MIT licence; see the README's Report section) and forcetune's own
``assets/charts.js``, which reads each figure's JSON (a ``<script
type="application/json">`` block: data, never run) and draws it: zoom (drag a box, or
Ctrl + wheel), pan (Shift + drag), reset (double-click or the button), a cursor readout
(x, each line's value and unit), series toggles and a dB/linear switch on magnitude
panels.  Time histories travel at full resolution (:mod:`forcetune.report.encode`) and
are drawn through a min/max envelope of the visible window, one bin per pixel column,
re-cut on every zoom, so the samples themselves appear once a window is narrow enough.

JSON layout of one chart (what ``charts.js`` reads)::

    {"key": str, "title": str,
     "x": {"kind": "time", "t0": s, "fs": Hz, "n": int, "label": "time", "unit": "s",
           "per_point": 1 | k (k > 1: min/max of every k samples, a record too long)}
        | {"kind": "frequency", "values": [...], "log": bool, "label": str, "unit": str},
     "panels": [{"label": str, "unit": str, "axis": str, "axis_db": str,
                 "magnitude": bool, "log": bool, "height": float,
                 "lines": [{"label", "colour", "style", "width",
                            "y": [...] | packed, "lower": ..., "upper": ...}],
                 "regions": [{"x0", "x1", "y0", "y1", "label", "colour"}]}],
     "spans": [[x0, x1], ...], "marks": [x, ...]}

``packed`` is :meth:`forcetune.report.encode.Packed.to_json` (time charts), or
``{"difference": [label_a, label_b]}`` for a line that is the difference of two lines of
the same chart (the tracking error ``f - f_des``, computed by the page from the samples
of both); frequency charts carry plain numbers (``null`` where a line has no value).
"""

from __future__ import annotations

import hashlib
import json
import math
from functools import cache
from importlib import resources
from typing import Any

import numpy as np

from forcetune.report.charts import Chart, Line, Panel, TimeAxis
from forcetune.report.encode import pack

#: Significant digits of the numbers of frequency charts.
DIGITS = 7

#: The vendored plotting library (name, version, licence), as the README records it.
UPLOT = {"name": "uPlot", "version": "1.6.32", "licence": "MIT"}


def _numbers(a: np.ndarray | None) -> list | None:
    if a is None:
        return None
    return [float(f"{v:.{DIGITS}g}") if math.isfinite(v) else None for v in np.asarray(a, float)]


def _line(line: Line, time: bool) -> dict[str, Any]:
    enc = (lambda a: None if a is None else pack(a).to_json()) if time else _numbers
    if line.difference_of is not None:
        return {
            "label": line.label,
            "colour": line.colour,
            "style": line.style,
            "width": line.width,
            "y": {"difference": list(line.difference_of)},
            "lower": None,
            "upper": None,
        }
    return {
        "label": line.label,
        "colour": line.colour,
        "style": line.style,
        "width": line.width,
        "y": enc(line.y),
        "lower": enc(line.lower),
        "upper": enc(line.upper),
    }


def _panel(p: Panel, time: bool) -> dict[str, Any]:
    return {
        "label": p.label,
        "unit": p.unit,
        "axis": p.axis_label(db=False),
        "axis_db": p.axis_label(db=True),
        "magnitude": p.magnitude,
        "log": p.log_y,
        "height": p.height,
        "lines": [_line(line, time) for line in p.lines],
        "regions": [
            {"x0": r.x0, "x1": r.x1, "y0": r.y0, "y1": r.y1, "label": r.label, "colour": r.colour}
            for r in p.regions
        ],
    }


def chart_json(chart: Chart) -> dict[str, Any]:
    """The JSON-ready description of ``chart`` (see the module docstring)."""
    ax = chart.axis
    if isinstance(ax, TimeAxis):
        x = {
            "kind": "time",
            "t0": ax.t0_s,
            "fs": ax.sample_rate_hz,
            "n": ax.n,
            "label": "time",
            "unit": "s",
            "per_point": ax.samples_per_point,
        }
    else:
        label, _, unit = ax.label.rpartition(" (")
        x = {
            "kind": "frequency",
            "values": _numbers(ax.f_hz),
            "log": ax.log,
            "label": label or ax.label,
            "unit": unit.rstrip(")") if label else "",
        }
    return {
        "key": chart.key,
        "title": chart.title,
        "x": x,
        "panels": [_panel(p, chart.is_time) for p in chart.panels],
        "spans": [[float(a), float(b)] for a, b in chart.spans],
        "marks": [float(t) for t in chart.marks],
    }


def json_block(chart: Chart) -> str:
    """The chart's JSON as the text of a ``<script type="application/json">`` block.

    ``<`` is written as ``\\u003c`` so no ``</script>`` can end the block early.
    """
    text = json.dumps(chart_json(chart), separators=(",", ":"), allow_nan=False)
    return text.replace("<", "\\u003c")


@cache
def asset(name: str) -> str:
    """Text of a file of ``forcetune/report/assets``."""
    return resources.files("forcetune.report").joinpath("assets", name).read_text("utf-8")


def csp_hash(text: str) -> str:
    """The Content-Security-Policy source of an inline script or style: ``'sha256-...'``."""
    import base64

    digest = hashlib.sha256(text.encode("utf-8")).digest()
    return f"'sha256-{base64.b64encode(digest).decode('ascii')}'"
