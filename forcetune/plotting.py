"""Figure plumbing shared by every plot: matplotlib's object API and lean time series.

Figures are made with :class:`matplotlib.figure.Figure` and an Agg canvas, never with
pyplot, so no global figure state is created (plots can be made from threads and in
servers).  :func:`envelope` thins a long time history for plotting without losing its
peaks, so that a 10-minute log makes a small vector figure that still shows every
excursion.
"""

from __future__ import annotations

import math

import numpy as np

#: Bins of :func:`envelope` for time histories: two points per bin, about two per pixel
#: column of a 9-inch figure at 110 dpi.
TIME_HISTORY_BINS = 1000


def new_figure(
    figsize: tuple[float, float] = (9.0, 6.5),
    nrows: int = 1,
    ncols: int = 1,
    *,
    sharex: bool = False,
    height_ratios: list[float] | None = None,
):
    """A figure with constrained layout and its axes (an Agg canvas, no pyplot).

    Returns
    -------
    fig : matplotlib.figure.Figure
    axes : Axes or ndarray of Axes
        As :meth:`matplotlib.figure.Figure.subplots` returns them.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize, layout="constrained")
    FigureCanvasAgg(fig)
    kw = {} if height_ratios is None else {"height_ratios": height_ratios}
    return fig, fig.subplots(nrows, ncols, sharex=sharex, gridspec_kw=kw or None)


def envelope(t: np.ndarray, x: np.ndarray, bins: int = TIME_HISTORY_BINS):
    """Min/max decimation of a time series for plotting.

    The samples are cut into ``bins`` consecutive chunks; each chunk contributes its
    smallest and its largest sample, in time order.  Drawn as a line, the result covers
    exactly the band the full series covers at the figure's resolution, peaks included
    (plain decimation would drop them).  NaN samples (gaps) stay NaN where a whole chunk
    is NaN, so a line still breaks at a gap.

    Parameters
    ----------
    t, x : ndarray, shape (n,)
        Times and values.
    bins : int
        Chunks; series of at most ``2 bins`` samples are returned unchanged.

    Returns
    -------
    t_out, x_out : ndarray, shape (m,)
        ``m <= 2 bins``.
    """
    t = np.asarray(t, dtype=float)
    x = np.asarray(x, dtype=float)
    n = x.size
    if n <= 2 * bins:
        return t, x
    size = math.ceil(n / bins)
    chunks = math.ceil(n / size)
    pad = chunks * size - n
    xp = np.concatenate([x, np.full(pad, np.nan)]).reshape(chunks, size)
    empty = np.all(np.isnan(xp), axis=1)
    filled = np.where(np.isnan(xp), 0.0, xp)
    lo = np.where(np.isnan(xp), np.inf, filled).argmin(axis=1)
    hi = np.where(np.isnan(xp), -np.inf, filled).argmax(axis=1)
    first = np.minimum(lo, hi)
    second = np.maximum(lo, hi)
    base = np.arange(chunks) * size
    idx = np.stack([base + first, base + second], axis=1).ravel()
    xo = x[idx]
    xo[np.repeat(empty, 2)] = np.nan
    return t[idx], xo
