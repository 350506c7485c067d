"""A campaign's runs in time order with their results, drift and table rows.

:func:`order_runs` puts the registered runs in campaign order (by time, then registration)
with the compensator in force for each; :func:`analyse` hands them to the drift analysis;
:func:`rows` makes the table (:mod:`forcetune.campaign.table`).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from forcetune.campaign.directory import RunEntry, parse_time, utc_text
from forcetune.campaign.drift import (
    TRACKING,
    DriftAnalysis,
    ForceRunRef,
    IdentifiedRun,
    RigHint,
    analyse_drift,
)
from forcetune.campaign.work import CompensatorChoice, compensator_in_force


@dataclass(frozen=True)
class CampaignRun:
    """One registered run and what the campaign knows of it.

    Attributes
    ----------
    entry : RunEntry
    log : Path
        The log's path to open.
    key : str or None
        Its cache key (None when the log or an input file could not be hashed).
    record : dict or None
        Its result (:func:`forcetune.campaign.work.process_run`), cached or made now.
    reason : str or None
        Why it has no result: the record's failure, a missing file, a lost worker.
    processed : bool
        Made in this run of the campaign (not read from the cache).
    number : int
        Place in the campaign (1 = earliest).
    time_ns : int
    compensator : str or None
        The registered compensator in force for it.
    time_hint : int or None
        Its time from a result no longer valid (a force run to evaluate again), to place
        it until it is.
    """

    entry: RunEntry
    log: Path
    key: str | None = None
    record: dict[str, Any] | None = None
    reason: str | None = None
    processed: bool = False
    number: int = 0
    time_ns: int = 0
    compensator: str | None = None
    time_hint: int | None = None

    @property
    def id(self) -> str:
        return self.entry.id

    @property
    def ok(self) -> bool:
        """It has a result."""
        return self.reason is None and self.record is not None and self.record.get("status") == "ok"

    @property
    def kind(self) -> str:
        if self.record is not None and self.record.get("kind"):
            return str(self.record["kind"])
        return self.entry.kind

    @property
    def state(self) -> str:
        """``ok`` (it has a result), ``failed`` (it cannot have one: see :attr:`failure`)
        or ``new`` (not processed yet)."""
        if self.ok:
            return "ok"
        return "new" if self.reason is None and self.record is None else "failed"

    @property
    def failure(self) -> str | None:
        """The one-line reason it has no result (None if it has one or is new)."""
        if self.reason is not None:
            return self.reason
        if self.record is not None and self.record.get("status") == "failed":
            return str(self.record.get("reason"))
        return None


def _time_of(run: CampaignRun) -> int:
    if run.record is not None and isinstance(run.record.get("time_ns"), int):
        return run.record["time_ns"]
    if run.entry.time:
        return parse_time(run.entry.time, "time")
    if run.time_hint is not None:
        return run.time_hint
    return parse_time(run.entry.added, "time") if run.entry.added else 0


def order_runs(
    runs: list[CampaignRun], choices: tuple[CompensatorChoice, ...]
) -> list[CampaignRun]:
    """The runs in campaign order (time, then registration), numbered from 1, each with the
    registered compensator in force for it."""
    timed = [replace(r, time_ns=_time_of(r)) for r in runs]
    timed.sort(key=lambda r: (r.time_ns, r.entry.seq))
    out = []
    for i, r in enumerate(timed, start=1):
        c = compensator_in_force(choices, r.time_ns, r.entry.seq)
        out.append(replace(r, number=i, compensator=None if c is None else c.id))
    return out


def current_compensator(runs: list[CampaignRun], choices: tuple[CompensatorChoice, ...]) -> str | None:
    """The compensator in force for the next run (after every run registered so far)."""
    t = max((r.time_ns for r in runs), default=0) + 1
    seq = max((r.entry.seq for r in runs), default=0) + 1
    c = compensator_in_force(choices, t, seq)
    return None if c is None else c.id


def analyse(
    runs: list[CampaignRun], compensators: dict, rules, spec, hint: RigHint, current: str | None
) -> DriftAnalysis:
    """The drift analysis of the runs that have a result."""
    identified = [
        IdentifiedRun(r.id, r.number, r.time_ns, r.compensator, r.record["model"])
        for r in runs
        if r.ok and r.kind == "identification"
    ]
    force = [
        ForceRunRef(r.id, r.number, r.time_ns, r.compensator)
        for r in runs
        if r.ok and r.kind == "force"
    ]
    return analyse_drift(identified, force, compensators, rules, hint, spec, current)


def rig_hint(runs: list[CampaignRun]) -> RigHint:
    """The rig's inner rate and valve bandwidth from the first run whose log says them."""
    for r in runs:
        rig = (r.record or {}).get("rig") or {}
        if rig.get("inner_rate_hz"):
            return RigHint(rig.get("inner_rate_hz"), rig.get("valve_hz"))
    return RigHint()


def _model_cells(model: dict[str, Any]) -> dict[str, Any]:
    st, lc, il = model["structure"], model["compliance"], model["inner_loop"]
    return {
        "f_n_hz": st.get("f_n_hz"),
        "f_n_hz_std": st.get("f_n_hz_std"),
        "zeta": st.get("zeta"),
        "zeta_std": st.get("zeta_std"),
        "m_st_kg": st.get("m_st"),
        "m_st_std_kg": st.get("m_st_std"),
        "c_st_n_s_per_m": st.get("c_st"),
        "k_st_n_per_m": st.get("k_st"),
        "k_st_std_n_per_m": st.get("k_st_std"),
        "k_lc_n_per_m": lc.get("k_lc"),
        "k_lc_std_n_per_m": lc.get("k_lc_std"),
        "tau_s": il.get("tau_s"),
        "tau_std_s": il.get("tau_std_s"),
    }


def _tracking_cells(prefix: str, t: dict[str, Any] | None) -> dict[str, Any]:
    if not t:
        return {}
    return {
        f"{prefix}_spec_ratio": t.get("spec_ratio"),
        f"{prefix}_magnitude_min": t.get("magnitude_min"),
        f"{prefix}_magnitude_max": t.get("magnitude_max"),
        f"{prefix}_phase_error_deg": t.get("phase_error_max_deg"),
    }


def rows(
    runs: list[CampaignRun], drift: DriftAnalysis, reports: dict[str, str]
) -> list[dict[str, Any]]:
    """The table's rows, one per run in campaign order (see :mod:`forcetune.campaign.table`)."""
    points = {p.run.run_id: p for p in drift.points}
    force = {f.run.run_id: f for f in drift.force}
    flagged: dict[str, list[str]] = {}
    for f in drift.flags:
        flagged.setdefault(f.run.run_id, []).append(f.parameter)
    out = []
    for r in runs:
        rec = r.record or {}
        row: dict[str, Any] = {
            "number": r.number,
            "run": r.id,
            "kind": r.kind,
            "time_utc": utc_text(r.time_ns),
            "status": r.state,
            "reason": r.failure,
            "log": r.entry.log,
            "sha256": (rec.get("log") or {}).get("sha256"),
            "compensator": r.compensator,
            "report": reports.get(r.id),
        }
        warnings = rec.get("warnings") or []
        row["warnings"] = len(warnings)
        row["warning_text"] = " | ".join(warnings) or None
        if r.ok and r.kind == "identification":
            row.update(_model_cells(rec["model"]))
            row["verdict"] = "flagged" if r.id in flagged else "identified"
            pt = points.get(r.id)
            if pt is not None:
                row.update({f"change_{k}": c.change for k, c in pt.changes.items()})
                row["beyond"] = ";".join(pt.beyond) or None
                row.update(
                    _tracking_cells(
                        "predicted", None if pt.predicted is None else pt.predicted.to_dict()
                    )
                )
            row["flagged"] = ";".join(flagged.get(r.id, [])) or None
        elif r.ok:
            row["verdict"] = rec.get("verdict")
            row["compensator"] = (rec.get("compensator") or {}).get("id") or r.compensator
            row.update(_tracking_cells("measured", rec.get("tracking")))
            ix = rec.get("indices") or {}
            row.update(
                j1_delay_s=None if ix.get("delay_ms") is None else 1e-3 * ix["delay_ms"],
                j2_nrms_error=ix.get("nrms_error"),
                j3_peak_error=ix.get("peak_error"),
                j2_nrms_error_aligned=ix.get("nrms_error_aligned"),
                j3_peak_error_aligned=ix.get("peak_error_aligned"),
                limit_events=rec.get("limit_events"),
            )
            fp = force.get(r.id)
            if fp is not None and fp.predicted is not None:
                row.update(_tracking_cells("predicted", fp.predicted.to_dict()))
            if fp is not None and fp.due:
                row["flagged"] = ";".join(fp.due)
        else:
            row["verdict"] = r.state
        out.append(row)
    return out


__all__ = ["TRACKING", "CampaignRun", "analyse", "current_compensator", "order_runs", "rig_hint", "rows"]
