"""The campaign table: one row per run, as CSV (and Parquet where pyarrow is installed).

Columns, with their units in their names (SI; a change is a fraction of its reference,
except ``change_tau_s``, in s; an empty cell is a value the run does not have)::

    number, run, kind, time_utc, status, verdict, reason, log, sha256, compensator,
    f_n_hz, f_n_hz_std, zeta, zeta_std, m_st_kg, m_st_std_kg, c_st_n_s_per_m,
    k_st_n_per_m, k_st_std_n_per_m, k_lc_n_per_m, k_lc_std_n_per_m, tau_s, tau_std_s,
    change_f_n, change_zeta, change_k_st, change_m_st, change_k_lc, change_tau_s,
    beyond, flagged,
    predicted_spec_ratio, predicted_magnitude_min, predicted_magnitude_max,
    predicted_phase_error_deg,
    measured_spec_ratio, measured_magnitude_min, measured_magnitude_max,
    measured_phase_error_deg, j1_delay_s, j2_nrms_error, j3_peak_error,
    j2_nrms_error_aligned, j3_peak_error_aligned, limit_events,
    warnings, warning_text, report

``pandas.read_csv("results.csv")`` reads it as it is: numbers as floats, the rest as text.
"""

from __future__ import annotations

import csv
import io
from collections.abc import Sequence
from typing import Any

COLUMNS = (
    "number", "run", "kind", "time_utc", "status", "verdict", "reason", "log", "sha256",
    "compensator",
    "f_n_hz", "f_n_hz_std", "zeta", "zeta_std", "m_st_kg", "m_st_std_kg", "c_st_n_s_per_m",
    "k_st_n_per_m", "k_st_std_n_per_m", "k_lc_n_per_m", "k_lc_std_n_per_m", "tau_s",
    "tau_std_s",
    "change_f_n", "change_zeta", "change_k_st", "change_m_st", "change_k_lc", "change_tau_s",
    "beyond", "flagged",
    "predicted_spec_ratio", "predicted_magnitude_min", "predicted_magnitude_max",
    "predicted_phase_error_deg",
    "measured_spec_ratio", "measured_magnitude_min", "measured_magnitude_max",
    "measured_phase_error_deg", "j1_delay_s", "j2_nrms_error", "j3_peak_error",
    "j2_nrms_error_aligned", "j3_peak_error_aligned", "limit_events",
    "warnings", "warning_text", "report",
)  # fmt: skip

#: Columns that hold text (the others are numbers or empty).
TEXT = frozenset({
    "run", "kind", "time_utc", "status", "verdict", "reason", "log", "sha256", "compensator",
    "beyond", "flagged", "warning_text", "report",
})  # fmt: skip


def _cell(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value) if value == value and abs(value) != float("inf") else ""
    return str(value)


def to_csv(rows: Sequence[dict[str, Any]]) -> str:
    """The rows as CSV text, :data:`COLUMNS` in order (a missing key is an empty cell)."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(COLUMNS)
    for r in rows:
        w.writerow([_cell(r.get(c)) for c in COLUMNS])
    return buf.getvalue()


def parquet_bytes(rows: Sequence[dict[str, Any]]) -> bytes | None:
    """The rows as a Parquet file, or None when pyarrow is not installed (it is not a
    dependency of forcetune: the CSV is the table)."""
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        return None
    data = {}
    for c in COLUMNS:
        values = [r.get(c) for r in rows]
        if c in TEXT:
            data[c] = pa.array([None if v is None else str(v) for v in values], pa.string())
        else:
            data[c] = pa.array(
                [None if v is None or v != v else float(v) for v in values], pa.float64()
            )
    sink = pa.BufferOutputStream()
    pq.write_table(pa.table(data), sink)
    return sink.getvalue().to_pybytes()
