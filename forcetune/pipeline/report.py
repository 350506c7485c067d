"""The report stage: read the logs and files of a test, write one self-contained HTML report.

:func:`report` reads the logs (and the model, coefficient and verify files when given),
hands them to :func:`forcetune.report.gather.gather`, renders the HTML
(:func:`forcetune.report.html.render`) and writes it atomically; with ``pdf=True`` it also
prints it to PDF through headless Chromium (:mod:`forcetune.report.pdf`).  Existing
outputs are refused before any work unless ``force``.
"""

from __future__ import annotations

import os
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from forcetune.compensator import load_coefficients
from forcetune.errors import InputError
from forcetune.fileio import check_new, write_text
from forcetune.logs import Log, read_log
from forcetune.pipeline.identify import read_logs
from forcetune.progress import Progress, Steps
from forcetune.report.gather import FileRef, Note, ReportData, gather
from forcetune.report.html import render
from forcetune.report.pdf import print_pdf, require_chromium
from forcetune.report.verify_record import LOG_ROLES, load_verify
from forcetune.sysid.model import load_model


@dataclass(eq=False)
class ReportResult:
    """What :func:`report` wrote.

    Attributes
    ----------
    data : ReportData
    path : Path
        The HTML file.
    pdf : Path or None
    size_bytes : int
        Size of the HTML file.
    sections : list of str
        Section ids, in order.
    figures : int
    wall_s : float
    parts : dict of str to int
        Characters of the page's static SVG figures (``static_svg``), interactive chart
        data (``chart_data``) and scripts (``scripts``).
    """

    data: ReportData
    path: Path
    pdf: Path | None
    size_bytes: int
    sections: list[str] = field(default_factory=list)
    figures: int = 0
    wall_s: float = 0.0
    parts: dict[str, int] = field(default_factory=dict)

    def summary(self) -> dict[str, Any]:
        """JSON-ready summary (the keys of ``forcetune report --json``)."""
        d = self.data
        return {
            "out": str(self.path),
            "pdf": None if self.pdf is None else str(self.pdf),
            "size_bytes": self.size_bytes,
            "sections": self.sections,
            "figures": self.figures,
            "logs": [e.log.source for e in d.logs],
            "verify_logs": [e.log.source for e in d.verify_logs],
            "model": d.model_file.path if d.model_file else None,
            "model_origin": d.model_origin,
            "coefficients": d.coefficients_file.path if d.coefficients_file else None,
            "verify": d.verify_file.path if d.verify_file else None,
            "verify_pass": None if d.verify is None else d.verify.passed,
            "hybrid": d.hybrid_file.path if d.hybrid_file else None,
            "events": sum(len(e.log.events) for e in d.all_logs),
            "warnings": [f"{w.source}: {w.message}" for w in d.warnings],
            "wall_s": self.wall_s,
        }


def pdf_path(out: str | os.PathLike) -> Path:
    """The PDF written next to the HTML report: ``report.html`` -> ``report.pdf``."""
    return Path(out).with_suffix(".pdf")


def _verify_logs(paths: dict[str, Path]) -> tuple[dict[str, Log], list[Note]]:
    logs: dict[str, Log] = {}
    notes: list[Note] = []
    order = [r for r in LOG_ROLES if r in paths] + sorted(r for r in paths if r not in LOG_ROLES)
    for role in order:
        p = paths[role]
        if not p.is_file():
            notes.append(Note("verify", f"log {role} ({p}) not found: its time history is missing"))
            continue
        try:
            logs[role] = read_log(p)
        except InputError as exc:
            notes.append(Note("verify", f"log {role} not readable: {exc}"))
    return logs, notes


#: The steps of :func:`report`, with what each one does (for progress displays).
STEPS = {
    "read": "read the logs and the model, coefficient and verify files",
    "report": "analyse the runs and draw the figures",
    "write": "write the report (and its PDF)",
}


def report(
    logs: Sequence[str | os.PathLike] = (),
    *,
    out: str | os.PathLike = "report.html",
    model: str | os.PathLike | None = None,
    coefficients: str | os.PathLike | None = None,
    verify: str | os.PathLike | None = None,
    channel_map: str | os.PathLike | None = None,
    hybrid: str | os.PathLike | None = None,
    pdf: bool = False,
    force: bool = False,
    progress: Progress | None = None,
) -> ReportResult:
    """Write the HTML report of a test (and optionally its PDF).

    Parameters
    ----------
    logs : sequence of path-like
        Test logs (MCAP, or CSV with ``channel_map``), any mode.
    out : path-like
        HTML file to write.
    model, coefficients, verify : path-like, optional
        ``forcetune.model/1``, ``forcetune.coefficients/1`` and ``forcetune.verify/1``
        files; the verify file's force-run logs are read from next to it.
    channel_map : path-like, optional
        Channel map for logs of other loggers (per-sample MCAP, CSV); see
        :func:`forcetune.logs.open_log`.
    hybrid : path-like, optional
        ``forcetune.hybrid/1`` result of ``forcetune hybrid``; its log is read from the
        path it names (or next to it).
    pdf : bool
        Also write ``out`` with the suffix ``.pdf`` through headless Chromium.
    force : bool
        Replace existing outputs.
    progress : callable, optional
        ``progress(step, "start" | "done")`` around each step of :data:`STEPS`.

    Returns
    -------
    ReportResult

    Raises
    ------
    InputError
        A missing or unreadable input, a log without usable signals, a file that does not
        belong to the logs (other rig or rate), no Chromium for ``pdf``, or an existing
        output without ``force``.
    """
    t0 = time.perf_counter()
    out = Path(out)
    targets = [out] + ([pdf_path(out)] if pdf else [])
    if pdf and pdf_path(out) == out:
        raise InputError(f"--out {out} ends in .pdf; give the HTML name (the PDF goes next to it)")
    check_new(targets, force, inputs=[*logs, model, coefficients, verify, channel_map, hybrid])
    chromium = require_chromium() if pdf else None
    steps = Steps(progress)
    steps("read")
    read = read_logs(logs, channel_map)
    m = load_model(model) if model is not None else None
    c = load_coefficients(coefficients) if coefficients is not None else None
    v = load_verify(verify) if verify is not None else None
    if v is not None:  # the verify file's force logs are read too: inputs as well
        check_new(targets, force, inputs=list(v.logs.values()))
    v_logs, notes = _verify_logs(v.logs) if v is not None else ({}, [])
    h = None
    if hybrid is not None:
        from forcetune.report.hybrid_view import load_hybrid, read_hybrid

        check_new(targets, force, inputs=[load_hybrid(hybrid)[1]])
        h, _ = read_hybrid(hybrid)
    steps("report")
    data = gather(
        read,
        model=m,
        model_file=FileRef.of(model) if model is not None else None,
        coefficients=c,
        coefficients_file=FileRef.of(coefficients) if coefficients is not None else None,
        verify=v,
        verify_file=FileRef.of(verify) if verify is not None else None,
        verify_logs=v_logs,
        notes=notes,
        channel_map=channel_map,
        hybrid=h,
        hybrid_file=FileRef.of(hybrid) if hybrid is not None else None,
    )
    text, info = render(data)
    steps("write")
    path = write_text(out, text, force=force)
    pdf_out = print_pdf(path, pdf_path(out), force=force, chromium=chromium) if pdf else None
    steps.done()
    return ReportResult(
        data=data,
        path=path,
        pdf=pdf_out,
        size_bytes=path.stat().st_size,
        sections=info["sections"],
        figures=info["figures"],
        wall_s=time.perf_counter() - t0,
        parts={
            "static_svg": info["figure_bytes"],
            "chart_data": info["data_bytes"],
            "scripts": info["script_bytes"],
        },
    )
