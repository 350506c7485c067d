"""The report as one self-contained HTML file.

Everything is inline: the CSS, and the figures as SVG (text kept as text, so it stays
small and searchable).  There is no script at all, and a Content-Security-Policy of
``default-src 'none'`` tells the browser to fetch nothing, so the file reads the same
offline, in a mail client or from an archive in ten years.  Print CSS starts every
section on a new page and keeps figures and tables whole.

Sections (each only when its data is there, see :data:`SECTIONS`): summary, provenance,
excitation, frequency responses and models, nonlinear distortion, compensator, force
tracking, time histories, J1-J3 scores, limit events and warnings.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from forcetune.report.gather import ReportData
from forcetune.report.markup import Figures, esc
from forcetune.report.sections import SECTIONS, present_sections, section

__all__ = ["CSP", "CSS", "SECTIONS", "render"]

CSP = "default-src 'none'; style-src 'unsafe-inline'; img-src data:"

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
table { border-collapse: collapse; margin: .5rem 0 1rem 0; font-size: .86rem; width: auto; }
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
p.note { color: var(--muted); font-size: .9rem; }
footer { margin-top: 3rem; color: var(--muted); font-size: .8rem; border-top: 1px solid var(--line);
         padding-top: .5rem; }
@page { size: A4; margin: 14mm 12mm; }
@media print {
  body { max-width: none; padding: 0; font-size: 10pt; }
  section { break-before: page; }
  section#summary { break-before: auto; }
  figure, table, .verdict { break-inside: avoid; }
  h2, h3 { break-after: avoid; }
  a { color: inherit; text-decoration: none; }
}
"""


# -- formatting helpers ------------------------------------------------------------------


def render(d: ReportData) -> tuple[str, dict[str, Any]]:
    """The report's HTML text, and facts about it.

    Returns
    -------
    html : str
    info : dict
        ``sections`` (ids, in order), ``figures`` (count), ``figure_bytes`` (SVG text).
    """
    fig = Figures()
    sections = present_sections(d)
    body = [
        f'<section id="{k}" data-section="{k}"><h2>{esc(SECTIONS[k])}</h2>{section(k, d, fig)}</section>'
        for k in sections
    ]
    toc = "".join(f'<li><a href="#{k}">{esc(SECTIONS[k])}</a></li>' for k in sections)
    names = ", ".join(e.name for e in d.logs) or (Path(d.verify.source).name if d.verify else "")
    title = f"forcetune report: {names}"
    text = (
        "<!DOCTYPE html>\n"
        '<html lang="en"><head><meta charset="utf-8">'
        f'<meta http-equiv="Content-Security-Policy" content="{CSP}">'
        '<meta name="viewport" content="width=device-width, initial-scale=1">'
        f'<meta name="generator" content="forcetune {esc(d.toolkit_version)}">'
        f"<title>{esc(title)}</title><style>{CSS}</style></head><body>"
        f"<header><h1>forcetune test report</h1><p>{esc(names)} &middot; made {esc(d.created)}"
        f" by forcetune {esc(d.toolkit_version)}</p></header>"
        f'<nav class="toc"><ol>{toc}</ol></nav>'
        + "".join(body)
        + f"<footer>forcetune {esc(d.toolkit_version)} &middot; {esc(d.created)}</footer>"
        "</body></html>\n"
    )
    return text, {"sections": sections, "figures": fig.count, "figure_bytes": fig.bytes}
