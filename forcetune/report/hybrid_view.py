"""A hybrid test in the report: its result file, its log and the references it is judged by.

``forcetune hybrid`` writes ``hybrid.json`` (``forcetune.hybrid/1``) next to its log; the
report reads both: the scores and the stability analysis from the file, the time
histories from the log (every storey's displacement, the commanded and measured force
and the numerical substructure's interface force), and the references recomputed from
the log's ground acceleration, the substructure the log carries and the physical DOF the
file names (:mod:`forcetune.hybrid.reference`), so the page shows the test against what
it stands for, storey by storey.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from forcetune.errors import InputError
from forcetune.fileio import read_json
from forcetune.logs import Log, read_log

FORMAT = "forcetune.hybrid/1"


@dataclass(eq=False)
class HybridView:
    """What the report shows of a hybrid test.

    Attributes
    ----------
    summary : dict
        The result file's content.
    log_path : Path
    sample_rate_hz : float
    labels : tuple of str
        Storeys, the physical one first.
    test : ndarray, shape (m, n + 1)
        The test's storey displacements, m.
    references : dict of str to ndarray, shape (m, n + 1)
        By label (``identified``, ``truth``).
    force : dict of str to ndarray, shape (m,)
        ``f_des``, ``f``, ``f_int``, N.
    notes : list of str
    """

    summary: dict[str, Any]
    log_path: Path
    sample_rate_hz: float
    labels: tuple[str, ...]
    test: np.ndarray
    references: dict[str, np.ndarray]
    force: dict[str, np.ndarray]
    notes: list[str] = field(default_factory=list)

    @property
    def scores(self) -> dict[str, dict[str, Any]]:
        """Scores by reference."""
        s = self.summary.get("scores", {})
        return {k: s[k] for k in ("identified", "truth") if k in s}


def load_hybrid(path: str | os.PathLike) -> tuple[dict[str, Any], Path]:
    """A hybrid result file and the path of its log (relative ones are relative to it).

    Raises
    ------
    InputError
        Not a ``forcetune.hybrid/1`` file, or one naming no log.
    """
    d = read_json(path, "hybrid result file")
    if not isinstance(d, dict) or d.get("format") != FORMAT:
        raise InputError(f"{path}: not a {FORMAT} file (forcetune hybrid writes hybrid.json)")
    log = (d.get("files") or {}).get("log") or d.get("log")
    if not log:
        raise InputError(f"{path}: names no log")
    p = Path(log)
    if not p.is_absolute() and not p.exists():
        p = Path(path).parent / p.name
    return d, p


def hybrid_view(summary: dict[str, Any], log: Log, log_path: Path) -> HybridView:
    """Gather a hybrid test's time histories and references for the report."""
    from forcetune.hybrid.file import parse_substructure
    from forcetune.hybrid.logged import logged_series
    from forcetune.hybrid.reference import references
    from forcetune.pipeline.hybrid import SUBSTRUCTURE_ATTACHMENT
    from forcetune.rig import parse_rig

    text = log.attachment_text(SUBSTRUCTURE_ATTACHMENT) or summary.get("substructure_text")
    if not text:
        raise InputError(f"{log_path}: the hybrid log carries no substructure")
    sub = parse_substructure(text, f"{log_path.name}:{SUBSTRUCTURE_ATTACHMENT}")
    physical: dict[str, tuple[float, float, float]] = {}
    named = summary.get("physical") or {}
    ident = summary.get("physical_identified") or named.get("identified")
    if not ident:
        raise InputError("the hybrid result file names no identified physical DOF")
    physical["identified"] = (float(ident["m_st"]), float(ident["c_st"]), float(ident["k_st"]))
    rig_text = log.attachment_text("rig.toml")
    if rig_text is not None:
        t = parse_rig(rig_text, "rig").structure
        physical["truth"] = (t.m_st, t.c_st, t.k_st)
    logged = logged_series(log, sub, effective_mass=physical["identified"][0])
    s = logged.series
    refs = references(sub, s.a_g, s.sample_rate_hz, physical)
    m = s.n
    return HybridView(
        summary=summary,
        log_path=log_path,
        sample_rate_hz=s.sample_rate_hz,
        labels=("physical", *sub.labels),
        test=s.displacements(),
        references={k: r.displacement[:m] for k, r in refs.items()},
        force={"f_des": s.f_des, "f": s.f, "f_int": s.f_int},
        notes=logged.notes + logged.warnings,
    )


def read_hybrid(path: str | os.PathLike) -> tuple[HybridView, Log]:
    """The report's view of the hybrid test of result file ``path``, and its log."""
    summary, log_path = load_hybrid(path)
    if not log_path.is_file():
        raise InputError(f"{path}: its log {log_path} is not there")
    log = read_log(log_path)
    return hybrid_view(summary, log, log_path), log
