"""The campaign report: one self-contained HTML page of a whole test campaign.

Same rules as the run report (:mod:`forcetune.report.html`): offline, the scripts and the
stylesheet inline and allowed by hash, every figure an interactive chart (zoom, pan,
cursor readout, series toggles) and a static SVG for print.  Sections:

- summary: the campaign, its runs and compensators, and whether a re-tune is due (with
  the advice);
- drift flags: every change beyond its threshold, the run where it happened, its size
  with its standard deviation, the threshold and where it comes from, the next force run
  and those that ran while it stood;
- trends: ``f_n``, ``zeta``, ``k_st``, ``m_st``, ``k_lc`` and the inner-loop delay over the
  runs with 2-sigma bands, the reference (dashed) and its threshold band (shaded), flagged
  runs marked;
- force tracking: the compensator in force predicted on every identification run's model
  (fraction of its spec used, ``|f/f_des|`` extremes) next to what the force runs measured;
- runs: one row per run (kind, time, verdict, parameters, predicted and measured
  tracking, J1-J3, warnings), linking to the run's own report;
- compensators, and runs that could not be processed, with their reasons.

The x axis of every chart is the run's place in the campaign (1 = the earliest).
"""

from __future__ import annotations

import datetime as dt
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from forcetune import __version__
from forcetune.campaign.config import PARAMETERS
from forcetune.campaign.drift import TRACKING, DriftAnalysis
from forcetune.report.charts import COLOURS, GREY, SPEC, Chart, FrequencyAxis, Line, Panel, Region
from forcetune.report.html import page
from forcetune.report.markup import Figures, esc, kv, num, table

SECTIONS = {
    "summary": "Summary",
    "flags": "Drift flags and re-tune advice",
    "trends": "Trends of the identified rig",
    "tracking": "Force tracking: predicted and measured",
    "runs": "Runs",
    "compensators": "Compensators",
    "problems": "Runs not processed",
}

#: How each followed parameter is shown: (panel label, display unit, scale from SI).
DISPLAY = {
    "f_n": ("f_n", "Hz", 1.0),
    "zeta": ("zeta", "", 1.0),
    "k_st": ("k_st", "kN/m", 1e-3),
    "m_st": ("m_st", "kg", 1.0),
    "k_lc": ("k_lc", "kN/m", 1e-3),
    "tau_s": ("phase-slope fit delay", "ms", 1e3),
}


@dataclass(frozen=True)
class CampaignPage:
    """What the campaign report shows.

    Attributes
    ----------
    name : str
    directory : str
    rows : list of dict
        The campaign table (:mod:`forcetune.campaign.table`), in campaign order.
    drift : DriftAnalysis
    compensators : list of dict
        ``id``, ``file``, ``sha256``, ``time``, ``after_seq``, ``label``.
    executor : str
    created : str
    """

    name: str
    directory: str
    rows: list[dict[str, Any]]
    drift: DriftAnalysis
    compensators: list[dict[str, Any]] = field(default_factory=list)
    executor: str = ""
    created: str = ""


def _link(row: dict[str, Any]) -> str:
    run = esc(row["run"])
    return f'<a href="{esc(row["report"])}">{run}</a>' if row.get("report") else run


def _summary(p: CampaignPage) -> str:
    rows = p.rows
    kinds = [r["kind"] for r in rows if r["status"] == "ok"]
    first, last = (rows[0]["time_utc"], rows[-1]["time_utc"]) if rows else ("-", "-")
    pending = p.drift.pending
    if pending:
        box = (
            '<div class="verdict bad" data-verdict="re-tune"><b>Re-tune before the next force'
            f" run</b>: {len(pending)} change(s) stand against the compensator in force.<ul>"
            + "".join(f"<li>{esc(f.describe())}</li>" for f in pending)
            + "</ul></div>"
        )
    else:
        box = (
            '<div class="verdict ok" data-verdict="ok"><b>No re-tune due</b>: the last'
            " identified rig is within the thresholds and the compensator's predicted"
            " tracking within its spec.</div>"
        )
    check = p.drift.current_check
    if check is not None and check.predicted is not None:
        box += (
            f'<p class="note">The compensator in force for the next run,'
            f" {esc(p.drift.current)}, predicted on the latest identified run"
            f" ({esc(check.run.run_id)}): {check.predicted.spec_ratio:.3g} of its spec"
            f" (|f/f_des| {check.predicted.magnitude_min:.4f}-{check.predicted.magnitude_max:.4f},"
            f" phase error {check.predicted.phase_error_max_deg:.2f} deg).</p>"
        )
    failed = sum(1 for r in rows if r["status"] == "failed")
    facts = kv([
        ("campaign", esc(p.name)),
        ("directory", esc(p.directory)),
        ("runs", f"{len(rows)}: {kinds.count('identification')} identification,"
                 f" {kinds.count('force')} force, {failed} not processed"),
        ("from - to (UTC)", f"{esc(first)} - {esc(last)}"),
        ("compensators", esc(", ".join(c["id"] for c in p.compensators) or "none registered")),
        ("in force for the next run", esc(p.drift.current or "none")),
        ("drift flags", f"{len(p.drift.flags)} raised, {len(pending)} standing"),
    ])  # fmt: skip
    return box + facts


def _change_text(flag) -> str:
    c = flag.change
    if c is None:
        return f"{flag.predicted.spec_ratio:.3g} of the spec" if flag.predicted else "-"
    if c.threshold.relative:
        return f"{100 * c.change:+.3g} % ± {100 * c.change_std:.2g} %"
    return f"{1e3 * c.change:+.3g} ms ± {1e3 * c.change_std:.2g} ms"


def _threshold_text(flag) -> str:
    c = flag.change
    if c is None:
        return "spec (1)"
    if c.threshold.relative:
        return f"±{100 * c.threshold.value:.3g} %"
    return f"±{1e3 * c.threshold.value:.3g} ms"


def _flags(p: CampaignPage, by_run: dict[str, dict]) -> str:
    if not p.drift.flags:
        return '<p class="note">No change beyond its threshold in this campaign.</p>'
    out = []
    for f in p.drift.flags:
        row = by_run.get(f.run.run_id, {"run": f.run.run_id})
        what = "predicted tracking" if f.parameter == TRACKING else PARAMETERS[f.parameter][0]
        state = (
            '<span class="fail">standing</span>' if f.pending else f"cleared at {esc(f.cleared_at)}"
        )
        out.append([
            esc(what), _link(row), esc(row.get("time_utc", "")), esc(f.run.compensator or "-"),
            esc(_change_text(f)), esc(_threshold_text(f)), esc(f.basis),
            esc(f.next_force_run or "-"), esc(", ".join(f.stale_force_runs) or "-"), state,
        ])  # fmt: skip
    header = ["change of", "run", "time (UTC)", "compensator", "change (± std)", "threshold",
              "threshold from", "next force run", "force runs with the old compensator", "state"]  # fmt: skip
    note = (
        '<p class="note">A change is flagged at the first run where it exceeds its threshold'
        " by more than twice its standard deviation (the run's and the reference's"
        " uncertainty together), against the model the compensator in force was designed"
        " from. Every flag says: re-tune before the next force run.</p>"
    )
    return table(header, out) + note


def _numbers(rows: Sequence[dict], key: str, scale: float = 1.0) -> np.ndarray:
    return np.array(
        [np.nan if r.get(key) is None else float(r[key]) * scale for r in rows], dtype=float
    )


def _trend_panels(p: CampaignPage, ident: list[dict]) -> list[Panel]:
    points = {pt.run.run_id: pt for pt in p.drift.points}
    panels = []
    for name, (label, unit, scale) in DISPLAY.items():
        value, std, ref, thr = [], [], [], []
        for r in ident:
            pt = points.get(r["run"])
            c = None if pt is None else pt.changes.get(name)
            if c is None:
                value.append(np.nan), std.append(np.nan), ref.append(np.nan), thr.append(np.nan)
                continue
            value.append(c.value * scale)
            std.append(c.std * scale)
            ref.append(c.reference * scale)
            t = c.threshold.value * (abs(c.reference) if c.threshold.relative else 1.0)
            thr.append(t * scale)
        v, s, rf, th = (np.array(a, dtype=float) for a in (value, std, ref, thr))
        regions = tuple(_threshold_regions(_numbers(ident, "number"), rf, th))
        panels.append(
            Panel(
                label,
                unit,
                (
                    Line(f"{label} identified", v, COLOURS[0], "linepoints", v - 2 * s, v + 2 * s),
                    Line(f"{label} reference", rf, GREY, "dashed"),
                ),
                regions=regions,
            )
        )
    return panels


def _threshold_regions(x: np.ndarray, ref: np.ndarray, thr: np.ndarray) -> list[Region]:
    """One shaded band per stretch of runs with the same reference and threshold."""
    out = []
    i = 0
    while i < x.size:
        if not (np.isfinite(ref[i]) and np.isfinite(thr[i])):
            i += 1
            continue
        j = i
        while j + 1 < x.size and ref[j + 1] == ref[i] and thr[j + 1] == thr[i]:
            j += 1
        out.append(Region(float(x[i]) - 0.5, float(x[j]) + 0.5, ref[i] - thr[i], ref[i] + thr[i],
                          "reference ± threshold", SPEC))  # fmt: skip
        i = j + 1
    return out


def _trends(p: CampaignPage, fig: Figures, ident: list[dict]) -> str:
    if len(ident) < 2 or not p.drift.points:
        return (
            f'<p class="note">{len(ident)} identification run(s) analysed: a trend needs two'
            " (their values are in the runs' table).</p>"
        )
    x = _numbers(ident, "number")
    marks = tuple(float(f.run.number) for f in p.drift.flags if f.parameter != TRACKING)
    panels = _trend_panels(p, ident)
    charts = [
        Chart("trend-structure", "The structure: natural frequency, damping, stiffness, mass",
              FrequencyAxis(x, log=False, label="run"), tuple(panels[:4]), marks=marks),
        Chart("trend-loop", "The added compliance and the inner loop's delay",
              FrequencyAxis(x, log=False, label="run"), tuple(panels[4:]), marks=marks),
    ]  # fmt: skip
    caption = (
        "Each identification run's value with its 2-sigma band, the reference it is"
        " compared with (dashed) and the threshold around it (shaded); red lines mark"
        " flagged runs."
    )
    return "".join(fig(c, caption) for c in charts)


def _tracking(p: CampaignPage, fig: Figures) -> str:
    rows = [r for r in p.rows if r["status"] == "ok"]
    pred = _numbers(rows, "predicted_spec_ratio")
    meas = _numbers(rows, "measured_spec_ratio")
    if len(rows) < 2 or not (np.isfinite(pred).any() or np.isfinite(meas).any()):
        return '<p class="note">No compensator registered, or nothing to predict it on yet.</p>'
    x = _numbers(rows, "number")
    ident = np.array([r["kind"] == "identification" for r in rows])
    force = ~ident
    panels = (
        Panel(
            "fraction of the spec used",
            "",
            (
                Line("predicted on the identified model", np.where(ident, pred, np.nan), COLOURS[0], "linepoints"),
                Line("measured in a force run", np.where(force, meas, np.nan), COLOURS[3], "points"),
                Line("predicted for a force run", np.where(force, pred, np.nan), COLOURS[1], "points"),
            ),
            regions=(Region(None, None, 0.0, 1.0, "within the spec", SPEC),),
        ),
        Panel(
            "|f / f_des| extremes",
            "",
            (
                Line("predicted min", _numbers(rows, "predicted_magnitude_min"), COLOURS[0], "dashed"),
                Line("predicted max", _numbers(rows, "predicted_magnitude_max"), COLOURS[0]),
                Line("measured min", _numbers(rows, "measured_magnitude_min"), COLOURS[3], "points"),
                Line("measured max", _numbers(rows, "measured_magnitude_max"), COLOURS[3], "points"),
            ),
        ),
    )  # fmt: skip
    marks = tuple(float(f.run.number) for f in p.drift.flags if f.parameter == TRACKING)
    chart = Chart("tracking", "The compensator in force: predicted and measured tracking",
                  FrequencyAxis(x, log=False, label="run"), panels, marks=marks)  # fmt: skip
    caption = (
        "The compensator in force for each run, predicted from that run's identified model"
        " (its measured inner-loop FRF, structure and k_lc) and, for a force run, from the"
        " last identification run before it; at most 1 is within the spec it was designed"
        " for. Force runs' measured values are f/f_des of their multisine."
    )
    return fig(chart, caption)


def _pct(v: Any) -> str:
    return "-" if v is None else num(100 * float(v), 3)


def _runs(p: CampaignPage) -> str:
    out = []
    for r in p.rows:
        verdict = r.get("verdict") or "-"
        cls = {"pass": "pass", "fail": "fail", "flagged": "fail", "failed": "fail"}.get(verdict)
        verdict_html = f'<span class="{cls}">{esc(verdict)}</span>' if cls else esc(verdict)
        warnings = r.get("warnings") or 0
        wtext = esc(r.get("warning_text") or r.get("reason") or "")
        when = r["time_utc"][:16].replace("T", " ")
        out.append([
            str(r["number"]), _link(r), esc(r["kind"]), esc(when), verdict_html,
            num(r.get("f_n_hz"), 5), num(r.get("zeta"), 4), num(r.get("tau_s"), 4, 1e3),
            num(r.get("predicted_spec_ratio"), 3), num(r.get("measured_spec_ratio"), 3),
            num(r.get("j1_delay_s"), 3, 1e3), _pct(r.get("j2_nrms_error")),
            _pct(r.get("j3_peak_error")), _pct(r.get("j2_nrms_error_aligned")),
            esc(r.get("flagged") or ""),
            f'<span title="{wtext}">{warnings}</span>' if warnings else "0",
        ])  # fmt: skip
    header = ["#", "run", "kind", "time (UTC)", "verdict", "f_n (Hz)", "zeta", "delay (ms)",
              "predicted (of spec)", "measured (of spec)", "J1 (ms)", "J2 (%)", "J3 (%)",
              "J2 after J1 (%)", "flagged", "warnings"]  # fmt: skip
    note = (
        '<p class="note">Each run links to its own report (hover over a warning count for'
        " the warnings). The table, with every parameter and its standard deviation, is"
        " <code>results.csv</code> in the campaign directory (load it with"
        " <code>pandas.read_csv</code>).</p>"
    )
    return table(header, out, numeric=(0, 5, 6, 7, 8, 9, 10, 11, 12, 13, 15)) + note


def _compensators(p: CampaignPage) -> str:
    if not p.compensators:
        return '<p class="note">None registered: force runs are judged with the coefficient file their log carries.</p>'
    out = [
        [esc(c["id"]), esc(c["file"]), f'<span class="hash">{esc(c["sha256"])}</span>',
         esc(f"from {c['time']}" if c.get("time") else f"after the first {c['after_seq']} run(s) registered"),
         esc(c.get("label") or ""),
         esc(p.drift.references[c["id"]].label if c["id"] in p.drift.references else "-")]
        for c in p.compensators
    ]  # fmt: skip
    return table(["id", "file", "SHA-256", "in force", "label", "runs compared with"], out)


def _problems(p: CampaignPage) -> str:
    rows = [[_link(r), esc(r["log"]), esc(r.get("reason") or "not processed yet")]
            for r in p.rows if r["status"] != "ok"]  # fmt: skip
    notes = "".join(f"<li>{esc(n)}</li>" for n in p.drift.notes)
    return table(["run", "log", "why"], rows) + (
        f'<ul class="warnings">{notes}</ul>' if notes else ""
    )


def render_campaign(p: CampaignPage) -> tuple[str, dict[str, Any]]:
    """The campaign report's HTML text, and facts about it (``sections``, ``figures``,
    ``charts``)."""
    fig = Figures()
    by_run = {r["run"]: r for r in p.rows}
    ident = [r for r in p.rows if r["status"] == "ok" and r["kind"] == "identification"]
    sections = [
        ("summary", _summary(p)),
        ("flags", _flags(p, by_run)),
        ("trends", _trends(p, fig, ident)),
        ("tracking", _tracking(p, fig)),
        ("runs", _runs(p)),
        ("compensators", _compensators(p)),
    ]
    if any(r["status"] != "ok" for r in p.rows) or p.drift.notes:
        sections.append(("problems", _problems(p)))
    created = p.created or dt.datetime.now(dt.UTC).isoformat(timespec="seconds")
    text = page(
        f"forcetune campaign: {p.name}",
        "forcetune campaign report",
        f"{esc(p.name)} &middot; {len(p.rows)} runs &middot; made {esc(created)} by forcetune"
        f" {esc(__version__)}",
        [(k, SECTIONS[k], html) for k, html in sections],
        f"forcetune {esc(__version__)} &middot; {esc(created)}",
    )
    info = {"sections": [k for k, _ in sections], "figures": fig.count, "charts": fig.keys}
    return text, info
