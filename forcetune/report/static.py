"""The static drawing of a :class:`~forcetune.report.charts.Chart`: a matplotlib figure.

This is what prints (and what a reader without script sees): the chart's panels stacked
on one x axis, magnitudes in dB, log-frequency axes, 2-sigma bands, spec regions,
measured periods shaded grey and limit events as red lines.  Long time histories are
drawn through their min/max envelope (:func:`forcetune.plotting.envelope`), so every
peak is kept and the vector figure stays small.
"""

from __future__ import annotations

import numpy as np

from forcetune.plotting import envelope
from forcetune.report.charts import EVENT, Chart, Line, Panel


def db(x: np.ndarray) -> np.ndarray:
    """``20 log10 |x|`` (NaN where ``x`` is not positive)."""
    x = np.asarray(x, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(x > 0, 20 * np.log10(np.where(x > 0, x, 1.0)), np.nan)


def panel_values(panel: Panel, a: np.ndarray | None) -> np.ndarray | None:
    """Values as drawn: dB for a magnitude panel."""
    if a is None:
        return None
    return db(a) if panel.magnitude else np.asarray(a, dtype=float)


def _style(line: Line) -> dict:
    kw: dict = {"color": line.colour, "lw": 0.6 * line.width, "label": line.label}
    if line.style == "dashed":
        kw["ls"] = "--"
    elif line.style == "points":
        kw.update(ls="none", marker=".", ms=3)
    elif line.style == "linepoints":
        kw.update(marker=".", ms=3)
    return kw


def _draw_line(ax, chart: Chart, panel: Panel, line: Line, x: np.ndarray) -> None:
    y = panel_values(panel, line.y)
    lo, hi = panel_values(panel, line.lower), panel_values(panel, line.upper)
    if chart.is_time:  # time histories carry no bands
        ax.plot(*envelope(x, y), **_style(line))
        return
    ok = np.isfinite(y)
    if lo is not None and hi is not None:
        band = ok & np.isfinite(lo) & np.isfinite(hi)
        ax.fill_between(x[band], lo[band], hi[band], color=line.colour, alpha=0.2, lw=0)
    ax.plot(x[ok], y[ok], **_style(line))


def _regions(ax, panel: Panel, x_lo: float, x_hi: float) -> None:
    seen = set()
    for r in panel.regions:
        y0 = -np.inf if r.y0 is None else r.y0
        y1 = np.inf if r.y1 is None else r.y1
        if panel.magnitude:
            y0, y1 = (float(db(np.array([v]))[0]) if np.isfinite(v) else v for v in (y0, y1))
        a = x_lo if r.x0 is None else r.x0
        b = x_hi if r.x1 is None else r.x1
        label = r.label if r.label and r.label not in seen else None
        seen.add(r.label)
        if np.isfinite(y0) and np.isfinite(y1):
            ax.fill_between([a, b], y0, y1, color=r.colour, alpha=0.15, lw=0, label=label)
        else:
            ax.axvspan(a, b, color=r.colour, alpha=0.15, lw=0, label=label)


#: Margins of a static figure, in: fixed, so no layout engine has to measure every label
#: (constrained layout was three quarters of the report's run time).
MARGINS_IN = {"left": 0.95, "right": 0.15, "top": 0.35, "bottom": 0.55, "gap": 0.22}


def _figure(chart: Chart):
    """An Agg-backed figure (no pyplot) with one axes per panel, stacked on a shared x."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    w, h = chart.size_in
    fig = Figure(figsize=(w, h))
    FigureCanvasAgg(fig)
    m = MARGINS_IN
    n = len(chart.panels)
    heights = [p.height for p in chart.panels]
    plot_h = h - m["top"] - m["bottom"] - m["gap"] * (n - 1)
    gs = fig.add_gridspec(
        n,
        1,
        height_ratios=heights,
        left=m["left"] / w,
        right=1 - m["right"] / w,
        top=1 - m["top"] / h,
        bottom=m["bottom"] / h,
        hspace=m["gap"] * n / max(plot_h, 0.1),
    )
    axes = gs.subplots(sharex=True, squeeze=False)[:, 0]
    return fig, axes


def figure(chart: Chart):
    """The static figure of ``chart``.

    Returns
    -------
    matplotlib.figure.Figure
    """
    fig, axes = _figure(chart)
    x = chart.axis.times() if chart.is_time else chart.axis.f_hz
    x_lo, x_hi = (float(x[0]), float(x[-1])) if x.size else (0.0, 1.0)
    labelled: set[str] = set()
    for ax, panel in zip(axes, chart.panels, strict=True):
        for a, b in chart.spans:
            ax.axvspan(a, b, color="0.92", lw=0, zorder=0)
        for t in chart.marks:
            ax.axvline(t, color=EVENT, lw=0.7, alpha=0.7)
        _regions(ax, panel, x_lo, x_hi)
        for line in panel.lines:
            _draw_line(ax, chart, panel, line, x)
            if line.label in labelled:
                ax.lines[-1].set_label("_" + line.label)
            labelled.add(line.label)
        if panel.log_y and not panel.magnitude:
            ax.set_yscale("log")
        else:  # tick labels that show the value: no offset (+9.999e-1) or x1e-5 notation
            ax.ticklabel_format(axis="y", style="plain", useOffset=False)
        ax.set_ylabel(panel.axis_label(db=True), fontsize=8)
        handles, _ = ax.get_legend_handles_labels()
        if handles:
            ax.legend(loc="best", fontsize=7)
    if not chart.is_time and chart.axis.log:
        from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

        axes[0].set_xscale("log")
        # Plain numbers at 1, 2 and 5 per decade (not powers of ten), as the live chart.
        axes[0].xaxis.set_major_locator(LogLocator(subs=(1.0, 2.0, 5.0)))
        axes[0].xaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
        axes[0].xaxis.set_minor_formatter(NullFormatter())
    if chart.is_time or not chart.axis.log:
        axes[0].ticklabel_format(axis="x", style="plain", useOffset=False)
    axes[-1].set_xlabel("time (s)" if chart.is_time else chart.axis.label)
    axes[0].set_xlim(x_lo, x_hi)
    axes[0].set_title(chart.title, fontsize=10)
    return fig
