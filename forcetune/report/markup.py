"""HTML building blocks of the report: escaping, number formats, tables, inline SVG figures."""

from __future__ import annotations

import html
import io
import math
import re
from collections.abc import Callable, Sequence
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
    """``value +- std``."""
    if v is None:
        return "-"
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
    return f"<table><thead><tr>{head}</tr></thead><tbody>{''.join(body)}</tbody></table>"


def kv(rows: Sequence[tuple[str, Any]]) -> str:
    """A two-column key/value table (values trusted HTML)."""
    body = "".join(f"<tr><th>{esc(k)}</th><td>{v}</td></tr>" for k, v in rows)
    return f"<table><tbody>{body}</tbody></table>"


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


class Figures:
    """Renders matplotlib figures into inline SVG, each with unique element ids."""

    def __init__(self) -> None:
        self.count = 0
        self.bytes = 0

    def __call__(self, make: Callable[[], Any], caption: str, key: str) -> str:
        """``<figure>`` with the SVG of ``make()`` and a caption; ``key`` names it."""
        import matplotlib

        fig = make()
        self.count += 1
        buf = io.StringIO()
        with matplotlib.rc_context({"svg.fonttype": "none"}):
            fig.savefig(buf, format="svg", metadata={"Date": None})
        text = scope_ids(buf.getvalue(), f"f{self.count}-")
        self.bytes += len(text)
        return (
            f'<figure id="fig-{esc(key)}" data-figure="{esc(key)}">{text}'
            f"<figcaption>{caption}</figcaption></figure>"
        )


# -- sections ---------------------------------------------------------------------------
