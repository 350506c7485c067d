"""The sections of the report: each a function of the gathered data giving its HTML.

:data:`SECTIONS` lists them in order; :func:`present_sections` says which a report holds
(each only when its data is there) and :func:`section` renders one.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Callable
from pathlib import Path

import numpy as np

from forcetune.report.gather import C2_ONE, ReportData
from forcetune.report.markup import Figures, esc, kv, num, pm, table, verdict

SECTIONS = {
    "summary": "Summary",
    "provenance": "Run metadata and provenance",
    "excitation": "Excitation",
    "frf": "Frequency responses and fitted models",
    "distortion": "Nonlinear distortion",
    "compensator": "Compensator",
    "force-tracking": "Force tracking",
    "time-histories": "Time histories",
    "scores": "Tracking scores J1-J3",
    "events": "Limit events and warnings",
}

_PEAK_SIGNAL = {"stroke": "x_p", "force": "f", "valve": "u"}


def _summary(d: ReportData) -> str:
    out = []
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
    rows = [
        ("logs", esc(", ".join(f"{e.name} ({e.mode or '?'})" for e in d.logs)) or "-"),
    ]
    if d.verify_logs:
        rows.append(("verify logs", esc(", ".join(e.name for e in d.verify_logs))))
    rigs = sorted({e.log.metadata.get("rig") for e in d.all_logs if e.log.metadata.get("rig")})
    rows.append(("rig", esc(", ".join(rigs)) or "-"))
    m = d.model
    if m is not None:
        sd = m.structure.std
        origin = "--model" if d.model_origin == "file" else "identified by the report from the logs"
        rows += [
            ("model", esc(origin)),
            (
                "inner-loop delay tau",
                pm(m.inner_loop.tau_s, m.inner_loop.tau_std_s, 5, 1e3) + " ms",
            ),
            ("m_st", pm(m.structure.m_st, sd["m_st"]) + " kg"),
            ("c_st", pm(m.structure.c_st, sd["c_st"]) + " N s/m"),
            ("k_st", pm(m.structure.k_st, sd["k_st"]) + " N/m"),
            (
                "f_n, zeta",
                f"{pm(m.structure.f_n_hz, sd['f_n_hz'])} Hz, {pm(m.structure.zeta, sd['zeta'], 4)}",
            ),
            ("k_lc", pm(m.compliance.k_lc, m.compliance.k_lc_std) + " N/m"),
        ]
    # J1-J3 of the compensated runs: the verify file's if given, else each force log's.
    from_verify = [s for s in d.scores if s.source == "verify file"]
    for s in from_verify or d.scores:
        if s.compensation != C2_ONE:
            rows.append(
                (
                    f"J1 / J2 / J3 ({s.run})",
                    f"{num(s.delay_ms)} ms / {num(s.nrms_error)} / {num(s.peak_error)}",
                )
            )
    n_events = sum(len(e.log.events) for e in d.all_logs)
    rows += [("limit events", str(n_events)), ("warnings", str(len(d.warnings)))]
    out.append(kv(rows))
    return "".join(out)


def _provenance(d: ReportData) -> str:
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
    out.append("<h3>Files</h3>" + table(["role", "file", "SHA-256", "bytes"], files, (3,)))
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
                esc(x.get("mode")),
                esc(x.get("excitation_id")),
                num(x.get("periods_used"), 6),
                "yes" if x.get("sha256") in have else "no",
            ]
            for x in prov.get("logs", [])
        ]
        title = "Model" if d.model_origin == "file" else "Model (identified by the report)"
        out.append(f"<h3>{title}</h3>")
        out.append(
            kv(
                [
                    ("rig", esc(prov.get("rig"))),
                    (
                        "band",
                        f"{num((prov.get('band_hz') or [None])[0])}-{num((prov.get('band_hz') or [None, None])[1])} Hz",
                    ),
                    ("sample rate", f"{num(prov.get('sample_rate_hz'))} Hz"),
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
                    ("sample rate", f"{num(c.sample_rate_hz)} Hz"),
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
                    ("sample rate", f"{num(v.sample_rate_hz)} Hz"),
                    ("created", esc(v.created)),
                    ("toolkit version", esc(v.toolkit_version)),
                ]
            )
        )
    return "".join(out)


def _log_table(entries) -> str:
    """Metadata of every log side by side: one row per field, one column per log."""
    fields: list[tuple[str, Callable]] = [
        ("mode", lambda e: esc(e.mode)),
        ("rig", lambda e: esc(e.log.metadata.get("rig"))),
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
    header = ["log", "signals [unit]", "rate (Hz)", "samples", "start (s)", "duration (s)"]
    return table([*header, "NaN", "gaps"], rows, (2, 3, 4, 5, 6, 7))


def _rate(e) -> float | None:
    from forcetune.report.gather import log_rate

    return log_rate(e.log)


def _excitation(d: ReportData, fig: Figures) -> str:
    from forcetune.excitation import plot_excitation

    out = []
    for i, x in enumerate(d.excitations):
        ms = x.excitation
        out.append(f"<h3>{esc(ms.id)}: {esc(ms.kind)} multisine ({esc(', '.join(x.logs))})</h3>")
        out.append(
            fig(
                lambda ms=ms: plot_excitation(ms),
                "Time signal (dashed: measured"
                " periods) and the amplitude spectrum of one measured period.",
                f"excitation-{i}",
            )
        )
        out.append(
            kv(
                [
                    ("signal", f"{esc(ms.signal_name)} ({esc(ms.unit)})"),
                    (
                        "lines",
                        f"{ms.lines.size}, {num(ms.frequencies_hz[0])}-{num(ms.frequencies_hz[-1])} Hz,"
                        f" {esc(ms.grid)} grid, {num(ms.frequency_resolution_hz)} Hz spacing",
                    ),
                    (
                        "period",
                        f"{num(ms.period_s)} s; {ms.transient_periods} transient +"
                        f" {ms.periods} measured periods; {num(ms.duration_s)} s in all",
                    ),
                    (
                        "crest factor",
                        f"{num(ms.crest_factor)} (inter-sample {num(ms.crest_factor_intersample)})",
                    ),
                    (
                        "peak, RMS",
                        f"{num(ms.peak)} {esc(ms.unit)} (inter-sample {num(ms.peak_intersample)}),"
                        f" RMS {num(ms.rms)} {esc(ms.unit)}",
                    ),
                    ("phases", f"{esc(ms.phase_method)}, seed {esc(ms.seed)}"),
                ]
            )
        )
        rows = [
            [
                esc(c.quantity),
                f"{num(c.value)} {esc(c.unit)}",
                f"{num(c.limit)} {esc(c.unit)}",
                f"{num(100 * c.margin, 3)} %",
                verdict(c.ok),
            ]
            for c in x.checks
        ]
        if rows:
            out.append(
                f"<p>Limit margins against rig {esc(x.rig)} (continuous signal, 16x"
                " oversampled, fades included):</p>"
            )
            out.append(
                table(["limit", "signal reaches", "rig limit", "margin", ""], rows, (1, 2, 3))
            )
        recorded = [
            [
                esc(q),
                f"{num(r.get('value'))} {esc(r.get('unit'))}",
                f"{num(r.get('limit'))} {esc(r.get('unit'))}",
                f"{num(100 * r['margin'], 3)} %",
            ]
            for q, r in (ms.limits or {}).items()
            if isinstance(r, dict) and "margin" in r
        ]
        if recorded:
            out.append("<p>Limit margins recorded when the file was designed:</p>")
            out.append(table(["limit", "signal reaches", "limit", "margin"], recorded, (1, 2, 3)))
        if not rows and not recorded:
            out.append("<p class='note'>No rig limits known for this excitation.</p>")
    return "".join(out)


def _frf(d: ReportData, fig: Figures) -> str:
    from forcetune.sysid.plot import (
        plot_compliance,
        plot_frf,
        plot_inner_loop,
        plot_residuals,
        plot_structure,
    )

    out = []
    m = d.model
    if m is not None:
        origin = (
            f"from {esc(Path(d.model_file.path).name)}"
            if d.model_file
            else "identified by the report from the position-mode logs (no --model given)"
        )
        out.append(f"<p>Model {origin}. Measured lines with 2-sigma bands; coherence per line.</p>")
        il, st, co = m.inner_loop, m.structure, m.compliance
        sd = st.std
        rows = [
            [
                "tau (pure delay)",
                pm(il.tau_s, il.tau_std_s, 5, 1e3) + " ms",
                num(1.96e3 * il.tau_std_s, 3) + " ms",
            ],
            ["inner-loop gain", pm(il.gain, il.gain_std, 5), num(1.96 * il.gain_std, 3)],
            ["m_st", pm(st.m_st, sd["m_st"]) + " kg", num(1.96 * sd["m_st"], 3) + " kg"],
            ["c_st", pm(st.c_st, sd["c_st"]) + " N s/m", num(1.96 * sd["c_st"], 3) + " N s/m"],
            ["k_st", pm(st.k_st, sd["k_st"]) + " N/m", num(1.96 * sd["k_st"], 3) + " N/m"],
            ["f_n", pm(st.f_n_hz, sd["f_n_hz"]) + " Hz", num(1.96 * sd["f_n_hz"], 3) + " Hz"],
            ["zeta", pm(st.zeta, sd["zeta"], 4), num(1.96 * sd["zeta"], 3)],
            ["k_lc", pm(co.k_lc, co.k_lc_std) + " N/m", num(1.96 * co.k_lc_std, 3) + " N/m"],
        ]
        out.append(table(["parameter", "value ± std", "95 % half-width"], rows, (1, 2)))
        fits = [
            [
                "pure delay",
                num(1e3 * il.tau_s, 5) + " ms",
                num(100 * il.residual, 3) + " %",
                num(100 * il.max_magnitude_error, 3) + " %",
                num(il.max_phase_error_deg, 3) + " deg",
            ]
        ]
        dyn = m.inner_loop_dynamic
        if dyn is not None:
            fits.append(
                [
                    "delay-rational",
                    num(1e3 * dyn.tau_s, 5) + " ms",
                    num(100 * dyn.residual, 3) + " %",
                    num(100 * dyn.max_magnitude_error, 3) + " %",
                    num(dyn.max_phase_error_deg, 3) + " deg",
                ]
            )
        out.append("<h3>Inner-loop models</h3>")
        out.append(
            table(
                ["model", "delay", "RMS residual", "max |mag| error", "max phase error"],
                fits,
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
                num(100 * res[k], 3) + " %" if k in res else "-",
            ]
            for k in ("inner_loop", "structure", "compliance")
        ]
        out.append("<h3>Fit quality</h3>")
        out.append(
            table(
                ["relation", "coherence min", "mean", "lines below 0.9", "chi2", "RMS residual"],
                qrows,
                (1, 2, 4, 5),
            )
        )
        makers = [
            (
                "inner_loop",
                plot_inner_loop,
                "Inner loop x_p/x_cmd: measured, pure delay and delay-rational model (phase with the delay removed).",
            ),
            (
                "structure",
                plot_structure,
                "Structure x_st/f: measured and the fitted mass-spring-damper.",
            ),
            (
                "compliance",
                plot_compliance,
                "Added compliance f/(x_p - x_st) relative to the fitted k_lc.",
            ),
        ]
        for key, make, caption in makers:
            if key in m.frf:
                out.append(fig(lambda make=make: make(m, coherence=True), caption, f"frf-{key}"))
        if m.frf:
            out.append(
                fig(
                    lambda: plot_residuals(m),
                    "Relative residual |H_measured/H_model - 1| of"
                    " each model; shaded: 2-sigma noise of the measurement.",
                    "residuals",
                )
            )
    elif d.frfs:
        out.append(
            "<p>No model: the FRFs measured from each log (period-averaged spectra,"
            " noise from the period scatter).</p>"
        )
        titles = {"inner_loop": "inner loop", "structure": "structure", "compliance": "compliance"}
        for i, (log, rel, frf) in enumerate(d.frfs):
            out.append(
                fig(
                    lambda frf=frf, log=log, rel=rel: plot_frf(frf, f"{log}: {titles[rel]}"),
                    f"{esc(log)}: {esc(frf.output)}/{esc(frf.input)}, 2-sigma bands.",
                    f"frf-{i}",
                )
            )
    return "".join(out)


def _distortion(d: ReportData, fig: Figures) -> str:
    from forcetune.logs import SIGNALS
    from forcetune.sysid.plot import plot_distortion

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
        unit = SIGNALS[channel][0]
        out.append(
            fig(
                lambda e=e, c=channel, u=unit: plot_distortion(e.spectra, c, u),
                f"{esc(e.name)}: {channel} at the excited and detection lines.",
                f"distortion-{i}",
            )
        )
    return "".join(out)


def _compensator(d: ReportData) -> str:
    from forcetune.report.gather import is_c2_one

    c = d.coefficients
    g_r, g_y = c.g_r, c.g_y
    delay = c.delay or {}
    rows = [
        ("law", "x_cmd[k] = G_r(z) f_des[k] + G_y(z) x_st[k]"),
        (
            "kind",
            C2_ONE + " (no compensation)" if is_c2_one(c) else "Smith predictor / predictive form",
        ),
        ("sample rate", f"{num(c.sample_rate_hz)} Hz"),
        (
            "G_r",
            f"{g_r.num.size} num / {g_r.den.size} den coefficients, {esc(g_r.unit)},"
            f" DC gain {num(g_r.frequency_response(np.array([0.0]), c.sample_rate_hz)[0].real)};"
            f" filter {'stable' if g_r.is_stable() else 'UNSTABLE'}",
        ),
        (
            "G_y",
            f"{g_y.num.size} num / {g_y.den.size} den coefficients, {esc(g_y.unit)},"
            f" DC gain {num(g_y.frequency_response(np.array([0.0]), c.sample_rate_hz)[0].real)};"
            f" filter {'stable' if g_y.is_stable() else 'UNSTABLE'}",
        ),
        ("fractional delay", f"{esc(delay.get('method'))}, order {esc(delay.get('order'))}"),
    ]
    for key, label in (
        ("internal_delay_s", "internal delay"),
        ("designed_delay_s", "designed delay tau_d"),
    ):
        if delay.get(key) is not None:
            rows.append((label, f"{num(1e3 * float(delay[key]), 5)} ms"))
    design = (c.model or {}).get("design") or {}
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


def _force(d: ReportData, fig: Figures) -> str:
    from forcetune.report.figures import plot_force_tracking, plot_perturbation

    ft = d.force
    out = [
        f"<p>Spec: |f/f_des| within ±{num(100 * ft.spec.magnitude, 3)} % of 1 and phase"
        f" within ±{num(ft.spec.phase_deg, 3)} deg of the designed delay"
        + (
            f" tau_d = {num(1e3 * ft.designed_delay_s, 5)} ms"
            if ft.designed_delay_s is not None
            else " (each curve's own minimax phase delay: no designed delay known)"
        )
        + (f", over {num(ft.band_hz[0])}-{num(ft.band_hz[1])} Hz" if ft.band_hz else "")
        + f"; from {esc(ft.spec_source)}.</p>"
    ]
    out.append(
        fig(
            lambda: plot_force_tracking(ft),
            "Force tracking f/f_des: measured runs (2-sigma"
            " bands) and predictions from the model (dashed).",
            "force-tracking",
        )
    )
    rows = []
    for c in ft.curves:
        t = c.tracking
        rows.append(
            [
                esc(c.label),
                esc(c.kind),
                esc(c.compensation or "?"),
                f"{num(t.band_hz[0])}-{num(t.band_hz[1])}",
                f"{num(t.magnitude_min)} ({num(t.magnitude_min_hz, 3)} Hz)",
                f"{num(t.magnitude_max)} ({num(t.magnitude_max_hz, 3)} Hz)",
                num(t.phase_error_max_deg, 3),
                num(1e3 * t.designed_delay_s, 5),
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
                "|f/f_des| min",
                "max",
                "phase error max (deg)",
                "tau_d (ms)",
                "spec used",
                "spec",
            ],
            rows,
            (4, 5, 6, 7, 8),
        )
    )
    v = d.verify
    if v is not None:
        rows = []
        for label, r in (("compensated", v.compensated), (C2_ONE, v.baseline)):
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
            table(["run", "pass", "|f/f_des| min", "max", "phase error max (deg)"], rows, (2, 3, 4))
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
            if p.get("worst_magnitude_error") or p.get("worst_phase_error_deg"):
                out.append(
                    fig(
                        lambda: plot_perturbation(v),
                        "Worst-case tracking errors over the perturbed rigs, against the spec.",
                        "perturbation",
                    )
                )
    return "".join(out)


def _time_histories(d: ReportData, fig: Figures) -> str:
    from forcetune.report.figures import plot_time_history

    out = [
        "<p>Long records are drawn through their min/max envelope (every peak is kept);"
        " grey: the measured periods, red: limit events.</p>"
    ]
    for i, e in enumerate(d.all_logs):
        out.append(fig(lambda e=e: plot_time_history(e), esc(e.name), f"time-{i}"))
    return "".join(out)


def _scores(d: ReportData) -> str:
    rows = [
        [
            esc(s.run),
            esc(s.compensation or "?"),
            esc(s.source),
            num(s.delay_ms, 4),
            num(s.nrms_error, 4),
            num(s.peak_error, 4),
            esc(s.window),
        ]
        for s in d.scores
    ]
    return (
        "<p>J1: lag of f behind f_des maximising their cross-correlation; J2: RMS(f - f_des) /"
        " RMS(f_des); J3: max|f - f_des| / max|f_des| (sample by sample, delay not removed).</p>"
        + table(
            [
                "run",
                "compensator",
                "from",
                "J1 delay (ms)",
                "J2 nRMS error",
                "J3 peak error",
                "samples",
            ],
            rows,
            (3, 4, 5),
        )
    )


def _events(d: ReportData) -> str:
    out = []
    ev = [
        [
            esc(e.name),
            num(x["t_s"], 5),
            esc(x["kind"]),
            esc(x["signal"]),
            num(x["value"]),
            num(x["limit"]),
            esc(x["message"]),
        ]
        for e in d.all_logs
        for x in e.summary.get("events", [])
    ]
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
        table(["log", "t (s)", "kind", "signal", "value", "limit", "message"], ev, (1, 4, 5))
        if ev
        else "<p>No limit events recorded.</p>"
    )
    quantities = [q for q in ("stroke", "force", "valve") if any(
        c.quantity == q for e in d.all_logs for c in e.peaks)]  # fmt: skip
    peaks = []
    for e in d.all_logs:
        if not e.peaks:
            continue
        by = {c.quantity: c for c in e.peaks}
        row = [esc(e.name)]
        for q in quantities:
            c = by.get(q)
            row.append(
                "-"
                if c is None
                else f"{num(c.value)} / {num(c.limit)} {esc(c.unit)}: margin"
                f" {num(100 * c.margin, 3)} % {verdict(c.ok)}"
            )
        peaks.append(row)
    if peaks:
        out.append("<h3>Measured peaks against the rig's limits (peak / limit)</h3>")
        out.append(table(["log", *(f"|{_PEAK_SIGNAL[q]}| vs {q}" for q in quantities)], peaks))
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
        "events": True,
    }
    return [k for k in SECTIONS if have[k]]


def section(key: str, d: ReportData, fig: Figures) -> str:
    """The HTML body of section ``key`` (its heading aside)."""
    with_figures = {
        "excitation": _excitation,
        "frf": _frf,
        "distortion": _distortion,
        "force-tracking": _force,
        "time-histories": _time_histories,
    }
    plain: dict[str, Callable[[ReportData], str]] = {
        "summary": _summary,
        "provenance": _provenance,
        "compensator": _compensator,
        "scores": _scores,
        "events": _events,
    }
    if key in with_figures:
        return with_figures[key](d, fig)
    return plain[key](d)
