"""``forcetune info LOG --suggest-map`` for RPC III, TDMS and HDF5 files.

:func:`survey_channels` lists every numeric channel (name, unit, rate, samples, range)
in the shape of :func:`forcetune.logs.suggest.survey`; :func:`channel_starter_map` writes
the starter map.  A channel is placed on a canonical signal by its name (the aliases of
:mod:`forcetune.logs.suggest`: ``force``, ``load_cell`` -> ``f``, ``LVDT`` -> ``x_p``,
...), else by its unit when that unit's quantity belongs to one signal only and one
channel only has it (a force unit -> ``f``, a pressure -> ``dp``, a voltage -> ``u``;
lengths stay unplaced: three signals are in metres).  Each placed channel gets its
``raw_unit`` and the ``scale`` to SI when the unit is one forcetune knows
(:data:`~forcetune.logs.formats.channels.UNIT_SCALES`), and its ``unit``.
"""

from __future__ import annotations

import os
import re

import numpy as np

from forcetune.logs.channel_map import FORMAT
from forcetune.logs.formats.channels import si_scale
from forcetune.logs.log import SIGNALS

#: SI unit -> the one signal a channel in it can be placed on by its unit alone.
_BY_UNIT = {"N": "f", "Pa": "dp", "V": "u"}
_TIME_NAMES = ("t", "time", "time_s", "timestamp", "t_s", "seconds")


def _key(name: str) -> str:
    """``group/Load Cell[2]`` -> ``load_cell``."""
    last = re.sub(r"\[\d+\]$", "", name).rsplit("/", 1)[-1]
    return re.sub(r"[\s\-]+", "_", last.strip()).lower()


def survey_channels(path: str | os.PathLike) -> dict:
    """Every numeric channel of an RPC III, TDMS or HDF5 file, with a guessed signal.

    Returns
    -------
    dict
        As :func:`forcetune.logs.suggest.survey`, ``kind`` ``rpc3``, ``tdms`` or
        ``hdf5``, one entry in ``topics`` (``topic`` None) whose ``fields`` also hold
        ``unit``; ``time_channel``: a channel named like a time column, or None.

    Raises
    ------
    InputError
    """
    from forcetune.logs.formats.dispatch import channel_format, read_channels
    from forcetune.logs.suggest import _guess

    cf = read_channels(path)
    fields = []
    for c in cf.channels:
        v = c.values[np.isfinite(c.values)]
        fields.append({
            "field": c.name, "samples": int(c.values.size), "rate_hz": c.rate_hz,
            "min": float(v.min()) if v.size else None,
            "max": float(v.max()) if v.size else None,
            "unit": c.unit, "signal": _guess(_key(c.name)),
        })  # fmt: skip
    time_channel = next((f["field"] for f in fields if _key(f["field"]) in _TIME_NAMES), None)
    used: set[str] = set()
    for f in fields:  # one channel per signal: the first one named like it
        if f["signal"] in used:
            f["signal"] = None
        elif f["signal"]:
            used.add(f["signal"])
    for si, sig in _BY_UNIT.items():
        if sig in used:
            continue
        cands = [
            f for f in fields
            if f["signal"] is None and f["field"] != time_channel
            and (si_scale(f["unit"]) or ("",))[0] == si
        ]  # fmt: skip
        if len(cands) == 1:
            cands[0]["signal"] = sig
    rate = next((f["rate_hz"] for f in fields if f["rate_hz"]), None)
    return {
        "file": str(path),
        "kind": channel_format(path),
        "format": cf.kind,
        "time_channel": time_channel,
        "warnings": cf.warnings,
        "topics": [
            {
                "topic": None, "encoding": cf.kind, "schema": None,
                "messages": max((f["samples"] for f in fields), default=0),
                "rate_hz": rate, "stamps": [], "fields": fields,
            }
        ],
    }  # fmt: skip


def _fmt(v) -> str:
    return "?" if v is None else f"{v:.6g}"


def channel_starter_map(s: dict) -> str:
    """A channel map (TOML text) to start from, from :func:`survey_channels`."""
    fields = s["topics"][0]["fields"]
    out = [
        f"# Starter channel map for {s['file']} ({s['format']}), written by forcetune info"
        " --suggest-map.",
        "# Check every entry: the channel, and the scale and offset that turn the raw",
        "# numbers into SI (m, N, V, Pa): SI = raw * scale + offset.",
        f'format = "{FORMAT}"',
    ]
    no_rate = [f for f in fields if f["signal"] and not f["rate_hz"]]
    if s["time_channel"] and no_rate:
        out += ["", "[time]", f'source = "{s["time_channel"]}"', 'unit = "s"  # s, ms, us or ns']
    else:
        out += ["", "# time: the file's own sample interval (no [time] section needed)"]
    placed = [f for f in fields if f["signal"]]
    for f in placed:
        si = SIGNALS[f["signal"]][0]
        known = si_scale(f["unit"])
        out += ["", f"[signals.{f['signal']}]", f'channel = "{f["field"]}"']
        span = f"raw range {_fmt(f['min'])} .. {_fmt(f['max'])}"
        if known is not None and known[0] == si:
            out.append(f'raw_unit = "{f["unit"]}"  # the unit the file states')
            out.append(f"scale = {known[1]!r}  # {f['unit']} -> {si}; {span}")
        elif f["unit"]:
            out.append(
                f"scale = 1.0  # the file states {f['unit']!r}, not a unit of {si}"
                f" forcetune knows: set the factor to {si}; {span}"
            )
        else:
            out.append(f"scale = 1.0  # the file states no unit: check it; {span}")
        out.append(f'unit = "{si}"')
        if not f["rate_hz"] and not s["time_channel"]:
            out.append("# rate_hz = ?  # the file states no sample interval: give the rate, Hz")
    others = [f for f in fields if not f["signal"]]
    if others:
        out += ["", "# Other channels (map them as [signals.<name>] if needed):"]
        for f in others:
            out.append(
                f"#   {f['field']!r}: {_fmt(f['min'])} .. {_fmt(f['max'])} {f['unit'] or ''}"
                f", {_fmt(f['rate_hz'])} Hz"
            )
    if not placed:
        out += [
            "",
            "# No channel name or unit placed a canonical signal; an entry looks like:",
            "# [signals.f]",
            '# channel = "Load"',
            '# raw_unit = "kN"',
            "# scale = 1000.0",
            '# unit = "N"',
        ]
    return "\n".join(out) + "\n"
