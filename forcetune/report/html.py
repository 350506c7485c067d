"""The report as one self-contained HTML file.

Everything is inline: the CSS, the figures, and the two scripts that make the figures
interactive (the vendored uPlot and forcetune's ``charts.js``, see
:mod:`forcetune.report.interactive`).  Every figure is in the file twice: as data the
script draws (zoom, pan, cursor readout, series toggles) and as a static SVG, which is
what prints and what a reader without script (a mail client, an archive viewer) sees.
The Content-Security-Policy allows exactly the page's own script and style blocks, by
their SHA-256 (:func:`csp`), and nothing else: no fetch, no connection, no other
script, so the file reads the same offline or in ten years.  Print CSS starts every
section on a new page and keeps figures and tables whole; a table wider than the page
scrolls inside it on screen and wraps its cells in print.

Sections (each only when its data is there, see :data:`SECTIONS`), results first: summary,
force tracking, J1-J3 scores, frequency responses and models, nonlinear distortion,
compensator, time histories, excitation, limit events and warnings, and last the
provenance (files, hashes, logs, channels, run metadata), collapsed on screen and open
in print.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from forcetune import __version__
from forcetune.report.gather import ReportData
from forcetune.report.interactive import asset, csp_hash
from forcetune.report.markup import Figures, esc
from forcetune.report.sections import SECTIONS, present_sections, section
from forcetune.report.units import report_units

__all__ = ["CSS", "SCRIPTS", "SECTIONS", "csp", "page", "render"]

#: The page's scripts, in order: the plotting library, then forcetune's charts.
SCRIPTS = ("uPlot.iife.min.js", "charts.js")

CSS = """
:root { --fg: #1d232a; --muted: #5b6570; --line: #d5dbe1; --bg2: #f4f6f8;
        --ok: #1b7f3b; --bad: #b3261e; --warn: #8a5a00; }
* { box-sizing: border-box; }
body { font-family: system-ui, -apple-system, "Segoe UI", "DejaVu Sans", sans-serif;
       color: var(--fg); margin: 0 auto; max-width: 1000px; padding: 1.5rem; line-height: 1.4;
       font-size: 15px; background: #fff; }
header h1 { margin: 0 0 .2rem 0; font-size: 1.6rem; }
header p { margin: 0; color: var(--muted); }
h2 { border-bottom: 2px solid var(--fg); padding-bottom: .2rem; margin-top: 2.2rem; font-size: 1.3rem; }
h3 { margin: 1.4rem 0 .4rem 0; font-size: 1.05rem; }
nav.toc { background: var(--bg2); padding: .6rem 1rem; margin: 1rem 0; border-radius: 4px; }
nav.toc ol { margin: 0; padding-left: 1.4rem; columns: 2; }
div.table-scroll { max-width: 100%; overflow-x: auto; margin: .5rem 0 1rem 0; }
table { border-collapse: collapse; margin: 0; font-size: .86rem; width: auto; }
details.provenance > summary { cursor: pointer; color: var(--muted); margin: .5rem 0; }
th, td { border: 1px solid var(--line); padding: .2rem .5rem; text-align: left; vertical-align: top; }
th { background: var(--bg2); font-weight: 600; }
td.num { text-align: right; font-variant-numeric: tabular-nums; white-space: nowrap; }
td.hash, span.hash { font-family: ui-monospace, "DejaVu Sans Mono", monospace; font-size: .78rem;
       word-break: break-all; }
figure { margin: .8rem 0 1.4rem 0; }
figure svg { width: 100%; height: auto; display: block; }
figcaption { color: var(--muted); font-size: .85rem; margin-top: .2rem; }
.pass { color: var(--ok); font-weight: 700; }
.fail { color: var(--bad); font-weight: 700; }
.verdict { border: 2px solid var(--line); border-radius: 6px; padding: .6rem 1rem; margin: .8rem 0; }
.verdict.ok { border-color: var(--ok); background: #f1f9f3; }
.verdict.bad { border-color: var(--bad); background: #fcf1f0; }
ul.warnings li { margin: .2rem 0; }
ul.warnings .src { color: var(--warn); font-weight: 600; }
p.note, span.note { color: var(--muted); font-size: .9rem; }
footer { margin-top: 3rem; color: var(--muted); font-size: .8rem; border-top: 1px solid var(--line);
         padding-top: .5rem; }
.headline { display: flex; flex-wrap: wrap; gap: .6rem; margin: .8rem 0; }
.hl { flex: 1 1 200px; border: 1px solid var(--line); border-radius: 6px; padding: .5rem .7rem;
      background: var(--bg2); }
.hl.ok { border: 2px solid var(--ok); background: #f1f9f3; }
.hl.bad { border: 2px solid var(--bad); background: #fcf1f0; }
.hl-k { color: var(--muted); font-size: .8rem; }
.hl-v { font-size: 1.15rem; font-weight: 600; font-variant-numeric: tabular-nums; }
.hl-b, .hl-n { font-size: .85rem; font-variant-numeric: tabular-nums; }
.hl-n { color: var(--muted); }
p.scores-note { background: var(--bg2); padding: .4rem .7rem; border-radius: 4px; }
figure.chart .live { display: none; }
html.js figure.chart .static { display: none; }
html.js figure.chart.live-failed .static { display: block; }
figure.chart.live-ready .live { display: block; }
.chart-bar { display: flex; flex-wrap: wrap; justify-content: space-between; gap: .3rem 1rem;
             font-size: .8rem; margin-bottom: .2rem; }
.chart-legend label { margin-right: .8rem; cursor: pointer; white-space: nowrap; }
.chart-legend input { vertical-align: middle; margin: 0 .25rem 0 0; }
.swatch { display: inline-block; width: 1.4em; height: 3px; margin-right: .3em;
          vertical-align: middle; }
.swatch.points { width: .55em; height: .55em; border-radius: 50%; }
.chart-tools button { font: inherit; font-size: .78rem; margin-left: .3rem; padding: .05rem .4rem;
                      border: 1px solid var(--line); border-radius: 3px; background: #fff;
                      cursor: pointer; }
.chart-hint { color: var(--muted); margin-left: .5rem; font-size: .75rem; }
.panel { margin-bottom: .15rem; }
.readout { font-family: ui-monospace, "DejaVu Sans Mono", monospace; font-size: .74rem;
           color: var(--muted); min-height: 1.2em; white-space: nowrap; overflow: hidden;
           text-overflow: ellipsis; }
@page { size: A4; margin: 14mm 12mm; }
@media print {
  body { max-width: none; padding: 0; font-size: 10pt; }
  section { break-before: page; }
  section#summary { break-before: auto; }
  figure, table, .verdict, .headline { break-inside: avoid; }
  h2, h3 { break-after: avoid; }
  a { color: inherit; text-decoration: none; }
  div.table-scroll { overflow: visible; }
  td, th { overflow-wrap: anywhere; }
  details.provenance::details-content { content-visibility: visible; display: block; }
  details.provenance > summary { display: none; }
  figure.chart .live, figure.chart.live-ready .live { display: none; }
  figure.chart .static, html.js figure.chart .static { display: block; }
}
"""


def csp(scripts: list[str], style: str) -> str:
    """The page's Content-Security-Policy: its own inline scripts and style, by hash.

    ``default-src 'none'`` forbids every fetch and connection; ``script-src`` and
    ``style-src`` name the SHA-256 of each inline block, so no other script or style
    (an injected one, a style attribute) runs; ``img-src data:`` is for nothing the
    report writes today but keeps an inline image possible; ``base-uri`` and
    ``form-action`` are closed too.
    """
    return (
        "default-src 'none'; "
        f"script-src {' '.join(csp_hash(s) for s in scripts)}; "
        f"style-src {csp_hash(style)}; "
        "img-src data:; base-uri 'none'; form-action 'none'"
    )


def page(
    title: str,
    heading: str,
    subtitle_html: str,
    sections: list[tuple[str, str, str]],
    footer_html: str,
    version: str = __version__,
) -> str:
    """A self-contained page: the scripts and stylesheet inline, the CSP, a table of contents.

    Parameters
    ----------
    title : str
        The document's title (text).
    heading : str
        The ``<h1>`` (text).
    subtitle_html : str
        The line under it (trusted HTML).
    sections : list of (id, heading, body HTML)
    footer_html : str
    version : str
        The toolkit version named in the page's ``generator``.
    """
    scripts = [asset(name) for name in SCRIPTS]
    style = CSS + asset("uPlot.min.css")
    toc = "".join(f'<li><a href="#{k}">{esc(h)}</a></li>' for k, h, _ in sections)
    body = "".join(
        f'<section id="{k}" data-section="{k}"><h2>{esc(h)}</h2>{html}</section>'
        for k, h, html in sections
    )
    return (
        "<!DOCTYPE html>\n"
        '<html lang="en"><head><meta charset="utf-8">'
        f'<meta http-equiv="Content-Security-Policy" content="{csp(scripts, style)}">'
        '<meta name="viewport" content="width=device-width, initial-scale=1">'
        f'<meta name="generator" content="forcetune {esc(version)}">'
        f"<title>{esc(title)}</title><style>{style}</style>"
        + "".join(f"<script>{s}</script>" for s in scripts)
        + "</head><body>"
        f"<header><h1>{esc(heading)}</h1><p>{subtitle_html}</p></header>"
        f'<nav class="toc"><ol>{toc}</ol></nav>'
        + body
        + f"<footer>{footer_html}</footer>"
        "</body></html>\n"
    )


def render(d: ReportData) -> tuple[str, dict[str, Any]]:
    """The report's HTML text, and facts about it.

    Returns
    -------
    html : str
    info : dict
        ``sections`` (ids, in order), ``figures`` (count), ``figure_bytes`` (SVG text),
        ``data_bytes`` (chart JSON), ``script_bytes``, ``charts`` (keys, in order),
        ``units`` (quantity -> unit symbol).
    """
    fig = Figures()
    units = report_units(d)
    sections = present_sections(d)
    body = [section(k, d, fig, units) for k in sections]
    names = ", ".join(e.name for e in d.logs) or (Path(d.verify.source).name if d.verify else "")
    text = page(
        f"forcetune report: {names}",
        "forcetune test report",
        f"{esc(names)} &middot; made {esc(d.created)} by forcetune {esc(d.toolkit_version)}",
        [(k, SECTIONS[k], body[i]) for i, k in enumerate(sections)],
        f"forcetune {esc(d.toolkit_version)} &middot; {esc(d.created)}",
        d.toolkit_version,
    )
    scripts = [asset(name) for name in SCRIPTS]
    info = {
        "sections": sections,
        "figures": fig.count,
        "figure_bytes": fig.bytes,
        "data_bytes": fig.data_bytes,
        "script_bytes": sum(len(s) for s in scripts),
        "charts": fig.keys,
        "units": {q: units.symbol(q) for q in units.units},
    }
    return text, info
