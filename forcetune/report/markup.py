"""HTML building blocks of the report: escaping, number formats, tables, inline SVG figures."""

from __future__ import annotations

import html
import io
import math
import re
from collections.abc import Sequence
from typing import Any


def esc(v: Any) -> str:
    """HTML-escaped text."""
    return html.escape("" if v is None else str(v))


def num(v: Any, digits: int = 4, scale: float = 1.0) -> str:
    """A number with ``digits`` significant digits, or a dash when missing or not finite."""
    if v is None or isinstance(v, bool):
        return "-" if v is None else str(v)
    try:
        x = float(v) * scale
    except (TypeError, ValueError):
        return esc(v)
    return f"{x:.{digits}g}" if math.isfinite(x) else "-"


def pm(v: float | None, s: float | None, digits: int = 5, scale: float = 1.0) -> str:
    """``value +- std``; the value alone where no standard deviation was estimated (the
    low-frequency delay, read off a model, has none)."""
    if v is None:
        return "-"
    if s is None or isinstance(s, bool) or not math.isfinite(float(s)):
        return num(v, digits, scale)
    return f"{num(v, digits, scale)} ± {num(s, 2, scale)}"


def verdict(ok: bool | None) -> str:
    """``PASS``/``FAIL`` span (or a dash)."""
    if ok is None:
        return "-"
    return '<span class="pass">PASS</span>' if ok else '<span class="fail">FAIL</span>'


def table(header: Sequence[str], rows: Sequence[Sequence[Any]], numeric: Sequence[int] = ()) -> str:
    """A table; cells are trusted HTML (escape text with :func:`esc` first)."""
    head = "".join(f"<th>{esc(h)}</th>" for h in header)
    body = []
    for r in rows:
        cells = "".join(
            f'<td class="num">{c}</td>' if i in numeric else f"<td>{c}</td>"
            for i, c in enumerate(r)
        )
        body.append(f"<tr>{cells}</tr>")
    return _scroll(f"<table><thead><tr>{head}</tr></thead><tbody>{''.join(body)}</tbody></table>")


def kv(rows: Sequence[tuple[str, Any]]) -> str:
    """A two-column key/value table (values trusted HTML)."""
    body = "".join(f"<tr><th>{esc(k)}</th><td>{v}</td></tr>" for k, v in rows)
    return _scroll(f"<table><tbody>{body}</tbody></table>")


def _scroll(table_html: str) -> str:
    """A table in a box that scrolls sideways when the table is wider than the page (on
    screen; printed, its cells wrap instead)."""
    return f'<div class="table-scroll">{table_html}</div>'



def scope_ids(svg: str, prefix: str) -> str:
    """An SVG document as an inline ``<svg>`` element whose ids all start with ``prefix``.

    Several figures share one HTML document and matplotlib numbers its element ids
    (``figure_1``, ``patch_1``, ...) per figure, so without a prefix they would repeat;
    references (``href="#id"``, ``url(#id)``) are rewritten with them.
    """
    svg = svg[svg.index("<svg") :]
    svg = re.sub(r'\bid="', f'id="{prefix}', svg)
    svg = re.sub(r'(href)="#', rf'\1="#{prefix}', svg)
    return svg.replace("url(#", f"url(#{prefix}")


_STYLE_ATTR = re.compile(r'\sstyle="([^"]*)"')
_STYLE_ELEMENT = re.compile(r"<style[^>]*>(.*?)</style>", re.S)


def _attributes(css: str) -> str:
    out = []
    for decl in css.split(";"):
        name, sep, value = decl.partition(":")
        if sep and name.strip():
            out.append(f' {name.strip()}="{html.escape(value.strip(), quote=True)}"')
    return "".join(out)


def presentation_attributes(svg: str) -> str:
    """The SVG with every ``style="..."`` attribute and ``<style>`` element turned into
    SVG presentation attributes (``fill="#fff"``).

    matplotlib styles its SVG elements with ``style`` attributes (fill, stroke, font
    size, ...), every one of them also an SVG presentation attribute.  The report's
    Content-Security-Policy allows its own stylesheet only (by hash), which blocks style
    attributes; presentation attributes are not CSS and draw the same.  The rules of the
    ``<style>`` element (matplotlib's ``*{stroke-linejoin: round; stroke-linecap: butt}``)
    become attributes of the root ``<svg>``, inherited by every element that does not
    set its own, as the rule's lower precedence had it.
    """
    rules = ""
    for body in _STYLE_ELEMENT.findall(svg):
        rules += ";".join(re.findall(r"\{([^}]*)\}", body)) + ";"
    svg = _STYLE_ELEMENT.sub("", svg)
    svg = _STYLE_ATTR.sub(lambda m: _attributes(m.group(1)), svg)
    if rules:
        svg = svg.replace("<svg", "<svg" + _attributes(rules), 1)
    return svg


_COORDINATE_ATTR = re.compile(r'(\s(?:d|x|y|transform)=")([^"]*)"')
_LONG_DECIMAL = re.compile(r"(-?\d+\.\d{2})\d+")


def round_coordinates(svg: str) -> str:
    """The SVG with the coordinates of paths, marks and transforms cut to two decimals.

    matplotlib writes six decimals of a point (1/72 in); two are 3.5 um on paper and a
    hundredth of a pixel on screen, and cut a figure's text by about a third.  (Cut, not
    rounded: each value moves by less than 0.01 pt.)
    """

    def cut(m: re.Match) -> str:
        return m.group(1) + _LONG_DECIMAL.sub(r"\1", m.group(2)) + '"'

    return _COORDINATE_ATTR.sub(cut, svg)


class Figures:
    """Renders the report's charts: a live (scripted) drawing and a static SVG of each.

    Each :class:`~forcetune.report.charts.Chart` becomes a ``<figure>`` holding its
    static SVG (:mod:`forcetune.report.static`: shown in print and where script does not
    run) and its JSON (:mod:`forcetune.report.interactive`), from which the page's script
    draws the interactive version.

    Attributes
    ----------
    count : int
        Figures rendered.
    bytes : int
        Characters of SVG text.
    data_bytes : int
        Characters of chart JSON.
    keys : list of str
        Chart keys, in order.
    """

    def __init__(self) -> None:
        self.count = 0
        self.bytes = 0
        self.data_bytes = 0
        self.keys: list[str] = []

    def __call__(self, chart, caption: str) -> str:
        """``<figure>`` of ``chart`` with a caption (trusted HTML)."""
        import matplotlib

        from forcetune.report.interactive import json_block
        from forcetune.report.static import figure

        fig = figure(chart)
        self.count += 1
        self.keys.append(chart.key)
        buf = io.StringIO()
        with matplotlib.rc_context({"svg.fonttype": "none"}):
            fig.savefig(buf, format="svg", metadata={"Date": None})
        text = presentation_attributes(scope_ids(buf.getvalue(), f"f{self.count}-"))
        text = round_coordinates(text)
        data = json_block(chart)
        self.bytes += len(text)
        self.data_bytes += len(data)
        key = esc(chart.key)
        return (
            f'<figure id="fig-{key}" class="chart" data-figure="{key}">'
            f'<div class="static">{text}</div><div class="live"></div>'
            f'<script type="application/json" data-chart="{key}">{data}</script>'
            f"<figcaption>{caption}</figcaption></figure>"
        )
