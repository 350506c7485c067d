"""The report's figures as :class:`~forcetune.report.charts.Chart` s, in the page's units.

Field conventions: frequency responses on a log-frequency axis, magnitude in dB (or
linear, a switch in the page), phase in degrees; where a delay is the target (the
inner loop's identified delay, the compensator's designed delay ``tau_d``) its phase
``-w tau`` is drawn next to the measured phase and the phase error ``phase + w tau`` has
a panel of its own.  Measured lines carry their 2-sigma bands and, for identified
relations, their coherence.  Time histories are carried at full resolution and drawn
through a min/max envelope (every peak kept).

Each builder takes the gathered data and the page's units (:mod:`forcetune.report.units`)
and returns charts; :class:`forcetune.report.markup.Figures` draws each twice (live and
static).
"""

from __future__ import annotations

import math

import numpy as np

from forcetune.errors import InputError
from forcetune.excitation.spectrum import period_spectrum
from forcetune.report.charts import (
    COLOURS,
    GREY,
    Chart,
    FrequencyAxis,
    Line,
    Panel,
    Region,
    TimeAxis,
    log_grid,
    min_max_pairs,
    on_grid,
    union_frequencies,
)
from forcetune.report.gather import C2_ONE, COMPENSATED, ForceTracking, LogReport
from forcetune.report.units import PageUnits
from forcetune.report.verify_record import VerifyRecord
from forcetune.sysid.delay_names import PHASE_SLOPE_FIT, TRANSPORT
from forcetune.sysid.model import FRF, IdentifiedModel

#: Length of the zoomed window of a force run's time history, s.
ZOOM_S = 0.5

#: Points of a model curve between the measured lines.
MODEL_POINTS = 300

_CURVE_COLOURS = {COMPENSATED: COLOURS[0], C2_ONE: COLOURS[3], None: COLOURS[4]}


def _deg(h: np.ndarray) -> np.ndarray:
    return np.degrees(np.unwrap(np.angle(h)))


def _align(p: np.ndarray, ref: float) -> np.ndarray:
    """``p`` (deg) moved by whole turns so that its first value is near ``ref``."""
    return p + 360 * np.round((ref - p[0]) / 360)


def _measured_lines(
    grid, frf: FRF, label: str, colour: str, scale: float = 1.0, ref: np.ndarray | None = None
):
    """Magnitude (2-sigma band), phase (deg, 2-sigma band) and coherence lines of an FRF."""
    f, h = frf.f_hz, frf.h
    r = np.ones(f.size) if ref is None else np.abs(ref)
    mag = np.abs(h) * scale / r
    rel = 2 * frf.std / np.maximum(np.abs(h), 1e-300)
    ph = _deg(h)
    mag_line = Line(
        label,
        on_grid(grid, f, mag),
        colour,
        "points",
        on_grid(grid, f, mag * (1 - rel)),
        on_grid(grid, f, mag * (1 + rel)),
    )
    band = np.degrees(np.minimum(rel, np.pi))
    ph_line = Line(
        label,
        on_grid(grid, f, ph),
        colour,
        "points",
        on_grid(grid, f, ph - band),
        on_grid(grid, f, ph + band),
    )
    coh = None
    if frf.coherence is not None:
        coh = Line(label, on_grid(grid, f, frf.coherence), colour, "points")
    return mag_line, ph_line, coh, ph


def _coherence_panel(coh: Line | None) -> tuple[Panel, ...]:
    if coh is None:
        return ()
    return (Panel("coherence", "", (coh,), height=0.6),)


# -- excitation -------------------------------------------------------------------------
def excitation_charts(ms, units: PageUnits, key: str) -> list[Chart]:
    """The excitation's time signal (measured periods shaded) and the amplitude spectrum
    of one measured period (excited lines against the other bins)."""
    q = units.signal(ms.signal_name)
    scale, unit = units.scale(q), units.symbol(q)
    x = ms.signal() * scale
    fs = ms.sample_rate_hz
    time = Chart(
        f"{key}-time",
        f"{ms.id}: {ms.lines.size} lines, crest factor {ms.crest_factor:.3f}"
        f" (inter-sample {ms.crest_factor_intersample:.3f})",
        TimeAxis(0.0, fs, x.size),
        (Panel(ms.signal_name, unit, (Line(ms.signal_name, x, COLOURS[0]),)),),
        spans=((ms.measured_start / fs, ms.measured_stop / fs),),
        height_in=3.2,
    )
    sp = period_spectrum(ms)  # floored as `excite --plot` draws it
    grid, amp = sp.f_hz, sp.amplitude * scale
    excited = np.where(sp.excited, amp, np.nan)
    other = np.where(sp.excited, np.nan, amp)
    spectrum = Chart(
        f"{key}-spectrum",
        f"{ms.id}: amplitude spectrum of one measured period",
        FrequencyAxis(grid),
        (
            Panel(
                f"amplitude of {ms.signal_name}",
                unit,
                (
                    Line(sp.OTHER_LABEL, other, "#999999", "points"),
                    Line("excited lines", excited, COLOURS[1], "points"),
                ),
                log_y=True,
            ),
        ),
        height_in=3.2,
    )
    return [time, spectrum]


# -- identified relations ---------------------------------------------------------------
def inner_loop_chart(model: IdentifiedModel) -> Chart:
    """``x_p/x_cmd``: magnitude, phase, the phase error against the phase-slope fit delay,
    coherence; the pure-delay and delay-rational models (each labelled with its named
    delay: :mod:`forcetune.sysid.delay_names`)."""
    frf = model.frf["inner_loop"]
    f = frf.f_hz
    grid = union_frequencies(f, log_grid(f.min(), f.max(), MODEL_POINTS))
    tau = model.inner_loop.tau_s
    mag, ph, coh, ph_meas = _measured_lines(grid, frf, "measured", COLOURS[0])
    w = 2 * np.pi * grid
    err_meas = on_grid(
        grid, f, np.degrees(np.unwrap(np.angle(frf.h * np.exp(2j * np.pi * f * tau))))
    )
    err_meas = err_meas - 360 * np.round(np.nanmean(err_meas) / 360)
    mags, phs, errs = [mag], [ph], [Line("measured", err_meas, COLOURS[0], "points")]
    models = [("pure delay", PHASE_SLOPE_FIT, model.inner_loop, COLOURS[1])]
    if model.inner_loop_dynamic is not None:
        models.append(("delay-rational", TRANSPORT, model.inner_loop_dynamic, COLOURS[2]))
    for name, delay, m, colour in models:
        label = f"{name}: {delay.name} {1e3 * m.tau_s:.4g} ms"
        h = m.response(grid)
        p = _align(_deg(h), float(np.interp(grid[0], f, ph_meas)))
        e = np.degrees(np.unwrap(np.angle(h * np.exp(1j * w * tau))))
        e -= 360 * np.round(np.mean(e) / 360)
        style = "dashed" if name == "pure delay" else "line"
        mags.append(Line(label, np.abs(h), colour, style))
        phs.append(Line(label, p, colour, style))
        errs.append(Line(label, e, colour, style))
    panels = (
        Panel("|x_p / x_cmd|", "", tuple(mags), magnitude=True),
        Panel("phase", "deg", tuple(phs)),
        Panel("phase error", "deg", tuple(errs)),
        *_coherence_panel(coh),
    )
    return Chart("frf-inner_loop", "inner loop x_p / x_cmd", FrequencyAxis(grid), panels)


def structure_chart(model: IdentifiedModel, units: PageUnits) -> Chart:
    """``x_st/f``: magnitude (compliance unit), phase and coherence, measured and the
    fitted mass-spring-damper."""
    frf = model.frf["structure"]
    f = frf.f_hz
    st = model.structure
    grid = union_frequencies(f, log_grid(f.min(), f.max(), 2 * MODEL_POINTS))
    scale = units.scale("compliance")
    mag, ph, coh, ph_meas = _measured_lines(grid, frf, "measured", COLOURS[0], scale)
    h = st.compliance(grid)
    label = f"m-c-k: f_n {st.f_n_hz:.4g} Hz, zeta {st.zeta:.3g}"
    panels = (
        Panel(
            "|x_st / f|",
            units.symbol("compliance"),
            (mag, Line(label, np.abs(h) * scale, COLOURS[1])),
            magnitude=True,
        ),
        Panel(
            "phase",
            "deg",
            (ph, Line(label, _align(_deg(h), float(np.interp(grid[0], f, ph_meas))), COLOURS[1])),
        ),
        *_coherence_panel(coh),
    )
    return Chart("frf-structure", "structure x_st / f", FrequencyAxis(grid), panels)


def compliance_chart(model: IdentifiedModel, units: PageUnits) -> Chart:
    """``f/(x_p - x_st)`` relative to the fitted ``k_lc``: magnitude, phase, coherence."""
    frf = model.frf["compliance"]
    k = model.compliance.k_lc
    grid = frf.f_hz
    mag, ph, coh, _ = _measured_lines(grid, frf, "measured", COLOURS[0], 1.0 / k)
    s = units.scale("stiffness")
    label = f"k_lc = {k * s:.5g} ± {model.compliance.k_lc_std * s:.3g} {units.symbol('stiffness')}"
    one = np.ones(grid.size)
    panels = (
        Panel("|f / (x_p - x_st)| / k_lc", "", (mag, Line(label, one, COLOURS[1])), magnitude=True),
        Panel("phase", "deg", (ph, Line(label, 0 * one, COLOURS[1]))),
        *_coherence_panel(coh),
    )
    return Chart("frf-compliance", "added compliance f / (x_p - x_st)", FrequencyAxis(grid), panels)


def residual_chart(model: IdentifiedModel) -> Chart | None:
    """Relative residual ``|H_measured / H_model - 1|`` of each model, with the 2-sigma
    noise of the measurement (a model within the noise stays under the grey line)."""
    from forcetune.sysid.plot import residuals

    res = residuals(model)
    if not res:
        return None
    grid = union_frequencies(*(rows[0][1] for rows in res.values()))
    titles = {
        "inner_loop": "x_p/x_cmd",
        "structure": "x_st/f",
        "compliance": "f/(x_p - x_st)",
    }
    panels = []
    for name, rows in res.items():
        *fits, (_, f, noise) = rows
        # The shaded noise starts a little below the smallest residual (in %), not at 0.
        finite = [r[np.isfinite(r) & (r > 0)] for _, _, r in rows]
        floor = 100 * max(
            0.3 * min((float(np.min(r)) for r in finite if r.size), default=1e-8), 1e-8
        )
        top = np.maximum(100 * noise, floor)
        lines = [
            Line("2 sigma noise", on_grid(grid, f, top), GREY, "line",
                 on_grid(grid, f, np.full(f.size, floor)), on_grid(grid, f, top))
        ]  # fmt: skip
        for i, (label, f_m, r) in enumerate(fits):
            lines.append(
                Line(
                    label,
                    on_grid(grid, f_m, np.maximum(100 * r, floor)),
                    COLOURS[i + 1],
                    "linepoints",
                )
            )
        panels.append(Panel(f"residual {titles[name]}", "%", tuple(lines), log_y=True))
    return Chart(
        "residuals", "relative residual of each fitted model", FrequencyAxis(grid), tuple(panels)
    )


def _frf_unit(unit: str, units: PageUnits) -> tuple[str, float]:
    """Display unit and scale of an FRF whose SI unit is ``unit``."""
    q = {"m/m": "ratio", "N/N": "ratio", "m/N": "compliance", "N/m": "stiffness"}.get(unit)
    if q is None:
        return unit, 1.0
    return units.symbol(q), units.scale(q)


def measured_frf_chart(frf: FRF, title: str, key: str, units: PageUnits) -> Chart:
    """A measured FRF alone (no model): magnitude, phase and coherence, 2-sigma bands."""
    unit, scale = _frf_unit(frf.unit, units)
    grid = frf.f_hz
    mag, ph, coh, _ = _measured_lines(grid, frf, "measured", COLOURS[0], scale)
    panels = (
        Panel(f"|{frf.output} / {frf.input}|", unit, (mag,), magnitude=True),
        Panel("phase", "deg", (ph,)),
        *_coherence_panel(coh),
    )
    return Chart(key, title, FrequencyAxis(grid), panels)


def distortion_chart(ps, channel: str, units: PageUnits, key: str) -> Chart:
    """A channel's averaged spectrum at the excited and the detection lines of an odd or
    random-odd grid, with each set's noise level (distortion: detection lines above it)."""
    from forcetune.sysid.plot import distortion_spectrum

    q = units.signal(channel)
    scale = units.scale(q)
    # The DC bin can be a detection line; a log-frequency axis starts above it.
    d = {k: tuple(a[v[0] > 0] for a in v) for k, v in distortion_spectrum(ps, channel).items()}
    grid = union_frequencies(*(v[0] for v in d.values()))
    floor = max(float(np.max(d["excited"][1])) * 1e-9, 1e-300)
    colours = {"excited": COLOURS[0], "odd": COLOURS[3], "even": COLOURS[2]}
    names = {
        "excited": "excited lines",
        "odd": "odd detection lines",
        "even": "even detection lines",
    }
    lines = []
    for kind, (f, amp, noise) in d.items():
        lines.append(
            Line(
                names[kind],
                on_grid(grid, f, np.maximum(amp, floor) * scale),
                colours[kind],
                "points",
            )
        )
        lines.append(
            Line(
                f"noise std, {kind}",
                on_grid(grid, f, np.maximum(noise, floor) * scale),
                colours[kind],
                "line",
                width=0.6,
            )
        )
    return Chart(
        key,
        f"{channel}: excited and detection lines",
        FrequencyAxis(grid),
        (Panel(f"|{channel}|", units.symbol(q), tuple(lines), log_y=True),),
        height_in=3.4,
    )


# -- force tracking -------------------------------------------------------------------
def force_tracking_chart(ft: ForceTracking) -> Chart:
    """``f/f_des``: magnitude (spec band), magnitude error in %, phase with the designed
    delay's phase ``-w tau_d``, and the phase error against it (spec band).  Measured
    curves carry their 2-sigma bands; predictions from the model are dashed."""
    grid = union_frequencies(*(c.frf.f_hz for c in ft.curves))
    lo = float(grid[0])
    hi = float(grid[-1])
    band = ft.band_hz or (lo, hi)
    tol_m, tol_p = ft.spec.magnitude, ft.spec.phase_deg
    mags, errs, phs, perrs = [], [], [], []
    used: set[str] = set()
    for c in ft.curves:
        f, h = c.frf.f_hz, c.frf.h
        colour = _CURVE_COLOURS.get(c.compensation, COLOURS[4])
        if c.kind == "measured" and colour in used:
            colour = COLOURS[5 + len(used) % 4]
        used.add(colour)
        style = "dashed" if c.kind == "predicted" else "linepoints"
        mag = np.abs(h)
        tau = c.tracking.designed_delay_s
        perr = np.degrees(np.angle(h * np.exp(2j * np.pi * f * tau)))
        ph = _deg(h)
        lower = upper = elo = ehi = plo = phi = None
        if c.kind == "measured" and np.any(c.frf.std > 0):
            rel = 2 * c.frf.std / np.maximum(mag, 1e-300)
            lower, upper = on_grid(grid, f, mag * (1 - rel)), on_grid(grid, f, mag * (1 + rel))
            elo = on_grid(grid, f, 100 * (mag * (1 - rel) - 1))
            ehi = on_grid(grid, f, 100 * (mag * (1 + rel) - 1))
            d = np.degrees(np.minimum(rel, np.pi))
            plo, phi = on_grid(grid, f, perr - d), on_grid(grid, f, perr + d)
        mags.append(Line(c.label, on_grid(grid, f, mag), colour, style, lower, upper))
        errs.append(Line(c.label, on_grid(grid, f, 100 * (mag - 1)), colour, style, elo, ehi))
        phs.append(Line(c.label, on_grid(grid, f, ph), colour, style))
        perrs.append(Line(c.label, on_grid(grid, f, perr), colour, style, plo, phi))
    tau_d = ft.designed_delay_s
    if tau_d is not None:
        phs.append(
            Line(
                f"designed delay -w tau_d, tau_d = {1e3 * tau_d:.4g} ms",
                np.degrees(-2 * np.pi * grid * tau_d),
                GREY,
                "dashed",
            )
        )
    spec_m = f"spec ±{100 * tol_m:g} %"
    spec_p = f"spec ±{tol_p:g} deg"
    panels = (
        Panel(
            "|f / f_des|",
            "",
            tuple(mags),
            magnitude=True,
            height=1.3,
            regions=(Region(band[0], band[1], 1 - tol_m, 1 + tol_m, spec_m),),
        ),
        Panel(
            "|f / f_des| - 1",
            "%",
            tuple(errs),
            regions=(Region(band[0], band[1], -100 * tol_m, 100 * tol_m, spec_m),),
        ),
        Panel("phase", "deg", tuple(phs)),
        Panel(
            "phase error",
            "deg",
            tuple(perrs),
            regions=(Region(band[0], band[1], -tol_p, tol_p, spec_p),),
        ),
    )
    return Chart(
        "force-tracking",
        "force tracking f / f_des (shaded: spec band)",
        FrequencyAxis(grid),
        panels,
    )


def perturbation_charts(verify: VerifyRecord) -> list[Chart]:
    """Share of the perturbed rigs of ``verify --perturb`` whose worst-case error stays
    at or below each level (empirical distribution), against the spec."""
    p = verify.perturb or {}
    out = []
    for key, name, unit, tol, values in (
        (
            "magnitude",
            "worst |f/f_des| error",
            "%",
            100 * float(verify.spec["magnitude_tolerance"]),
            100 * np.abs(np.asarray(p.get("worst_magnitude_error") or [], dtype=float)),
        ),
        (
            "phase",
            "worst phase error",
            "deg",
            float(verify.spec["phase_tolerance_deg"]),
            np.abs(np.asarray(p.get("worst_phase_error_deg") or [], dtype=float)),
        ),
    ):
        v = np.sort(values[np.isfinite(values)])
        if v.size == 0:
            continue
        x, counts = np.unique(v, return_counts=True)
        share = np.cumsum(counts) / v.size
        out.append(
            Chart(
                f"perturbation-{key}",
                f"{p.get('n', v.size)} perturbed rigs: {name}",
                FrequencyAxis(x, log=False, label=f"{name} ({unit})"),
                (
                    Panel(
                        "share of rigs at or below",
                        "",
                        (Line("perturbed rigs", share, COLOURS[0], "linepoints"),),
                        regions=(Region(None, tol, None, None, f"within spec ({tol:g} {unit})"),),
                    ),
                ),
                height_in=2.8,
            )
        )
    return out


# -- time histories -----------------------------------------------------------------
def _events(entry: LogReport, origin_ns: int) -> tuple[float, ...]:
    return tuple((e.time_ns - origin_ns) * 1e-9 for e in entry.log.events)


def _spans(entry: LogReport, origin_ns: int) -> tuple[tuple[float, float], ...]:
    if entry.window is None:
        return ()
    s = entry.log.signals[entry.excitation.signal_name]
    t0 = (s.t0_ns - origin_ns) * 1e-9
    a, b = entry.window
    return ((t0 + a / s.sample_rate_hz, t0 + b / s.sample_rate_hz),)


#: Samples of time histories a page carries at full resolution (about a byte each once
#: packed, see :mod:`forcetune.report.encode`): the demo's five logs hold 0.9 million.
FULL_RESOLUTION_SAMPLES = 3_000_000


def time_history_signals(entry: LogReport) -> tuple[int, int]:
    """``(signals, samples per signal)`` of a log's time-history chart."""
    sig = entry.log.signals
    if entry.is_force:
        return 2, max(sig["f"].n, sig["f_des"].n)
    names = [n for n in ("x_cmd", "x_p", "f", "f_des", "x_st") if n in sig]
    return len(names), max((sig[n].n for n in names), default=0)


def time_history_budget(entries, total: int = FULL_RESOLUTION_SAMPLES) -> int | None:
    """The longest record (samples per signal) a page of these logs carries in full, or
    ``None`` when every one fits within ``total`` samples.

    Records shorter than the result keep every sample; longer ones are carried as their
    min/max (:func:`time_history_charts`), so the page stays within its size budget
    whatever the logs' length.
    """
    sizes = [time_history_signals(e) for e in entries]
    if sum(m * n for m, n in sizes) <= total:
        return None
    # The same length cap for every log: the shortest ones keep all their samples.
    cap = total // max(1, sum(m for m, _ in sizes))
    for _ in range(len(sizes)):
        short = sum(m * n for m, n in sizes if n <= cap)
        rest = sum(m for m, n in sizes if n > cap)
        if rest == 0:
            break
        cap = max(cap, (total - short) // rest)
    return max(cap, 1000)


def _carried(axis: TimeAxis, arrays: dict[str, np.ndarray], max_points: int | None):
    """The time base and signals as the page carries them: every sample, or, for a
    record longer than ``max_points``, the min/max of every ``k`` samples."""
    if max_points is None or axis.n <= max_points:
        return axis, arrays, ""
    k = max(2, math.ceil(2 * axis.n / max_points))
    out = {name: min_max_pairs(a, k) for name, a in arrays.items()}
    n = next(iter(out.values())).size
    note = f" (longer than the page holds: min/max of every {k} samples)"
    return TimeAxis(axis.t0_s, 2 * axis.sample_rate_hz / k, n, k), out, note


def time_history_charts(
    entry: LogReport, units: PageUnits, key: str, max_points: int | None = None
) -> list[Chart]:
    """Time histories of a log.

    Force-control run: desired and achieved force and the tracking error ``f - f_des``,
    and a :data:`ZOOM_S` window around the largest error.  Position run: ``x_cmd`` and
    ``x_p``, the force ``f`` and ``x_st``.  Limit events are red lines, the measured
    periods (where the excitation was found) shaded grey.  Every sample is carried,
    unless a record is longer than ``max_points`` (the page's budget, see
    :func:`time_history_budget`): then its min/max of every ``k`` samples is (the zoom
    on the largest error keeps its samples).
    """
    log = entry.log
    origin = int(entry.summary.get("start_ns", 0))
    marks, spans = _events(entry, origin), _spans(entry, origin)
    fu = units.scale("force")
    f_unit = units.symbol("force")
    if entry.is_force:
        fs, t0_ns, (f_des, f) = log.aligned(["f_des", "f"])
        axis = TimeAxis((t0_ns - origin) * 1e-9, fs, f.size)
        err = f - f_des
        shown, c, note = _carried(axis, {"f_des": f_des, "f": f, "err": err}, max_points)
        title = f"{entry.name}: force control ({entry.compensation or 'compensator unknown'})"
        # With every sample in the page the error is computed there from f and f_des.
        diff = ("f (achieved)", "f_des (desired)") if not note else None
        main = Chart(
            key,
            title + note,
            shown,
            (
                Panel(
                    "force",
                    f_unit,
                    (
                        Line("f_des (desired)", c["f_des"] * fu, GREY),
                        Line("f (achieved)", c["f"] * fu, COLOURS[0]),
                    ),
                ),
                Panel(
                    "f - f_des",
                    f_unit,
                    (Line("f - f_des", c["err"] * fu, COLOURS[3], difference_of=diff),),
                    height=0.8,
                ),
            ),
            spans=spans,
            marks=marks,
        )
        out = [main]
        n = err.size
        if n and np.any(np.isfinite(err)):
            lo, hi = entry.window or (0, n)
            lo, hi = min(lo, n - 1), min(hi, n)
            k = lo + int(np.nanargmax(np.abs(err[lo:hi])))
            half = int(ZOOM_S * fs / 2)
            a, b = max(0, k - half), min(n, k + half)
            out.append(
                Chart(
                    f"{key}-zoom",
                    f"{entry.name}: {ZOOM_S:g} s around the largest error"
                    f" ({abs(err[k]) * fu:.4g} {f_unit} at {axis.t0_s + k / fs:.4g} s)",
                    TimeAxis(axis.t0_s + a / fs, fs, b - a),
                    (
                        Panel(
                            "force",
                            f_unit,
                            (
                                Line("f_des", f_des[a:b] * fu, GREY),
                                Line("f", f[a:b] * fu, COLOURS[0]),
                                Line(
                                    "f - f_des",
                                    err[a:b] * fu,
                                    COLOURS[3],
                                    difference_of=("f", "f_des"),
                                ),
                            ),
                        ),
                    ),
                    marks=tuple(t for t in marks if axis.t0_s + a / fs <= t <= axis.t0_s + b / fs),
                    height_in=3.0,
                )
            )
        return out
    sig = log.signals
    rows = [
        [n for n in ("x_cmd", "x_p") if n in sig],
        [n for n in ("f", "f_des") if n in sig],
        [n for n in ("x_st",) if n in sig],
    ]
    rows = [r for r in rows if r]
    names = [n for r in rows for n in r]
    try:
        fs, t0_ns, values = log.aligned(names)
        groups = [(rows, dict(zip(names, values, strict=True)), fs, t0_ns)]
    except InputError:  # not on one clock: one chart per signal
        groups = [([[n]], {n: sig[n].values}, sig[n].sample_rate_hz, sig[n].t0_ns) for n in names]
    out = []
    for i, (grows, vals, fs, t0_ns) in enumerate(groups):
        n = next(iter(vals.values())).size
        axis, vals, note = _carried(TimeAxis((t0_ns - origin) * 1e-9, fs, n), vals, max_points)
        panels = []
        for row in grows:
            q = units.signal(row[0])
            panels.append(
                Panel(
                    ", ".join(row),
                    units.symbol(q),
                    tuple(
                        Line(name, vals[name] * units.scale(q), COLOURS[j])
                        for j, name in enumerate(row)
                    ),
                )
            )
        out.append(
            Chart(
                key if i == 0 else f"{key}-{i}",
                f"{entry.name}: {entry.mode or 'unknown'} mode{note}",
                axis,
                tuple(panels),
                spans=spans,
                marks=marks,
            )
        )
    return out


def hybrid_charts(view, units: PageUnits, key: str, max_points: int | None = None) -> list[Chart]:
    """A hybrid test against its references (:class:`~forcetune.report.hybrid_view.HybridView`).

    One chart of the storeys' displacements, a panel per storey (the physical one first):
    the test, the reference with the physical storey as identified and as the truth
    (dashed), and the test's difference from the identified one; one chart of the
    interface force: commanded ``f_des``, measured ``f`` and the force the numerical
    substructure needed at that instant, ``f_int`` (and ``f - f_int``, the coupling
    error).  Long records are carried as their min/max (:func:`time_history_charts`).
    """
    fs = view.sample_rate_hz
    m = view.test.shape[0]
    du, d_unit = units.scale("displacement"), units.symbol("displacement")
    fu, f_unit = units.scale("force"), units.symbol("force")
    arrays = {f"test-{j}": view.test[:, j] for j in range(view.test.shape[1])}
    for label, ref in view.references.items():
        arrays.update({f"{label}-{j}": ref[:, j] for j in range(ref.shape[1])})
        if label == "identified":
            arrays.update({f"err-{label}-{j}": view.test[:, j] - ref[:, j]
                           for j in range(ref.shape[1])})  # fmt: skip
    axis, c, note = _carried(TimeAxis(0.0, fs, m), arrays, max_points)
    names = {"identified": "reference, physical as identified",
             "truth": "reference, physical as the truth"}  # fmt: skip
    # Every panel holds lines of the same labels (they toggle together), so the
    # difference is carried, not computed by the page from labels.
    panels = []
    for j, label in enumerate(view.labels):
        lines = [Line("hybrid test", c[f"test-{j}"] * du, COLOURS[0], width=1.4)]
        for i, ref in enumerate(view.references):
            lines.append(Line(names[ref], c[f"{ref}-{j}"] * du, (GREY, COLOURS[1])[i % 2],
                              "dashed" if ref == "truth" else "line"))  # fmt: skip
        lines.append(Line("hybrid - reference (identified)", c[f"err-identified-{j}"] * du,
                          COLOURS[3]))  # fmt: skip
        panels.append(Panel(f"{label} displacement", d_unit, tuple(lines)))
    out = [
        Chart(
            f"{key}-storeys",
            "Hybrid test against the reference, storey by storey" + note,
            axis,
            tuple(panels),
        )
    ]
    force = {k: v for k, v in view.force.items()}
    force["coupling"] = force["f"] - force["f_int"]
    axis, c, note = _carried(TimeAxis(0.0, fs, m), force, max_points)
    coupled = None if note else ("f (measured)", "f_int (numerical substructure)")
    out.append(
        Chart(
            f"{key}-force",
            "Interface force: commanded, measured and what the numerical substructure needed" + note,
            axis,
            (
                Panel(
                    "force",
                    f_unit,
                    (
                        Line("f_des (commanded)", c["f_des"] * fu, GREY),
                        Line("f (measured)", c["f"] * fu, COLOURS[0]),
                        Line("f_int (numerical substructure)", c["f_int"] * fu, COLOURS[2], "dashed"),
                    ),
                ),
                Panel(
                    "f - f_int",
                    f_unit,
                    (
                        Line(
                            "f - f_int (coupling error)",
                            c["coupling"] * fu,
                            COLOURS[3],
                            difference_of=coupled,
                        ),
                    ),
                    height=0.8,
                ),
            ),
        )
    )
    return out
