"""``forcetune info LOG --suggest-map``: every numeric field of a foreign log, and a
starter channel map.

:func:`survey` lists, for an MCAP file, every numeric field of every topic (decoded in
bulk over the whole file, with the same decoders the reader uses) with its message rate
and value range, and the time stamp fields found; for a CSV file, every numeric column;
for RPC III, TDMS and HDF5 files, every channel with its unit
(:mod:`forcetune.logs.formats.channel_survey`).
:func:`starter_map` turns that into a channel map in the keys of the file's own format
(``column`` for CSV, ``topic`` and ``field`` for MCAP): a field or column is placed on a
canonical signal by its name (an alias: ``force`` -> ``f``, ``piston_position`` ->
``x_p``; else its words: ``cmd``, ``piston``, ``lvdt``, ``struct``, ``load``, ...) and its
unit suffix (``_mm``, ``_kN``: the scale to SI, and a length is never placed on a force),
each other numeric field is listed in a comment, and every entry says what to check (the
raw unit where the name states none, and the sign, which no name states).
"""

from __future__ import annotations

import json
import os
import re

import numpy as np

from forcetune.logs.channel_map import FORMAT, STAMP_FIELDS, TIME_UNITS, FieldPath, format_path
from forcetune.logs.map_lines import NAME_UNITS, SIGNAL_QUANTITY, name_unit
from forcetune.logs.payload.fields import Want, get_path, numeric_leaves
from forcetune.number_text import parse_numbers
from forcetune.signals import SIGNALS

#: Field/column names that obviously are a canonical signal (last path segment, lower case).
ALIASES = {
    "x_cmd": ("x_cmd", "xcmd", "command", "position_command", "pos_cmd", "setpoint", "x_ref"),
    "x_p": ("x_p", "xp", "piston", "piston_position", "actuator_position", "stroke", "lvdt"),
    "f": ("f", "force", "load", "load_cell", "loadcell"),
    "x_st": ("x_st", "xst", "structure", "structure_position", "specimen_position"),
    "f_des": ("f_des", "fdes", "force_desired", "force_cmd", "force_setpoint", "force_ref"),
    "u": ("u", "valve", "valve_cmd", "servovalve", "servo_valve"),
    "dp": ("dp", "delta_p", "differential_pressure", "pressure_diff"),
}
#: Names of a time column, without its unit (``time_s``, ``Time [ms]``, ``t (s)``).
_TIME_NAMES = ("t", "time", "timestamp", "seconds", "elapsed", "elapsed_time")


def suggest_hint(path: str | os.PathLike) -> str:
    """The one hint to read a foreign file's channels as forcetune signals."""
    return (
        f"to read its channels as signals, write a channel map: `forcetune info {path}"
        " --suggest-map map.toml` lists every numeric field and writes a starter map; then"
        " give it with --map map.toml"
    )


#: Words of a name that place it on a signal (after :data:`ALIASES`): the name's words
#: are tried in order; a force word with a command word is the force demand.
WORDS = {
    "cmd": "x_cmd", "command": "x_cmd", "setpoint": "x_cmd", "demand": "x_cmd",
    "reference": "x_cmd", "ref": "x_cmd",
    "piston": "x_p", "lvdt": "x_p", "actuator": "x_p", "ram": "x_p",
    "struct": "x_st", "structure": "x_st", "specimen": "x_st",
    "force": "f", "load": "f", "loadcell": "f",
    "valve": "u", "servovalve": "u", "servo": "u",
    "pressure": "dp", "dp": "dp",
}  # fmt: skip
_COMMAND_WORDS = ("cmd", "command", "setpoint", "demand", "des", "desired", "ref", "reference")


def name_parts(name: str) -> tuple[str, str | None]:
    """A field or column name without its unit suffix (or unit in brackets), lower case,
    and that unit (``force_kN``, ``Force [kN]`` -> ``("force", "kN")``, ``position[0]`` ->
    ``("position", None)``)."""
    key = re.sub(r"\[\d+\]", "", name.split(".")[-1])
    unit = name_unit(key)
    if unit is not None:
        key = re.sub(rf"[_\s-]*[\[(]?\s*{re.escape(unit)}\s*[\])]?\s*$", "", key)
    return key.lower(), unit


def _guess(name: str) -> str | None:
    """The canonical signal a field or column name stands for, by its name (an alias, or
    its words) and its unit suffix (a length is not a force), or None."""
    key, unit = name_parts(name)
    quantity = NAME_UNITS[unit][0] if unit is not None else None
    found = [sig for sig, names in ALIASES.items() if key in names]
    words = re.findall(r"[a-z]+", key)
    found += [WORDS[w] for w in words if w in WORDS]
    if "f" in found and any(w in _COMMAND_WORDS for w in words):
        found.insert(0, "f_des")  # before "f" and "x_cmd"
    for sig in found:
        if quantity is None or SIGNAL_QUANTITY[sig] == quantity:
            return sig
    return None


def _scale_of(name: str, signal: str) -> tuple[float, str] | None:
    """``(scale to SI, unit)`` of a name whose unit suffix is of the signal's quantity."""
    _, unit = name_parts(name)
    if unit is None or NAME_UNITS[unit][0] != SIGNAL_QUANTITY[signal]:
        return None
    return NAME_UNITS[unit][1], unit


def _stats(values: np.ndarray, times_ns: np.ndarray | None) -> dict:
    v = values[np.isfinite(values)]
    rate = None
    if times_ns is not None and times_ns.size > 1:
        span = (int(times_ns.max()) - int(times_ns.min())) * 1e-9
        rate = (times_ns.size - 1) / span if span > 0 else None
    return {
        "samples": int(values.size),
        "rate_hz": rate,
        "min": float(v.min()) if v.size else None,
        "max": float(v.max()) if v.size else None,
    }


def _mcap_fields(mcap, channel, buf, table, rows) -> tuple[list[str], list[str]]:
    """Numeric field paths and stamp paths of a channel, from its schema or first message."""
    enc = channel.message_encoding
    schema = mcap.schemas.get(channel.schema_id)
    first = bytes(buf[table.data_start[rows[0]] : table.data_stop[rows[0]]])
    stamps: list[str] = []
    if enc == "json":
        doc = json.loads(first)
        paths = [format_path(p) for p, _ in numeric_leaves(doc)]
    elif enc == "protobuf":
        from forcetune.logs.payload.protobuf_fields import ProtobufFields, numeric_paths

        dec = ProtobufFields(schema.name, schema.data, [])
        msg = dec._message_class()()
        msg.ParseFromString(first)
        paths = []
        for p, _, repeated in numeric_paths(dec.types, schema.name):
            if not repeated:
                paths.append(p)  # proto3: also the fields the first message leaves at 0
                continue
            try:
                n = len(get_path(msg, tuple(p.split(".")), getattr))
            except (KeyError, AttributeError, TypeError):
                continue
            paths.extend(f"{p}[{i}]" for i in range(n))
    elif enc == "cdr":
        from forcetune.logs.payload.cdr_fields import parse_msgdefs, walk_layout

        defs = parse_msgdefs(schema.name, bytes(schema.data).decode())
        leaves, _, _ = walk_layout(defs, schema.name, first)
        paths = [format_path(p) for p in leaves]
    else:
        return [], []
    for p in list(paths):
        for a, b in STAMP_FIELDS:
            if p.endswith("." + a) and p[: -len(a)] + b in paths:
                stamps.append(p[: -len(a) - 1])
    return paths, stamps


def survey(path: str | os.PathLike, *, check_crc: bool = True) -> dict:
    """Every numeric field of every topic (MCAP) or column (CSV), with rate and range.

    Returns
    -------
    dict
        ``file``, ``kind`` (``mcap`` or ``csv``), ``topics`` (``topic``, ``encoding``,
        ``schema``, ``messages``, ``rate_hz``, ``stamps`` (time stamp fields),
        ``fields``: list of ``field``, ``samples``, ``rate_hz``, ``min``, ``max``,
        ``signal`` (a guessed canonical name or None)).

    Raises
    ------
    InputError
    """
    from forcetune.logs.formats.dispatch import channel_format, is_csv

    if is_csv(path):
        return _survey_csv(path)
    if channel_format(path) is not None:  # RPC III, TDMS, HDF5
        from forcetune.logs.formats.channel_survey import survey_channels

        return survey_channels(path)
    from forcetune.logs.mcap.container import open_mcap

    with open_mcap(path, check_crc=check_crc) as mcap:
        topics = survey_mcap(mcap)
    return {"file": str(path), "kind": "mcap", "topics": list(topics.values())}


#: Message encodings whose numeric fields forcetune decodes.
DECODED_ENCODINGS = ("json", "protobuf", "cdr")


def survey_mcap(mcap) -> dict[int, dict]:
    """The topics of an open MCAP container by channel id (see :func:`survey`), each also
    with ``start_ns``, ``end_ns`` (log times) and ``decoded`` (its fields were decoded).

    Walks every message table of the file, so the container knows every channel and
    schema afterwards (also those only inside chunks).
    """
    from forcetune.logs.formats.per_sample import make_decoder

    topics: dict[int, dict] = {}
    state: dict[int, list] = {}
    for table, buf in mcap.tables():
        for cid in np.unique(table.channel_id).tolist():
            ch = mcap.channels.get(cid)
            if ch is None:
                continue
            rows = np.flatnonzero(table.channel_id == cid)
            if cid not in state:
                decoded = ch.message_encoding in DECODED_ENCODINGS
                try:
                    paths, stamps = _mcap_fields(mcap, ch, buf, table, rows)
                    wants = [Want(FieldPath.parse(p)) for p in paths]
                    dec = make_decoder(mcap, ch, wants) if wants else None
                except Exception:  # undecodable first message or schema, unknown encoding
                    paths, stamps, wants, dec, decoded = [], [], [], None, False
                sch = mcap.schemas.get(ch.schema_id)
                state[cid] = [dec, wants, stamps, [], []]
                topics[cid] = {
                    "topic": ch.topic,
                    "encoding": ch.message_encoding,
                    "schema": sch.name if sch else None,
                    "stamps": stamps,
                    "decoded": decoded,
                }
            st = state[cid]
            st[4].append(table.log_time[rows].astype(np.int64))
            if st[0] is not None:
                try:
                    st[3].append(st[0].decode(buf, table.data_start[rows], table.data_stop[rows]))
                except Exception:  # a message the schema does not decode: fields not shown
                    st[0], st[1], st[3] = None, [], []
                    topics[cid]["decoded"] = False
    for cid, (_, wants, _, parts, times) in state.items():
        t = np.concatenate(times)
        info = topics[cid]
        info.update(_stats(np.zeros(t.size), t))
        info["messages"] = info.pop("samples")
        del info["min"], info["max"]
        info["start_ns"] = int(t.min()) if t.size else None
        info["end_ns"] = int(t.max()) if t.size else None
        fields = []
        for w in wants:
            vals = np.concatenate([d.values[w][d.present[w]] for d in parts])
            fields.append({"field": w.path.text, **_stats(vals, t), "signal": _guess(w.path.text)})
        info["fields"] = fields
    return topics


def _survey_csv(path) -> dict:
    from forcetune.logs.formats.csv_log import read_table

    table = read_table(path)
    header, rows, delim = table.header, table.rows, table.delimiter
    cols = []
    tcol = next((h for h in header if _time_parts(h)[0] in _TIME_NAMES), header[0] if header else None)
    ns_per_unit = TIME_UNITS[_time_unit(tcol) or "s"]
    times = None
    for j, h in enumerate(header):
        # A column of numbers (empty cells allowed); others are not offered.
        v, _, bad = parse_numbers(table.cells(j), missing=[""])
        if bad.any():
            continue
        if h == tcol:
            times = np.rint(v * ns_per_unit).astype(np.int64) if np.all(np.isfinite(v)) else None
        cols.append((h, v))
    fields = [
        {"field": h, **_stats(v, times), "signal": None if h == tcol else _guess(h)}
        for h, v in cols
    ]
    return {
        "file": str(path),
        "kind": "csv",
        "delimiter": delim,
        "time_column": tcol,
        "topics": [
            {
                "topic": None,
                "encoding": "csv",
                "schema": None,
                "messages": len(rows),
                "rate_hz": fields[0]["rate_hz"] if fields else None,
                "stamps": [],
                "fields": fields,
            }
        ],
    }


def _fmt(v) -> str:
    return "?" if v is None else f"{v:.6g}"


def starter_map(s: dict) -> str:
    """A channel map (TOML text) to start from, from :func:`survey`."""
    if s["kind"] in ("rpc3", "tdms", "hdf5"):
        from forcetune.logs.formats.channel_survey import channel_starter_map

        return channel_starter_map(s)
    csv = s["kind"] == "csv"
    out = [
        f"# Starter channel map for {s['file']}, written by forcetune info --suggest-map.",
        f"# Check every entry: the {'column' if csv else 'topic and field'}, and the scale and offset that",
        "# turn the raw numbers into SI (m, N, V, Pa): SI = raw * scale + offset.",
        f'format = "{FORMAT}"',
        "",
        "[time]",
    ]
    stamps = [f"{t['topic']}: {p}" for t in s["topics"] for p in t["stamps"]]
    if csv:
        out.append(f'source = "{s["time_column"]}"')
        tu = _time_unit(s["time_column"])
        said = "the column's name says so" if tu else "check it"
        out.append(f'unit = "{tu or "s"}"  # s, ms, us or ns: {said}')
        out += [
            "",
            "[csv]",
            f'delimiter = "{s["delimiter"]}"' if s["delimiter"] != "\t" else 'delimiter = "\\t"',
        ]
    elif stamps:
        first = s["topics"][[bool(t["stamps"]) for t in s["topics"]].index(True)]["stamps"][0]
        out.append(f'source = "{first}"  # a stamp set when the sample was taken')
        out.append('# other choices: "log_time" (when the logger received it), "publish_time"')
    else:
        out.append(
            'source = "log_time"  # no header stamp found; "publish_time" is the other choice'
        )
    used: set[str] = set()
    unmapped = []
    for t in s["topics"]:
        for f in t["fields"]:
            sig = f["signal"]
            if csv and f["field"] == s["time_column"]:
                continue
            if (
                sig
                and sig not in used
                and not any(f["field"].startswith(p + ".") for p in t["stamps"])
            ):
                used.add(sig)
                out += ["", f"[signals.{sig}]"]
                if csv:
                    out.append(f'column = "{f["field"]}"')
                else:
                    out.append(f'topic = "{t["topic"]}"')
                    out.append(f'field = "{f["field"]}"')
                span = f"raw range {_fmt(f['min'])} .. {_fmt(f['max'])} at {_fmt(f['rate_hz'])} Hz"
                known = _scale_of(f["field"], sig)
                si = SIGNALS[sig][0]
                if known is not None:
                    out.append(
                        f"scale = {known[0]!r}  # {known[1]} -> {si} (the name's unit); {span};"
                        " check the sign"
                    )
                else:
                    out.append(f"scale = 1.0  # {span}: check the raw unit and the sign")
                out.append(f'unit = "{si}"')
            elif not any(f["field"].startswith(p + ".") for p in t["stamps"]):
                unmapped.append((t, f))
    if unmapped:
        out += ["", "# Other numeric fields (map them as [signals.<name>] if needed):"]
        for t, f in unmapped:
            where = f"column {f['field']!r}" if csv else f"{t['topic']} {f['field']}"
            out.append(
                f"#   {where}: {_fmt(f['min'])} .. {_fmt(f['max'])}, {_fmt(f['rate_hz'])} Hz"
            )
    if not used:
        where = ['# column = "load_kN"'] if csv else ['# topic = "/daq/sample"', '# field = "load.force"']
        out += [
            "",
            "# No " + ("column" if csv else "field") + " name looked like a canonical signal;"
            " an entry looks like:",
            "# [signals.f]",
            *where,
            "# scale = 1000.0",
            '# unit = "N"',
        ]
    return "\n".join(out) + "\n"


#: Time units a time column's name may state, as a map's ``[time] unit``.
_TIME_UNITS = {"s": "s", "sec": "s", "ms": "ms", "msec": "ms", "us": "us", "\u00b5s": "us",
               "\u03bcs": "us", "usec": "us", "ns": "ns"}  # fmt: skip


def _time_parts(column: str | None) -> tuple[str, str | None]:
    """A column's name without its time unit, lower case, and that unit as a map's
    ``[time] unit``: a suffix or a unit in brackets or parentheses (``time_ms``,
    ``Time [ms]``, ``t (s)`` -> ``("time", "ms")``, ``("time", "ms")``, ``("t", "s")``)."""
    name = (column or "").strip().lower()
    m = re.search(r"\s*[\[(]\s*(\S+?)\s*[\])]$", name) or re.search(r"[_\s-]([^\W\d_]+)$", name)
    if m and m.group(1) in _TIME_UNITS:
        return name[: m.start()].strip(" _-"), _TIME_UNITS[m.group(1)]
    return name, None


def _time_unit(column: str | None) -> str | None:
    """The unit a time column's name states (``time_ms``, ``Time [ms]`` -> ``ms``), else
    None."""
    return _time_parts(column)[1]
