"""A simulated run exported as a controller's CSV, and channel maps with the usual faults.

The CSV holds what a controller export would (time in s, positions in mm, force in kN);
:func:`map_text` writes the matching channel map, or one with a fault:

* ``f_kN_as_N``: the map reads the kN column as N (scale 1 instead of 1000);
* ``x_cmd_mm_as_m``: the map reads the command in mm as m (scale 1 instead of 0.001);
* ``swap``: ``x_p`` and ``x_st`` read from each other's column;
* ``f_sign``: ``f`` with a negative scale.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from forcetune.logs import Log

#: (column, raw unit per SI unit) per signal.
COLUMNS = {
    "x_cmd": ("cmd_mm", 1e3),
    "x_p": ("piston_mm", 1e3),
    "x_st": ("struct_mm", 1e3),
    "f": ("force_kN", 1e-3),
}

FAULTS = ("f_kN_as_N", "x_cmd_mm_as_m", "swap", "f_sign")


def write_csv(log: Log, path) -> Path:
    """The log's four identification channels as a CSV (``repr`` numbers: exact)."""
    sig = {k: log.signals[k] for k in COLUMNS}
    s0 = sig["x_cmd"]
    t = np.arange(s0.n) / s0.sample_rate_hz
    cols = [t] + [sig[k].values * COLUMNS[k][1] for k in COLUMNS]
    lines = ["time_s," + ",".join(c for c, _ in COLUMNS.values())]
    lines += [",".join(repr(float(v)) for v in row) for row in zip(*cols, strict=True)]
    p = Path(path)
    p.write_text("\n".join(lines) + "\n")
    return p


def map_text(fault: str | None = None, rate_hz: float = 1024.0) -> str:
    """The channel map of :func:`write_csv`'s file, with ``fault`` (see module docstring)."""
    cols = {k: c for k, (c, _) in COLUMNS.items()}
    scale = {k: 1 / u for k, (_, u) in COLUMNS.items()}
    if fault == "f_kN_as_N":
        scale["f"] = 1.0
    elif fault == "x_cmd_mm_as_m":
        scale["x_cmd"] = 1.0
    elif fault == "swap":
        cols["x_p"], cols["x_st"] = cols["x_st"], cols["x_p"]
    elif fault == "f_sign":
        scale["f"] = -scale["f"]
    elif fault is not None:
        raise ValueError(fault)
    out = [
        'format = "forcetune.channel_map/1"',
        "",
        "[time]",
        'source = "time_s"',
        'unit = "s"',
        f"rate_hz = {rate_hz!r}",
    ]
    for k in COLUMNS:
        unit = "N" if k == "f" else "m"
        out += [
            "",
            f"[signals.{k}]",
            f'column = "{cols[k]}"',
            f"scale = {scale[k]!r}",
            f'unit = "{unit}"',
        ]
    return "\n".join(out) + "\n"
