"""The report's own figures: force tracking, time histories, the perturbation spread.

The excitation and FRF figures are those of :mod:`forcetune.excitation` and
:mod:`forcetune.sysid.plot` (one implementation for ``excite --plot``,
``identify --plot`` and the report).  Long time histories are drawn through their
min/max envelope (:func:`forcetune.plotting.envelope`) so that the vector figures stay
small whatever the log's length.
"""

from __future__ import annotations

import numpy as np

from forcetune.plotting import envelope, new_figure
from forcetune.report.gather import C2_ONE, ForceTracking, LogReport
from forcetune.report.verify_record import VerifyRecord

#: Length of the zoomed window of a force run's time history, s.
ZOOM_S = 0.5

_COLOURS = {"compensated": "C0", C2_ONE: "C3", None: "C4"}


def _spec_band(ax, band, centre: float, half: float, label: str | None) -> None:
    lo, hi = band
    ax.fill_between(
        [lo, hi], centre - half, centre + half, color="C2", alpha=0.15, lw=0, label=label
    )


def plot_force_tracking(ft: ForceTracking):
    """``|f/f_des|`` over the band, zoomed on the spec, and the phase error.

    Panel 1: every curve over its full range (the ``C2 = 1`` drop at the structure's
    resonance); panel 2: magnitude within three spec widths of 1, the spec band shaded;
    panel 3: phase error against the designed delay (each curve's own minimax delay when
    none is known), the spec band shaded.  Measured curves carry their 2-sigma bands,
    predictions are dashed.
    """
    fig, (ax_a, ax_m, ax_p) = new_figure((9, 9), 3, 1, sharex=True, height_ratios=[2.4, 2, 2])
    tol_m, tol_p = ft.spec.magnitude, ft.spec.phase_deg
    lo = min(float(c.frf.f_hz[0]) for c in ft.curves)
    hi = max(float(c.frf.f_hz[-1]) for c in ft.curves)
    band = ft.band_hz or (lo, hi)
    _spec_band(ax_a, band, 1.0, tol_m, None)
    _spec_band(ax_m, band, 1.0, tol_m, f"spec +-{100 * tol_m:g} %")
    _spec_band(ax_p, band, 0.0, tol_p, f"spec +-{tol_p:g} deg")
    for i, c in enumerate(ft.curves):
        f, h = c.frf.f_hz, c.frf.h
        colour = _COLOURS.get(c.compensation, f"C{5 + i % 4}")
        if c.kind == "predicted":
            style = {"ls": "--", "lw": 1.0, "color": colour, "alpha": 0.8}
        else:
            style = {"ls": "-", "lw": 0.8, "marker": ".", "ms": 3, "color": colour}
            if i and any(
                o.kind == "measured" and o.compensation == c.compensation for o in ft.curves[:i]
            ):
                style["color"] = f"C{5 + i % 4}"
        mag = np.abs(h)
        w = 2 * np.pi * f
        ph = np.degrees(np.angle(h * np.exp(1j * w * c.tracking.designed_delay_s)))
        if c.kind == "measured" and np.any(c.frf.std > 0):
            rel = 2 * c.frf.std / np.maximum(mag, 1e-300)
            for ax, centre, half in (
                (ax_a, mag, rel * mag),
                (ax_m, mag, rel * mag),
                (ax_p, ph, np.degrees(rel)),
            ):
                ax.fill_between(
                    f, centre - half, centre + half, color=style["color"], alpha=0.2, lw=0
                )
        ax_a.plot(f, mag, label=c.label, **style)
        ax_m.plot(f, mag, **style)
        ax_p.plot(f, ph, **style)
    ax_m.set_ylim(1 - 3 * tol_m, 1 + 3 * tol_m)
    ax_p.set_ylim(-3 * tol_p, 3 * tol_p)
    ax_a.set_ylabel("|f / f_des|")
    ax_m.set_ylabel("|f / f_des| (zoom)")
    tau = ft.designed_delay_s
    ax_p.set_ylabel("phase error (deg)")
    ax_p.set_title(
        "phase + w tau_d"
        + (f", tau_d = {1e3 * tau:.4g} ms" if tau is not None else ", tau_d: each curve's own"),
        fontsize=8,
        loc="left",
    )
    ax_p.set_xlabel("frequency (Hz)")
    ax_a.set_title("force tracking f / f_des (shaded: spec band)")
    ax_a.legend(loc="lower left", fontsize=7)
    ax_m.legend(loc="lower left", fontsize=7)
    ax_p.legend(loc="lower left", fontsize=7)
    return fig


def _mark_events(axes, entry: LogReport, origin_ns: int) -> None:
    times = [(e.time_ns - origin_ns) * 1e-9 for e in entry.log.events]
    for ax in axes:
        for t in times:
            ax.axvline(t, color="red", lw=0.7, alpha=0.7)


def plot_time_history(entry: LogReport):
    """Time histories of a log.

    Force-control run: desired and achieved force, the tracking error ``f - f_des``, and
    a :data:`ZOOM_S` window around the largest error.  Position run: ``x_cmd`` and
    ``x_p``, the force ``f`` and ``x_st``.  Limit events are red vertical lines; the
    measured periods (where the excitation was found) are shaded grey.
    """
    log = entry.log
    origin = int(entry.summary.get("start_ns", 0))
    sig = log.signals

    def series(name: str, scale: float = 1.0):
        s = sig[name]
        return s.time_s(origin), s.values * scale

    def shade(axes):
        if entry.window is None:
            return
        fs = sig[entry.excitation.signal_name].sample_rate_hz
        t0 = (sig[entry.excitation.signal_name].t0_ns - origin) * 1e-9
        a, b = entry.window
        for ax in axes:
            ax.axvspan(t0 + a / fs, t0 + b / fs, color="0.92", lw=0, zorder=0)

    if entry.is_force:
        fig, (ax1, ax2, ax3) = new_figure((9, 7.2), 3, 1, height_ratios=[2.2, 1.6, 2])
        fs, t0_ns, (f_des, f) = log.aligned(["f_des", "f"])
        t = (t0_ns - origin) * 1e-9 + np.arange(f.size) / fs
        ax1.plot(*envelope(t, f_des), lw=0.5, color="0.3", label="f_des (desired)")
        ax1.plot(*envelope(t, f), lw=0.5, color="C0", alpha=0.8, label="f (achieved)")
        ax1.set_ylabel("force (N)")
        ax1.legend(loc="upper right", fontsize=7)
        err = f - f_des
        n = err.size
        ax2.plot(*envelope(t, err), lw=0.5, color="C3")
        ax2.set_ylabel("f - f_des (N)")
        ax2.sharex(ax1)
        shade((ax1, ax2))
        _mark_events((ax1, ax2), entry, origin)
        if n and np.any(np.isfinite(err)):
            lo, hi = entry.window or (0, n)
            lo, hi = min(lo, n - 1), min(hi, n)
            k = lo + int(np.nanargmax(np.abs(err[lo:hi])))
            half = int(ZOOM_S * fs / 2)
            a, b = max(0, k - half), min(n, k + half)
            ax3.plot(t[a:b], f_des[a:b], lw=1, color="0.3", label="f_des")
            ax3.plot(t[a:b], f[a:b], lw=1, color="C0", label="f")
            ax3.plot(t[a:b], err[a:b], lw=0.8, color="C3", label="f - f_des")
            ax3.legend(loc="upper right", fontsize=7)
            ax3.set_title(f"zoom: {ZOOM_S:g} s around the largest error", fontsize=8, loc="left")
        ax3.set_ylabel("force (N)")
        ax3.set_xlabel("time (s)")
        ax1.set_title(
            f"{entry.name}: force control ({entry.compensation or 'compensator unknown'})"
        )
        return fig
    rows = [
        [(n, 1e3, "mm") for n in ("x_cmd", "x_p") if n in sig],
        [(n, 1.0, "N") for n in ("f", "f_des") if n in sig],
        [(n, 1e3, "mm") for n in ("x_st",) if n in sig],
    ]
    rows = [r for r in rows if r]
    fig, axes = new_figure((9, 2.1 * len(rows) + 0.8), len(rows), 1, sharex=True)
    axes = np.atleast_1d(axes)
    for ax, row in zip(axes, rows, strict=True):
        for j, (name, scale, _) in enumerate(row):
            ax.plot(*envelope(*series(name, scale)), lw=0.5, color=f"C{j}", label=name)
        ax.set_ylabel(f"{', '.join(n for n, _, _ in row)} ({row[0][2]})")
        ax.legend(loc="upper right", fontsize=7)
    shade(axes)
    _mark_events(axes, entry, origin)
    axes[-1].set_xlabel("time (s)")
    axes[0].set_title(f"{entry.name}: {entry.mode or 'unknown'} mode")
    return fig


def plot_perturbation(verify: VerifyRecord):
    """Distribution of the worst-case errors over the perturbed rigs of ``verify --perturb``."""
    p = verify.perturb or {}
    mag = np.asarray(p.get("worst_magnitude_error") or [], dtype=float)
    ph = np.asarray(p.get("worst_phase_error_deg") or [], dtype=float)
    fig, axes = new_figure((9, 3.2), 1, 2)
    tol_m = float(verify.spec["magnitude_tolerance"])
    tol_p = float(verify.spec["phase_tolerance_deg"])
    for ax, x, tol, label in (
        (axes[0], 100 * np.abs(mag), 100 * tol_m, "worst |f/f_des| error (%)"),
        (axes[1], np.abs(ph), tol_p, "worst phase error (deg)"),
    ):
        if x.size:
            ax.hist(x, bins=min(20, max(5, x.size // 2)), color="C0", alpha=0.8)
        ax.axvline(tol, color="C2", lw=1.5, label=f"spec {tol:g}")
        ax.set_xlabel(label)
        ax.set_ylabel("rigs")
        ax.legend(fontsize=7)
    fig.suptitle(f"{p.get('n', mag.size)} perturbed rigs", fontsize=9)
    return fig
