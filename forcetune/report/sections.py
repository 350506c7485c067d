"""The sections of the report: each a function of the gathered data giving its HTML.

:data:`SECTIONS` lists them in order; :func:`present_sections` says which a report holds
(each only when its data is there) and :func:`section` renders one.  Every number is
shown in the page's units (:mod:`forcetune.report.units`), stated in the table header or
the row's label, and every figure is a chart of :mod:`forcetune.report.figures`.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Callable
from pathlib import Path

import numpy as np

from forcetune.report.gather import C2_ONE, COMPENSATED, ReportData, method_name
from forcetune.report.markup import Figures, esc, kv, num, pm, table, verdict
from forcetune.report.units import PageUnits
from forcetune.sysid import delay_names as dn

#: The sections in page order: results first (what a test engineer opens the report for:
#: the verdict, force tracking and its scores, the identified rig, the compensator, the
#: records), then what the test played and what went wrong, and provenance last,
#: collapsed (files, hashes, log and channel tables, run metadata).
SECTIONS = {
    "summary": "Summary",
    "force-tracking": "Force tracking",
    "scores": "Tracking scores J1-J3",
    "hybrid": "Hybrid simulation",
    "frf": "Frequency responses and fitted models",
    "distortion": "Nonlinear distortion",
    "compensator": "Compensator",
    "time-histories": "Time histories",
    "excitation": "Excitation",
    "events": "Limit events and warnings",
    "provenance": "Run metadata and provenance",
}

_PEAK_SIGNAL = {"stroke": "x_p", "force": "f", "valve": "u"}

#: The one-line explanation of the scores, shown with them.
SCORES_NOTE = (
    "J2 and J3 after J1 are the error left once f_des is delayed by J1: what compensation"
    " changes, since the inner loop's delay stays in the force by design (f/f_des ="
    " e^(-s tau_d)); the raw J2 and J3 include that delay, as the specimen sees it."
)


def _pct(v, digits: int = 3) -> str:
    """A fraction in percent (a dash when missing)."""
    return "-" if v is None else num(100 * float(v), digits)


# -- the first screen: what the compensation does -------------------------------------
def _tracking_of(d: ReportData, compensation: str):
    """The measured ``f/f_des`` tracking of a compensation: the verify file's, else a log's."""
    ft = d.force
    if ft is None:
        return None
    measured = [c for c in ft.curves if c.kind == "measured" and c.compensation == compensation]
    return measured[0].tracking if measured else None


def _best_score(rows):
    """The row to show for a method: the verify file's, else a log's; one holding the
    aligned J2/J3 before one that does not (an older verify file)."""
    rows = sorted(rows, key=lambda s: (s.nrms_error_aligned is None, s.source != "verify file"))
    return rows[0] if rows else None


def _scores_of(d: ReportData, compensation: str):
    return _best_score([s for s in d.scores if s.compensation == compensation])


def _worst_magnitude(t) -> tuple[float, float]:
    """``|f/f_des|`` furthest from 1 and its frequency, Hz."""
    if abs(t.magnitude_min - 1) >= abs(t.magnitude_max - 1):
        return t.magnitude_min, t.magnitude_min_hz
    return t.magnitude_max, t.magnitude_max_hz


def headline(d: ReportData) -> str:
    """The verdict and, tuned next to ``C2 = 1``: J2 after J1, the worst ``|f/f_des|`` and
    the worst phase error (empty when the report has no force-control result)."""
    tuned = (_tracking_of(d, COMPENSATED), _scores_of(d, COMPENSATED))
    base = (_tracking_of(d, C2_ONE), _scores_of(d, C2_ONE))
    if not any(tuned) and not any(base):
        return ""
    cells = []
    v = d.verify
    if v is not None:
        cls = "ok" if v.passed else "bad"
        cells.append(
            f'<div class="hl {cls}" data-headline="verdict"><div class="hl-k">verify</div>'
            f'<div class="hl-v">{verdict(v.passed)}</div><div class="hl-b">spec'
            f" ±{num(100 * float(v.spec['magnitude_tolerance']), 3)} %,"
            f" ±{num(v.spec['phase_tolerance_deg'], 3)} deg, {num(v.band_hz[0])}-"
            f"{num(v.band_hz[1])} Hz</div></div>"
        )

    def cell(key, title, tuned_text, base_text, note=""):
        base_html = f"<div class='hl-b'>{C2_ONE}: {base_text}</div>" if base_text else ""
        note_html = f"<div class='hl-n'>{note}</div>" if note else ""
        return (
            f'<div class="hl" data-headline="{key}"><div class="hl-k">{title}</div>'
            f'<div class="hl-v">tuned: {tuned_text}</div>{base_html}{note_html}</div>'
        )

    st, sb = tuned[1], base[1]
    if st is not None or sb is not None:
        cells.append(
            cell(
                "j2-aligned",
                "J2 after J1 (RMS error, delay removed)",
                f"{_pct(st.nrms_error_aligned if st else None)} %" if st else "-",
                f"{_pct(sb.nrms_error_aligned)} %" if sb else "",
                "raw J2 (delay kept): "
                + ", ".join(
                    f"{name} {_pct(x.nrms_error)} %"
                    for name, x in (("tuned", st), (C2_ONE, sb))
                    if x is not None
                ),
            )
        )
    tt, tb = tuned[0], base[0]
    if tt is not None or tb is not None:

        def worst(t):
            if t is None:
                return "-"
            m, f = _worst_magnitude(t)
            return f"{num(m, 4)} ({num(100 * (m - 1), 2)} %) at {num(f, 4)} Hz"

        cells.append(
            cell(
                "magnitude",
                "worst |f/f_des| over the band",
                worst(tt),
                worst(tb) if tb is not None else "",
            )
        )
        cells.append(
            cell(
                "phase",
                "worst phase error vs the designed delay",
                f"{num(tt.phase_error_max_deg, 3)} deg" if tt else "-",
                f"{num(tb.phase_error_max_deg, 3)} deg" if tb else "",
                f"tau_d = {num(1e3 * d.force.designed_delay_s, 4)} ms"
                if d.force is not None and d.force.designed_delay_s is not None
                else "",
            )
        )
    return f'<div class="headline" id="headline">{"".join(cells)}</div>'


def _summary(d: ReportData, u: PageUnits) -> str:
    out = [headline(d)]
    v = d.verify
    if v is not None:
        c = v.compensated
        text = (
            f"Force control on rig {esc(v.rig_name)}: |f/f_des| {num(c.magnitude_min)} to"
            f" {num(c.magnitude_max)}, phase error up to {num(c.phase_error_max_deg, 3)} deg over"
            f" {num(v.band_hz[0])}-{num(v.band_hz[1])} Hz (spec"
            f" ±{num(100 * float(v.spec['magnitude_tolerance']), 3)} %,"
            f" ±{num(v.spec['phase_tolerance_deg'], 3)} deg)."
        )
        if v.baseline is not None:
            text += (
                f" Without compensation (C2 = 1): {num(v.baseline.magnitude_min)} to"
                f" {num(v.baseline.magnitude_max)}."
            )
        cls = "ok" if v.passed else "bad"
        out.append(f'<div class="verdict {cls}">Verify: {verdict(v.passed)}. {text}</div>')
    h = getattr(d, "hybrid", None)
    if h is not None:
        out.append(_hybrid_verdict(h))
    rows = [
        ("logs", esc(", ".join(e.described for e in d.logs)) or "none"),
    ]
    if d.verify_logs:
        rows.append(("verify logs", esc(", ".join(e.name for e in d.verify_logs))))
    rows.append(("rig", esc(d.rig())))
    m = d.model
    if m is not None:
        if d.model_origin == "file" and d.model_file is not None:
            origin = f"from the model file {Path(d.model_file.path).name}"
        elif d.model_origin == "file":
            origin = "from the model file given"
        else:
            origin = "identified by the report from the logs"
        rows.append(("model", esc(origin)))
        rows += _parameter_rows(m, u, with_ci=False)
    n_events = sum(len(e.log.events) for e in d.all_logs)
    rows += [("limit events", str(n_events)), ("warnings", str(len(d.warnings)))]
    out.append(kv(rows))
    return "".join(out)


def _meaning(delay: dn.DelayName) -> str:
    """What a delay is, as a note after its value (:mod:`~forcetune.sysid.delay_names`)."""
    return f' <span class="note">{esc(delay.meaning)}</span>'


def _parameter_rows(m, u: PageUnits, with_ci: bool):
    """Rows ``(label with unit, value ± std[, 95 % half-width])`` of the model's parameters:
    the inner loop's delays by their one name (each with what it is), then the rest."""
    il, st, co = m.inner_loop, m.structure, m.compliance
    sd = st.std
    named = {d.key: d for d in dn.DELAY_NAMES}
    items = [
        *(
            (named[k].name, "delay", e["value_s"], e["std_s"], named[k])
            for k, e in m.delays().items()
        ),
        ("inner-loop gain", "ratio", il.gain, il.gain_std, None),
        ("m_st", "mass", st.m_st, sd["m_st"], None),
        ("c_st", "damping", st.c_st, sd["c_st"], None),
        ("k_st", "stiffness", st.k_st, sd["k_st"], None),
        ("f_n", "frequency", st.f_n_hz, sd["f_n_hz"], None),
        ("zeta", "ratio", st.zeta, sd["zeta"], None),
        ("k_lc", "stiffness", co.k_lc, co.k_lc_std, None),
    ]
    rows = []
    for label, q, value, std, delay in items:
        k = u.scale(q)
        row = [u.label(label, q), pm(value, std, 5, k) + ("" if delay is None else _meaning(delay))]
        if with_ci:
            row.append(num(1.96 * std, 3, k) if std is not None else "-")
        rows.append(row if with_ci else tuple(row))
    return rows


def _provenance(d: ReportData, u: PageUnits) -> str:
    """Files, hashes, logs, channels and run metadata, collapsed (opened for print)."""
    n_files = len(d.all_logs) + sum(
        ref is not None for ref in (d.model_file, d.coefficients_file, d.verify_file)
    )
    return (
        f'<details class="provenance"><summary>Files ({n_files}), their SHA-256, the logs,'
        " their channels and run metadata</summary>"
        + _provenance_tables(d, u)
        + "</details>"
    )


def _provenance_tables(d: ReportData, u: PageUnits) -> str:
    out = [
        kv(
            [
                ("report created", esc(d.created)),
                ("toolkit", f"forcetune {esc(d.toolkit_version)}"),
            ]
        )
    ]
    files = []
    for e in d.all_logs:
        s = e.summary
        role = "log" if e.role == "log" else f"verify log ({e.role})"
        files.append(
            [
                esc(role),
                esc(e.name),
                f'<span class="hash">{esc(s.get("sha256"))}</span>',
                num(s.get("size_bytes"), 12),
            ]
        )
    for role, ref in (
        ("model", d.model_file),
        ("coefficients", d.coefficients_file),
        ("verify", d.verify_file),
    ):
        if ref is not None:
            files.append(
                [
                    esc(role),
                    esc(Path(ref.path).name),
                    f'<span class="hash">{esc(ref.sha256)}</span>',
                    num(ref.size_bytes, 12),
                ]
            )
    out.append("<h3>Files</h3>" + table(["role", "file", "SHA-256", "size (bytes)"], files, (3,)))
    out.append("<h3>Logs</h3>" + _log_table(d.all_logs))
    out.append("<h3>Channels</h3>" + _channel_table(d.all_logs))
    m = d.model
    if m is not None:
        prov = m.provenance or {}
        have = {e.log.sha256 for e in d.all_logs if e.log.sha256}
        rows = [
            [
                esc(Path(str(x.get("name"))).name),
                f'<span class="hash">{esc(x.get("sha256"))}</span>',
                esc(x.get("mode") or "not recorded"),
                esc(x.get("excitation_id")),
                num(x.get("periods_used"), 6),
                "yes" if x.get("sha256") in have else "no",
            ]
            for x in prov.get("logs", [])
        ]
        title = "Model" if d.model_origin == "file" else "Model (identified by the report)"
        band = prov.get("band_hz") or [None, None]
        out.append(f"<h3>{title}</h3>")
        out.append(
            kv(
                [
                    ("rig", esc(prov.get("rig") or "not recorded in the logs it was identified from")),
                    *([("rig from", esc(prov["rig_source"]))] if prov.get("rig_source") else []),
                    ("band (Hz)", f"{num(band[0])}-{num(band[1] if len(band) > 1 else None)}"),
                    ("sample rate (Hz)", num(prov.get("sample_rate_hz"))),
                    ("created", esc(prov.get("created"))),
                    ("toolkit version", esc(prov.get("toolkit_version"))),
                ]
            )
        )
        out.append(
            table(
                ["identified from", "SHA-256", "mode", "excitation", "periods", "in this report"],
                rows,
                (4,),
            )
        )
    c = d.coefficients
    if c is not None:
        src = (c.model or {}).get("source") or {}
        out.append(
            "<h3>Coefficients</h3>"
            + kv(
                [
                    ("designed from", esc(src.get("file"))),
                    ("model SHA-256", f'<span class="hash">{esc(src.get("sha256"))}</span>'),
                    ("rig of the model", esc(((c.model or {}).get("provenance") or {}).get("rig"))),
                    ("sample rate (Hz)", num(c.sample_rate_hz)),
                ]
            )
        )
    v = d.verify
    if v is not None:
        out.append(
            "<h3>Verify</h3>"
            + kv(
                [
                    ("rig", esc(v.rig.get("name"))),
                    ("rig source", esc(v.rig.get("source"))),
                    ("rig SHA-256", f'<span class="hash">{esc(v.rig.get("sha256"))}</span>'),
                    ("coefficients", esc(v.coefficients.get("file"))),
                    (
                        "coefficients SHA-256",
                        f'<span class="hash">{esc(v.coefficients.get("sha256"))}</span>',
                    ),
                    ("sample rate (Hz)", num(v.sample_rate_hz)),
                    ("created", esc(v.created)),
                    ("toolkit version", esc(v.toolkit_version)),
                ]
            )
        )
    return "".join(out)


def _log_table(entries) -> str:
    """Metadata of every log side by side: one row per field, one column per log."""
    fields: list[tuple[str, Callable]] = [
        ("format", lambda e: esc(e.format)),
        ("mode", lambda e: esc(e.mode or "not recorded")),
        ("rig", lambda e: esc(e.log.metadata.get("rig") or "not recorded in the log")),
        ("excitation id", lambda e: esc(e.log.metadata.get("excitation_id"))),
        ("sample rate (Hz)", lambda e: num(e.log.metadata.get("sample_rate_hz") or _rate(e))),
        (
            "start (UTC)",
            lambda e: esc(e.summary.get("start_utc") or e.log.metadata.get("start_time")),
        ),
        ("duration (s)", lambda e: num(e.summary.get("duration_s"))),
        ("seed", lambda e: esc(e.log.metadata.get("seed"))),
        ("toolkit version", lambda e: esc(e.log.metadata.get("toolkit_version"))),
        ("compensation", lambda e: esc(e.compensation)),
    ]
    for key in ("model", "noise", "compensator", "simulator", "stopped"):
        if any(e.log.metadata.get(key) for e in entries):
            fields.append((key, lambda e, key=key: esc(e.log.metadata.get(key))))

    def found(e) -> str:
        if e.match is None:
            return "-"
        fs = e.excitation.sample_rate_hz
        return (
            f"at {num(e.match.start / fs)} s, correlation {num(e.match.correlation, 6)},"
            f" scale {num(e.match.scale, 5)}"
        )

    fields.append(("excitation found", found))
    fields.append(
        (
            "attachments",
            lambda e: esc(", ".join(a["name"] for a in e.summary.get("attachments", []))),
        )
    )
    rows = [[esc(name), *(cell(e) for e in entries)] for name, cell in fields]
    return table(["", *(e.name for e in entries)], rows)


def _channel_table(entries) -> str:
    """Channels of every log; those sharing a time base (rate, start, length) on one row."""
    from forcetune.logs.mcap import layout

    rows = []
    for e in entries:
        groups: dict[tuple, list[dict]] = {}
        for c in e.summary.get("channels", []):
            key = (c["sample_rate_hz"], c["samples"], round(c["start_s"], 9))
            groups.setdefault(key, []).append(c)
        for (rate, samples, start), chans in groups.items():
            names = ", ".join(
                f"{c['signal']} [{c['unit']}]"
                + ("" if c["topic"] == layout.topic_for(c["signal"]) else f" from {c['topic']}")
                for c in chans
            )
            rows.append(
                [
                    esc(e.name),
                    esc(names),
                    num(rate),
                    num(samples, 12),
                    num(start),
                    num(chans[0]["duration_s"]),
                    num(sum(c["nan_samples"] for c in chans), 12),
                    num(sum(len(c["gaps"]) for c in chans), 6),
                ]
            )
    header = [
        "log",
        "signals [unit in the log]",
        "rate (Hz)",
        "samples",
        "start (s)",
        "duration (s)",
    ]
    return table([*header, "NaN samples", "gaps"], rows, (2, 3, 4, 5, 6, 7))


def _rate(e) -> float | None:
    from forcetune.report.gather import log_rate

    return log_rate(e.log)


def _check_rows(checks, u: PageUnits):
    """Limit checks as rows ``limit (unit), reaches, limit, margin, verdict``."""
    rows = []
    for c in checks:
        q = u.of_si(c.unit)
        rows.append(
            [
                esc(u.label(c.quantity, q)),
                num(c.value, 4, u.scale(q)),
                num(c.limit, 4, u.scale(q)),
                num(100 * c.margin, 3),
                verdict(c.ok),
            ]
        )
    return rows


def excitation_title(ms) -> str:
    """What an excitation is, in words: ``position multisine``, ``force multisine``, or a
    random record (one measured period of random phases and Rayleigh amplitudes: verify's
    band-limited random force)."""
    if ms.periods == 1 and ms.phase_method == "random":
        return f"random {ms.kind} record (one period of band-limited noise)"
    return f"{ms.kind} multisine"


def _excitation(d: ReportData, fig: Figures, u: PageUnits) -> str:
    from forcetune.report.figures import excitation_charts

    out = []
    for i, x in enumerate(d.excitations):
        ms = x.excitation
        q = u.signal(ms.signal_name)
        k, unit = u.scale(q), u.symbol(q)
        out.append(f"<h3>{esc(ms.id)}: {esc(excitation_title(ms))} ({esc(', '.join(x.logs))})</h3>")
        time, spectrum = excitation_charts(ms, u, f"excitation-{i}")
        out.append(fig(time, "Time signal (grey: the measured periods)."))
        out.append(fig(spectrum, "Amplitude spectrum of one measured period."))
        out.append(
            kv(
                [
                    ("signal", f"{esc(ms.signal_name)} ({esc(unit)})"),
                    (
                        "lines",
                        f"{ms.lines.size}, {num(ms.frequencies_hz[0])}-{num(ms.frequencies_hz[-1])} Hz,"
                        f" {esc(ms.grid)} grid, {num(ms.frequency_resolution_hz)} Hz spacing",
                    ),
                    (
                        "period (s)",
                        f"{num(ms.period_s)}; {ms.transient_periods} transient +"
                        f" {ms.periods} measured periods; {num(ms.duration_s)} s in all",
                    ),
                    (
                        "crest factor",
                        f"{num(ms.crest_factor)} (inter-sample {num(ms.crest_factor_intersample)})",
                    ),
                    (
                        u.label("peak, RMS", q),
                        f"{num(ms.peak, 4, k)} (inter-sample {num(ms.peak_intersample, 4, k)}),"
                        f" RMS {num(ms.rms, 4, k)}",
                    ),
                    ("phases", f"{esc(ms.phase_method)}, seed {esc(ms.seed)}"),
                ]
            )
        )
        header = ["limit (unit)", "signal reaches", "rig limit", "margin (%)", ""]
        rows = _check_rows(x.checks, u)
        if rows:
            out.append(
                f"<p>Limit margins against rig {esc(x.rig)} (continuous signal, 16x"
                " oversampled, fades included):</p>"
            )
            out.append(table(header, rows, (1, 2, 3)))
        recorded = []
        for name, r in (ms.limits or {}).items():
            if isinstance(r, dict) and "margin" in r:
                qq = u.of_si(r.get("unit"))
                recorded.append(
                    [
                        esc(u.label(name, qq)),
                        num(r.get("value"), 4, u.scale(qq)),
                        num(r.get("limit"), 4, u.scale(qq)),
                        num(100 * r["margin"], 3),
                    ]
                )
        if recorded:
            out.append("<p>Limit margins recorded when the file was designed:</p>")
            out.append(table(header[:4], recorded, (1, 2, 3)))
        if not rows and not recorded:
            out.append("<p class='note'>No rig limits known for this excitation.</p>")
    return "".join(out)


def _frf(d: ReportData, fig: Figures, u: PageUnits) -> str:
    from forcetune.report.figures import (
        compliance_chart,
        inner_loop_chart,
        measured_frf_chart,
        residual_chart,
        structure_chart,
    )

    out = []
    m = d.model
    if m is not None:
        origin = (
            f"from {esc(Path(d.model_file.path).name)}"
            if d.model_file
            else "identified by the report from the position-mode logs (no --model given)"
        )
        out.append(
            f"<p>Model {origin}. Measured lines with 2-sigma bands; coherence per line;"
            " log-frequency axes, magnitude in dB (switch to linear above each figure).</p>"
        )
        il = m.inner_loop
        out.append(
            table(
                ["parameter (unit)", "value ± std", "95 % half-width"],
                _parameter_rows(m, u, with_ci=True),
                (1, 2),
            )
        )
        fits = [[f"pure delay (its delay: the {dn.PHASE_SLOPE_FIT.name})", il]]
        if m.inner_loop_dynamic is not None:
            fits.append([f"delay-rational (its delay: the {dn.TRANSPORT.name})",
                         m.inner_loop_dynamic])  # fmt: skip
        out.append("<h3>Inner-loop models</h3>")
        out.append(
            table(
                [
                    "model",
                    u.label("delay", "delay"),
                    "RMS residual (%)",
                    "max |mag| error (%)",
                    "max phase error (deg)",
                ],
                [
                    [
                        name,
                        num(f.tau_s, 5, u.scale("delay")),
                        num(100 * f.residual, 3),
                        num(100 * f.max_magnitude_error, 3),
                        num(f.max_phase_error_deg, 3),
                    ]
                    for name, f in fits
                ],
                (1, 2, 3, 4),
            )
        )
        valid = m.pure_delay_valid_to_hz
        out.append(
            f"<p>A pure delay describes x_p/x_cmd to 1 %/1 deg up to"
            f" {'no line' if valid is None else num(valid) + ' Hz'}.</p>"
        )
        q = m.quality or {}
        coh, chi2, res = q.get("coherence") or {}, q.get("chi2") or {}, q.get("residuals") or {}
        qrows = [
            [
                esc(k.replace("_", " ")),
                num(coh.get(k, {}).get("min")),
                num(coh.get(k, {}).get("mean")),
                f"{coh.get(k, {}).get('lines_below', '-')} of {coh.get(k, {}).get('lines', '-')}",
                num(chi2.get(k), 3),
                num(100 * res[k], 3) if k in res else "-",
            ]
            for k in ("inner_loop", "structure", "compliance")
        ]
        out.append("<h3>Fit quality</h3>")
        out.append(
            table(
                [
                    "relation",
                    "coherence min",
                    "coherence mean",
                    "lines below 0.9",
                    "chi2",
                    "RMS residual (%)",
                ],
                qrows,
                (1, 2, 4, 5),
            )
        )
        makers = [
            (
                "inner_loop",
                lambda: inner_loop_chart(m),
                "Inner loop x_p/x_cmd: measured, the pure delay and the delay-rational model;"
                " the phase error is the phase with the phase-slope fit delay's phase removed.",
            ),
            (
                "structure",
                lambda: structure_chart(m, u),
                "Structure x_st/f: measured and the fitted mass-spring-damper.",
            ),
            (
                "compliance",
                lambda: compliance_chart(m, u),
                "Added compliance f/(x_p - x_st) relative to the fitted k_lc.",
            ),
        ]
        for key, make, caption in makers:
            if key in m.frf:
                out.append(fig(make(), caption))
        chart = residual_chart(m) if m.frf else None
        if chart is not None:
            out.append(
                fig(
                    chart,
                    "Relative residual |H_measured/H_model - 1| of each model; grey: the"
                    " 2-sigma noise of the measurement.",
                )
            )
    elif d.frfs:
        out.append(
            "<p>No model: the FRFs measured from each log (period-averaged spectra,"
            " noise from the period scatter).</p>"
        )
        titles = {"inner_loop": "inner loop", "structure": "structure", "compliance": "compliance"}
        for i, (log, rel, frf) in enumerate(d.frfs):
            chart = measured_frf_chart(frf, f"{log}: {titles[rel]}", f"frf-{i}", u)
            out.append(
                fig(chart, f"{esc(log)}: {esc(frf.output)}/{esc(frf.input)}, 2-sigma bands.")
            )
    return "".join(out)


def _distortion(d: ReportData, fig: Figures, u: PageUnits) -> str:
    from forcetune.report.figures import distortion_chart

    rows = d.distortion
    out = [
        "<p>Level of the non-excited (detection) lines of an odd or random-odd grid above"
        " the noise, relative to the RMS of the excited lines; '-' where not detected above"
        " the noise.</p>"
    ]
    out.append(
        table(
            [
                "log",
                "channel",
                "odd lines",
                "odd (dB)",
                "even lines",
                "even (dB)",
                "noise odd (dB)",
            ],
            [
                [
                    esc(r.get("log")),
                    esc(r.get("channel")),
                    num(r.get("odd_lines"), 6),
                    num(r.get("odd_db"), 3),
                    num(r.get("even_lines"), 6),
                    num(r.get("even_db"), 3),
                    num(20 * math.log10(r["odd_noise_relative"]), 3)
                    if r.get("odd_noise_relative")
                    else "-",
                ]
                for r in rows
            ],
            (2, 3, 4, 5, 6),
        )
    )
    for i, e in enumerate(d.all_logs):
        if not e.distortion or e.spectra is None:
            continue
        channel = "f" if e.is_force else "x_p"
        chart = distortion_chart(e.spectra, channel, u, f"distortion-{i}")
        out.append(fig(chart, f"{esc(e.name)}: {channel} at the excited and detection lines."))
    return "".join(out)


def _compensator(d: ReportData, u: PageUnits) -> str:
    from forcetune.report.gather import is_c2_one

    c = d.coefficients
    g_r, g_y = c.g_r, c.g_y
    delay = c.delay or {}
    zero = np.array([0.0])
    k_c = u.scale("compliance")
    design = (c.model or {}).get("design") or {}
    kind = C2_ONE + " (no compensation)" if is_c2_one(c) else str(design.get("form") or "compensator")
    if design.get("description"):
        kind += f": {design['description']}"
    rows = [
        ("law", esc(c.law)),
        ("format", esc(c.format)),
        ("kind", esc(kind)),
        ("sample rate (Hz)", num(c.sample_rate_hz)),
        (
            "G_r",
            f"{g_r.num.size} num / {g_r.den.size} den coefficients ({esc(g_r.unit)} in the file),"
            f" DC gain {num(g_r.frequency_response(zero, c.sample_rate_hz)[0].real, 4, k_c)}"
            f" {esc(u.symbol('compliance'))};"
            f" filter {'stable' if g_r.is_stable() else 'UNSTABLE'}",
        ),
        (
            "G_y",
            f"{g_y.num.size} num / {g_y.den.size} den coefficients ({esc(g_y.unit)}),"
            f" DC gain {num(g_y.frequency_response(zero, c.sample_rate_hz)[0].real)};"
            f" filter {'stable' if g_y.is_stable() else 'UNSTABLE'}",
        ),
    ]
    if c.g_f is not None:
        g_f = c.g_f
        rows.append(
            (
                "G_f (force feedback)",
                f"{g_f.num.size} num / {g_f.den.size} den coefficients ({esc(g_f.unit)}),"
                f" filter {'stable' if g_f.is_stable() else 'UNSTABLE'}",
            )
        )
    rows.append(
        ("fractional delay", f"{esc(delay.get('method'))}, order {esc(delay.get('order'))}")
    )
    for key, name in (("internal_delay_s", dn.INTERNAL), ("designed_delay_s", dn.DESIGNED)):
        if delay.get(key) is not None:
            value = num(float(delay[key]), 5, u.scale("delay"))
            rows.append((u.label(name.name, "delay"), value + _meaning(name)))
    eq = design.get("equaliser")
    if isinstance(eq, dict) and eq:
        parts = [f"order {esc(eq.get('order'))}"]
        if eq.get("rolloff_hz") is not None:
            parts.append(
                f"roll-off {num(eq.get('rolloff_hz'))} Hz (order {esc(eq.get('rolloff_order'))})"
            )
        for key in ("inverted_poles", "inverted_zeros", "mirrored_zeros"):
            if eq.get(key) is not None:
                parts.append(f"{key.replace('_', ' ')} {esc(eq.get(key))}")
        rows.append(("inner-loop equaliser", ", ".join(parts)))
    margins = design.get("margins")
    if isinstance(margins, dict) and margins:
        rows.append(
            (
                "least distance to -1",
                ", ".join(f"{esc(k)} {num(v, 3)}" for k, v in margins.items())
                + (
                    f"; drifted rigs use {num(design.get('robust_fraction'), 3)} of the robust spec"
                    if design.get("robust_fraction") is not None
                    else ""
                ),
            )
        )
    costs = design.get("costs")
    if isinstance(costs, dict) and costs:
        parts = []
        if costs.get("command_gain") is not None:
            parts.append(
                f"closed-loop |k_lc x_cmd / f_des| above the band up to {num(costs.get('command_gain'), 4)}"
                + (
                    f" at {num(costs.get('command_gain_hz'), 4)} Hz"
                    if costs.get("command_gain_hz")
                    else ""
                )
                + (
                    f", {num(costs.get('command_gain_band'), 4)} in the band"
                    if costs.get("command_gain_band")
                    else ""
                )
            )
        for key, label in (
            ("x_st_noise_gain", "noise gain from x_st"),
            ("f_noise_gain", "from the load cell (times k_lc)"),
            ("f_des_noise_gain", "from f_des"),
        ):
            if costs.get(key) is not None:
                parts.append(f"{label} {num(costs.get(key), 4)}")
        rows.append(("costs of the design", ", ".join(parts)))
    pred = design.get("predicted") or {}
    if pred:
        rows.append(
            (
                "predicted by tune",
                f"|f/f_des| {num(pred.get('magnitude_min'))} to"
                f" {num(pred.get('magnitude_max'))}, phase error {num(pred.get('phase_error_max_deg'), 3)} deg",
            )
        )
    return kv(rows)


def _force(d: ReportData, fig: Figures, u: PageUnits) -> str:
    from forcetune.report.figures import force_tracking_chart, perturbation_charts

    ft = d.force
    k_d = u.scale("delay")
    out = [
        f"<p>Spec: |f/f_des| within ±{num(100 * ft.spec.magnitude, 3)} % of 1 and phase"
        f" within ±{num(ft.spec.phase_deg, 3)} deg of the designed delay"
        + (
            f" tau_d = {num(ft.designed_delay_s, 5, k_d)} {u.symbol('delay')}"
            if ft.designed_delay_s is not None
            else " (each curve's own minimax phase delay: no designed delay known)"
        )
        + (f", over {num(ft.band_hz[0])}-{num(ft.band_hz[1])} Hz" if ft.band_hz else "")
        + f"; from {esc(ft.spec_source)}.</p>"
    ]
    out.append(
        fig(
            force_tracking_chart(ft),
            "Force tracking f/f_des: measured runs (2-sigma bands) and predictions from the"
            " model (dashed); the phase panel shows the designed delay's phase -w tau_d, the"
            " last panel the phase error against it.",
        )
    )
    rows = []
    for c in ft.curves:
        t = c.tracking
        rows.append(
            [
                esc(c.label),
                esc(c.kind),
                esc(method_name(c.compensation)),
                f"{num(t.band_hz[0])}-{num(t.band_hz[1])}",
                f"{num(t.magnitude_min)} ({num(t.magnitude_min_hz, 3)})",
                f"{num(t.magnitude_max)} ({num(t.magnitude_max_hz, 3)})",
                num(t.phase_error_max_deg, 3),
                num(t.designed_delay_s, 5, k_d),
                num(t.spec_ratio, 3),
                verdict(bool(t.spec_ratio <= 1.0)),
            ]
        )
    out.append(
        table(
            [
                "curve",
                "kind",
                "compensator",
                "band (Hz)",
                "|f/f_des| min (at Hz)",
                "|f/f_des| max (at Hz)",
                "phase error max (deg)",
                u.label("tau_d", "delay"),
                "share of the spec used",
                "spec",
            ],
            rows,
            (4, 5, 6, 7, 8),
        )
    )
    v = d.verify
    if v is not None:
        rows = []
        for label, r in (("tuned", v.compensated), (C2_ONE, v.baseline)):
            if r is None:
                continue
            rows.append(
                [
                    esc(label),
                    verdict(r.passed),
                    num(r.magnitude_min),
                    num(r.magnitude_max),
                    num(r.phase_error_max_deg, 3),
                ]
            )
        out.append(f"<h3>Verify result ({esc(Path(v.source).name)}): {verdict(v.passed)}</h3>")
        out.append(
            table(
                ["run", "pass", "|f/f_des| min", "|f/f_des| max", "phase error max (deg)"],
                rows,
                (2, 3, 4),
            )
        )
        p = v.perturb
        if p:
            pct = p.get("percentiles") or {}
            out.append(
                kv(
                    [
                        ("perturbed rigs", f"{esc(p.get('n'))} (seed {esc(p.get('seed'))})"),
                        (
                            "ranges",
                            esc(
                                ", ".join(
                                    f"{k}: {val}" for k, val in (p.get("ranges") or {}).items()
                                )
                            ),
                        ),
                        ("pass fraction", num(p.get("pass_fraction"), 3)),
                        (
                            "percentiles",
                            esc(", ".join(f"{k}: {num(val)}" for k, val in pct.items())),
                        ),
                    ]
                )
            )
            for chart in perturbation_charts(v):
                out.append(
                    fig(
                        chart,
                        "Share of the perturbed rigs whose worst-case error is at or below"
                        " each level; shaded: within the spec.",
                    )
                )
    return "".join(out)


def _time_histories(d: ReportData, fig: Figures, u: PageUnits) -> str:
    from forcetune.report.figures import time_history_budget, time_history_charts

    cap = time_history_budget(d.all_logs)
    out = [
        "<p>Every sample is in the page: long records are drawn through their min/max"
        " envelope of the visible window (every peak kept) and zooming in shows the samples"
        " themselves; the readout gives the sample nearest the cursor. Grey: the measured"
        " periods, red: limit events.</p>"
        if cap is None
        else f"<p>The logs hold more samples than the page carries: records longer than"
        f" {cap} samples are carried as the smallest and largest of every few samples (the"
        " title says how many; every peak kept), shorter ones and the zoom on the largest"
        " error with every sample. Grey: the measured periods, red: limit events.</p>"
    ]
    for i, e in enumerate(d.all_logs):
        for chart in time_history_charts(e, u, f"time-{i}", cap):
            out.append(fig(chart, esc(chart.title)))
    return "".join(out)


def _score_cells(s, u: PageUnits) -> list[str]:
    return [
        _pct(s.nrms_error_aligned),
        _pct(s.peak_error_aligned),
        num(s.delay_ms * 1e-3, 4, u.scale("delay")),
        _pct(s.nrms_error),
        _pct(s.peak_error),
    ]


SCORE_HEADER = ("J2 after J1 (%)", "J3 after J1 (%)", "J1 delay (ms)", "J2 raw (%)", "J3 raw (%)")


def _scores(d: ReportData, u: PageUnits) -> str:
    header = [h.replace("(ms)", f"({u.symbol('delay')})") for h in SCORE_HEADER]
    out = [f'<p class="scores-note">{esc(SCORES_NOTE)}</p>']
    # Methods side by side: the verify file's figures where given, else a log's.
    methods = {m: _best_score([s for s in d.scores if s.method == m]) for m in
               dict.fromkeys(s.method for s in d.scores)}  # fmt: skip
    order = sorted(methods, key=lambda m: (m != "tuned", m != C2_ONE, m))
    if methods:
        cols = [_score_cells(methods[m], u) for m in order]
        rows = [[esc(h), *(c[i] for c in cols)] for i, h in enumerate(header)]
        rows.append(["from", *(esc(f"{methods[m].source}: {methods[m].run}") for m in order)])
        out.append(table(["", *order], rows, tuple(range(1, len(order) + 1))))
    rows = [
        [esc(s.run), esc(s.method), esc(s.source), *_score_cells(s, u), esc(s.window)]
        for s in d.scores
    ]
    out.append("<h3>Every run</h3>")
    out.append(table(["run", "compensator", "from", *header, "samples"], rows, (3, 4, 5, 6, 7)))
    return "".join(out)


#: The RTHS benchmark's criteria as the hybrid section's table shows them.
HYBRID_NOTE = (
    "J1-J3 (Silva et al. 2020): the applied force f against the commanded f_des (delay, RMS"
    " and peak, the designed delay in J2 and J3); J4 onwards: each storey's displacement"
    " against the reference, the whole structure solved numerically (normalised RMS, then"
    " peak). The coupling error compares f with the force the numerical substructure"
    " needed at that instant: what delay compensation removes."
)


def _hybrid_rows(scores: dict) -> list[list[str]]:
    refs = list(scores)
    first = scores[refs[0]]
    rows = [
        ["J1 tracking delay (ms)", *(num(scores[r]["J"]["J1"], 4) for r in refs)],
        ["J2 f vs f_des, RMS (%)", *(_pct(scores[r]["J"]["J2"]) for r in refs)],
        ["J3 f vs f_des, peak (%)", *(_pct(scores[r]["J"]["J3"]) for r in refs)],
        ["J2 after J1 (%)", *(_pct(scores[r]["J2_aligned"]) for r in refs)],
        ["coupling error f vs f_int, RMS (%)",
         *(_pct(scores[r]["coupling_rms_error"]) for r in refs)],
    ]  # fmt: skip
    storey = []
    for j, st in enumerate(first["storeys"]):
        for kind, key in (("RMS", "rms"), ("peak", "peak")):
            name = st[f"{key}_index"]
            cells = [_pct(scores[r]["storeys"][j][f"{key}_error"]) for r in refs]
            storey.append((int(name[1:]), [esc(f"{name} {st['label']}, {kind} (%)"), *cells]))
    return rows + [r for _, r in sorted(storey)]


def _hybrid_verdict(h) -> str:
    """One line on the first screen: the hybrid test's storeys against the reference."""
    scores = h.scores
    ref = "identified" if "identified" in scores else next(iter(scores))
    sc = scores[ref]
    rms = max(st["rms_error"] for st in sc["storeys"])
    peak = max(st["peak_error"] for st in sc["storeys"])
    run = h.summary.get("run") or {}
    stopped = bool(run.get("stopped"))
    text = (
        f"Hybrid test of {esc(h.summary.get('substructure', {}).get('name'))}: storey"
        f" displacements within {_pct(rms)} % RMS and {_pct(peak)} % peak of the reference"
        f" (physical storey as {ref}); J1 {num(sc['J']['J1'], 4)} ms."
    )
    if stopped:
        text += f" Stopped by the interlock: {esc(run.get('interlock'))}"
    return f'<div class="verdict {"bad" if stopped else "ok"}">{text}</div>'


def _hybrid(d: ReportData, fig: Figures, u: PageUnits) -> str:
    from forcetune.report.figures import hybrid_charts

    h = d.hybrid
    s = h.summary
    sub = s.get("substructure", {})
    rows = [
        ("numerical substructure", esc(f"{sub.get('name')}: {sub.get('dofs')} DOFs"
                                       f" ({', '.join(sub.get('labels', []))}), interface"
                                       f" {sub.get('interface_label')}, {sub.get('damping_model')}")),
        ("log", esc(h.log_path.name)),
    ]  # fmt: skip
    rec = s.get("record")
    if rec:
        rows.append(("record", esc(f"{rec.get('file')} x {rec.get('scale'):.4g}, PGA"
                                   f" {rec.get('peak_g'):.3g} g, {rec.get('duration_s'):.4g} s")))  # fmt: skip
    comp = s.get("compensation")
    if comp:
        rows.append(("delay compensation", esc(comp.get("description"))))
    run = s.get("run")
    if run:
        state = "stopped by the interlock: " + str(run["interlock"]) if run["stopped"] else "ran to the end"
        rows.append(("run", esc(f"{run['duration_s']:.4g} s on {run['rig']} ({run['model']}),"
                                f" {run['realtime_factor']:.0f}x real time; {state}")))  # fmt: skip
    st = s.get("stability")
    if st:
        crit = st.get("critical_added_delay_s")
        corners = st.get("corners") or []
        bad = sum(1 for c in corners if not c["stable"] and c.get("rig_stable", True))
        left = sum(1 for c in corners if not c.get("rig_stable", True))
        drift = "stable at every corner" if not bad else f"UNSTABLE at {bad} of {len(corners)} corners"
        if left:
            drift += f" ({left} left out: the rig's own position loop is unstable there)"
        rows.append(("coupled loop (identified models)", esc(
            f"{'stable' if st['stable'] else 'UNSTABLE'}, largest pole |z| ="
            f" {st['max_pole_radius']:.6f}; critical added delay"
            f" {'-' if crit is None else f'{1e3 * crit:.3g} ms'}; least distance to -1"
            f" {st['stability_margin']:.3g} at {st['stability_margin_hz']:.3g} Hz; drift ranges:"
            f" {drift}")))  # fmt: skip
        modes = ", ".join(
            f"{f:.3g} Hz: {100 * a:.2f} % -> {100 * b:.2f} %"
            for f, a, b in zip(st["modes_hz"], st["structure_damping"], st["coupled_damping"],
                               strict=True)
        )
        rows.append(("modes: damping of the structure -> of the coupled loop", esc(modes)))
    if s.get("replayed") is not None:
        rows.append(("numerical DOFs", esc("replayed through the integrator" if s["replayed"]
                                            else "as logged")))  # fmt: skip
    out = [kv(rows), f'<p class="scores-note">{esc(HYBRID_NOTE)}</p>']
    refs = list(h.scores)
    out.append(table(["", *(f"vs {r}" for r in refs)], _hybrid_rows(h.scores),
                     tuple(range(1, len(refs) + 1))))  # fmt: skip
    for chart in hybrid_charts(h, u, "hybrid"):
        out.append(fig(chart, esc(chart.title)))
    for note in h.notes:
        out.append(f'<p class="note">{esc(note)}</p>')
    return "".join(out)


def _events(d: ReportData, u: PageUnits) -> str:
    out = []
    ev = []
    for e in d.all_logs:
        for x in e.summary.get("events", []):
            q = u.signal(x["signal"]) if x.get("signal") else "ratio"
            k = u.scale(q)
            ev.append(
                [
                    esc(e.name),
                    num(x["t_s"], 5),
                    esc(x["kind"]),
                    esc(x["signal"]),
                    num(x["value"], 4, k),
                    num(x["limit"], 4, k),
                    esc(u.symbol(q)),
                    esc(x["message"]),
                ]
            )
    out.append("<h3>Limit events</h3>")
    for e in d.all_logs:
        if e.log.events:
            kinds = Counter(x.kind for x in e.log.events)
            out.append(
                f"<p>{esc(e.name)}: {len(e.log.events)} event(s): "
                + esc(", ".join(f"{k} {n}" for k, n in kinds.most_common()))
                + "</p>"
            )
    out.append(
        table(
            [
                "log",
                "t (s)",
                "kind",
                "signal",
                "value",
                "limit",
                "unit of value and limit",
                "message (the log's own units)",
            ],
            ev,
            (1, 4, 5),
        )
        if ev
        else "<p>No limit events recorded.</p>"
    )
    quantities = [
        q
        for q in ("stroke", "force", "valve")
        if any(c.quantity == q for e in d.all_logs for c in e.peaks)
    ]
    peaks = []
    for e in d.all_logs:
        if not e.peaks:
            continue
        by = {c.quantity: c for c in e.peaks}
        row = [esc(e.name)]
        for q in quantities:
            c = by.get(q)
            if c is None:
                row.append("-")
                continue
            k = u.scale(u.of_si(c.unit))
            row.append(
                f"{num(c.value, 4, k)} / {num(c.limit, 4, k)}: margin"
                f" {num(100 * c.margin, 3)} % {verdict(c.ok)}"
            )
        peaks.append(row)
    if peaks:
        out.append("<h3>Measured peaks against the rig's limits (peak / limit)</h3>")
        header = []
        for q in quantities:
            unit = next(c.unit for e in d.all_logs for c in e.peaks if c.quantity == q)
            header.append(u.label(f"|{_PEAK_SIGNAL[q]}| vs {q}", u.of_si(unit)))
        out.append(table(["log", *header], peaks))
    gaps = [
        [
            esc(e.name),
            esc(g["signal"]),
            esc(g["kind"]),
            num(g["t_s"], 5),
            num(g["samples"], 9),
            esc(g["message"]),
        ]
        for e in d.all_logs
        for g in e.summary.get("gaps", [])
    ]
    if gaps:
        out.append("<h3>Gaps and discontinuities</h3>")
        out.append(table(["log", "signal", "kind", "t (s)", "samples", "message"], gaps, (3, 4)))
    out.append(f"<h3>Warnings ({len(d.warnings)})</h3>")
    if d.warnings:
        items = "".join(
            f'<li><span class="src">{esc(w.source)}:</span> {esc(w.message)}</li>'
            for w in d.warnings
        )
        out.append(f'<ul class="warnings">{items}</ul>')
    else:
        out.append("<p>No warnings.</p>")
    return "".join(out)


def present_sections(d: ReportData) -> list[str]:
    """Ids of the sections a report of ``d`` holds (each only when its data is there)."""
    have = {
        "summary": True,
        "provenance": True,
        "excitation": bool(d.excitations),
        "frf": d.model is not None or bool(d.frfs),
        "distortion": bool(d.distortion),
        "compensator": d.coefficients is not None,
        "force-tracking": d.force is not None,
        "time-histories": bool(d.all_logs),
        "scores": bool(d.scores),
        "hybrid": getattr(d, "hybrid", None) is not None,
        "events": True,
    }
    return [k for k in SECTIONS if have[k]]


def section(key: str, d: ReportData, fig: Figures, units: PageUnits) -> str:
    """The HTML body of section ``key`` (its heading aside)."""
    with_figures = {
        "excitation": _excitation,
        "frf": _frf,
        "distortion": _distortion,
        "force-tracking": _force,
        "time-histories": _time_histories,
        "hybrid": _hybrid,
    }
    plain: dict[str, Callable[[ReportData, PageUnits], str]] = {
        "summary": _summary,
        "provenance": _provenance,
        "compensator": _compensator,
        "scores": _scores,
        "events": _events,
    }
    if key in with_figures:
        return with_figures[key](d, fig, units)
    return plain[key](d, units)
