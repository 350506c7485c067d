"""What a report figure shows, independent of how it is drawn.

A :class:`Chart` is a stack of :class:`Panel` s over one x axis: a uniformly sampled
time base (:class:`TimeAxis`) or a list of frequencies (:class:`FrequencyAxis`, drawn on
a log axis).  Each panel holds :class:`Line` s in display units (see
:mod:`forcetune.report.units`), with optional 2-sigma bands, and shaded
:class:`Region` s (spec bands).  The same chart is drawn twice:

- in the browser, interactively (:mod:`forcetune.report.interactive` writes it as JSON
  for the page's script: zoom, pan, cursor readout, series toggles, dB/linear);
- as a static SVG for print and for readers without script
  (:mod:`forcetune.report.static`).

A magnitude panel (``magnitude=True``) holds linear magnitudes; both drawings can show
it in dB (``20 log10``), the static one always does.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: Matplotlib's default colour cycle (so the static and live drawings agree).
COLOURS = (
    "#1f77b4",
    "#ff7f0e",
    "#2ca02c",
    "#d62728",
    "#9467bd",
    "#8c564b",
    "#e377c2",
    "#7f7f7f",
    "#bcbd22",
    "#17becf",
)
GREY = "#4d4d4d"
SPEC = "#2ca02c"
EVENT = "#d62728"

#: Line styles.
STYLES = ("line", "dashed", "points", "linepoints")


@dataclass(frozen=True)
class TimeAxis:
    """A uniform time base.

    Attributes
    ----------
    t0_s : float
        Time of the first sample, s (from the log's start).
    sample_rate_hz : float
        Points per second (``2 fs / samples_per_point`` for a carried envelope).
    n : int
        Points.
    samples_per_point : int
        1: the points are the samples.  ``k > 1``: a record too long for the page at
        full resolution, carried as the smallest and largest of every ``k`` samples, in
        time order (:func:`min_max_pairs`); each point is within ``k`` samples of its time.
    """

    t0_s: float
    sample_rate_hz: float
    n: int
    samples_per_point: int = 1

    def times(self) -> np.ndarray:
        """Every sample's time, s, shape (n,)."""
        return self.t0_s + np.arange(self.n) / self.sample_rate_hz

    @property
    def t1_s(self) -> float:
        """Time of the last sample, s."""
        return self.t0_s + (self.n - 1) / self.sample_rate_hz


@dataclass(frozen=True)
class FrequencyAxis:
    """Frequencies of a frequency-domain chart, Hz, increasing (drawn on a log axis).

    Attributes
    ----------
    f_hz : ndarray, shape (n,)
    log : bool
        Log-frequency axis (the field's convention); linear for a histogram-like x.
    label : str
        Axis label with its unit.
    """

    f_hz: np.ndarray
    log: bool = True
    label: str = "frequency (Hz)"

    def __post_init__(self) -> None:
        f = np.asarray(self.f_hz, dtype=float)
        object.__setattr__(self, "f_hz", f)
        if f.ndim != 1 or (f.size > 1 and np.any(np.diff(f) <= 0)):
            raise ValueError("a chart's x values must increase")
        if self.log and f.size and f[0] <= 0:
            raise ValueError(f"a log-frequency axis needs positive frequencies, got {f[0]:g} Hz")


@dataclass(frozen=True)
class Line:
    """A curve of a panel.

    Attributes
    ----------
    label : str
        Legend text; lines of one label in several panels toggle together.
    y : ndarray, shape (n,)
        Values at the chart's x (NaN where the line has no value), display units.
    colour : str
    style : {"line", "dashed", "points", "linepoints"}
    lower, upper : ndarray or None
        A shaded band around the line (the 2-sigma band of a measurement).
    width : float
        Line width, px.
    difference_of : (str, str) or None
        Labels of two lines of the same chart whose difference ``a - b`` this line is
        (``y`` must be that difference): the page computes it from their samples instead
        of carrying it (time charts).
    """

    label: str
    y: np.ndarray
    colour: str = COLOURS[0]
    style: str = "line"
    lower: np.ndarray | None = None
    upper: np.ndarray | None = None
    width: float = 1.0
    difference_of: tuple[str, str] | None = None

    def __post_init__(self) -> None:
        if self.style not in STYLES:
            raise ValueError(f"line style {self.style!r} is not one of {STYLES}")


@dataclass(frozen=True)
class Region:
    """A shaded rectangle in data coordinates (``None``: unbounded that way).

    Attributes
    ----------
    x0, x1, y0, y1 : float or None
    label : str
    colour : str
    """

    x0: float | None
    x1: float | None
    y0: float | None
    y1: float | None
    label: str = ""
    colour: str = SPEC


@dataclass(frozen=True)
class Panel:
    """One y axis of a chart.

    Attributes
    ----------
    label : str
        Quantity, without its unit (``|f / f_des|``, ``force``).
    unit : str
        Display unit (empty for a ratio).
    lines : tuple of Line
    magnitude : bool
        Linear magnitudes that can be shown in dB (``dB re 1 unit``).
    log_y : bool
        Log y axis (ignored for a magnitude shown in dB).
    regions : tuple of Region
    height : float
        Relative height.
    """

    label: str
    unit: str
    lines: tuple[Line, ...]
    magnitude: bool = False
    log_y: bool = False
    regions: tuple[Region, ...] = ()
    height: float = 1.0

    def axis_label(self, db: bool = False) -> str:
        """The y label with its unit (``dB re 1 unit`` in dB)."""
        if db and self.magnitude:
            return f"{self.label} (dB re 1 {self.unit})" if self.unit else f"{self.label} (dB)"
        return f"{self.label} ({self.unit})" if self.unit else self.label


@dataclass(frozen=True)
class Chart:
    """A figure of the report.

    Attributes
    ----------
    key : str
        Unique in the page (``time-0``, ``frf-inner_loop``).
    title : str
    axis : TimeAxis or FrequencyAxis
    panels : tuple of Panel
    spans : tuple of (float, float)
        x ranges shaded grey in every panel (the measured periods).
    marks : tuple of float
        x positions marked by a red vertical line in every panel (limit events).
    width_in, height_in : float
        Size of the static drawing, in.
    """

    key: str
    title: str
    axis: TimeAxis | FrequencyAxis
    panels: tuple[Panel, ...]
    spans: tuple[tuple[float, float], ...] = ()
    marks: tuple[float, ...] = ()
    width_in: float = 9.0
    height_in: float = 0.0

    def __post_init__(self) -> None:
        labels = {line.label for p in self.panels for line in p.lines}
        for p in self.panels:
            for line in p.lines:
                if line.difference_of is not None and not set(line.difference_of) <= labels:
                    raise ValueError(
                        f"chart {self.key}: {line.label} is the difference of"
                        f" {line.difference_of}, not lines of the chart"
                    )
        n = self.axis.n if isinstance(self.axis, TimeAxis) else self.axis.f_hz.size
        for p in self.panels:
            for line in p.lines:
                for name, a in (("y", line.y), ("lower", line.lower), ("upper", line.upper)):
                    if a is not None and np.shape(a) != (n,):
                        raise ValueError(
                            f"chart {self.key}: {line.label}.{name} has shape {np.shape(a)},"
                            f" the axis has {n} points"
                        )

    @property
    def is_time(self) -> bool:
        """A time chart."""
        return isinstance(self.axis, TimeAxis)

    @property
    def size_in(self) -> tuple[float, float]:
        """Static figure size, in."""
        h = self.height_in or 0.8 + sum(2.2 * p.height for p in self.panels)
        return self.width_in, h


def min_max_pairs(x: np.ndarray, k: int) -> np.ndarray:
    """The smallest and the largest of every ``k`` samples of ``x``, in time order.

    Parameters
    ----------
    x : ndarray, shape (n,)
    k : int
        Samples per pair (at least 2).

    Returns
    -------
    ndarray, shape (2 ceil(n / k),)
        NaN where a whole block of ``k`` is NaN.
    """
    x = np.asarray(x, dtype=float)
    blocks = -(-x.size // k)
    xp = np.concatenate([x, np.full(blocks * k - x.size, np.nan)]).reshape(blocks, k)
    empty = np.all(np.isnan(xp), axis=1)
    lo = np.where(np.isnan(xp), np.inf, xp).argmin(axis=1)
    hi = np.where(np.isnan(xp), -np.inf, xp).argmax(axis=1)
    rows = np.arange(blocks)
    first = xp[rows, np.minimum(lo, hi)]
    second = xp[rows, np.maximum(lo, hi)]
    out = np.stack([first, second], axis=1).ravel()
    out[np.repeat(empty, 2)] = np.nan
    return out


def union_frequencies(*grids: np.ndarray) -> np.ndarray:
    """Sorted union of frequency grids, Hz (exact duplicates merged)."""
    return np.unique(np.concatenate([np.asarray(g, dtype=float).ravel() for g in grids]))


def on_grid(grid: np.ndarray, f_hz: np.ndarray, values: np.ndarray) -> np.ndarray:
    """``values`` at ``f_hz`` placed on ``grid`` (a superset of ``f_hz``), NaN elsewhere."""
    out = np.full(grid.size, np.nan)
    idx = np.searchsorted(grid, f_hz)
    out[idx] = values
    return out


def log_grid(lo: float, hi: float, n: int = 400) -> np.ndarray:
    """``n`` log-spaced frequencies from ``lo`` to ``hi``, Hz (for model curves)."""
    lo = max(float(lo), 1e-6)
    return np.geomspace(lo, max(float(hi), lo * 1.0001), n)
