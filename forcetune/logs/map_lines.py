"""Where a signal comes from, for messages that point at a channel map's line.

A check that finds a signal read in the wrong unit or with the wrong sign names the
line of the channel map to correct (``map.toml line 27: [signals.f] scale = 1000.0``);
for a forcetune log read without a map, the logger's channel.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from pathlib import Path

from forcetune.logs.channel_map import ChannelMap

_SECTION = re.compile(r"^\s*\[\s*([^\]]+?)\s*\]")
_KEY = re.compile(r"^\s*([A-Za-z_][A-Za-z0-9_-]*)\s*=")


def _find(lines: list[str], signal: str) -> tuple[int | None, dict[str, int]]:
    """Line (1-based) of ``[signals.<signal>]`` and of each key in it."""
    start, keys, inside = None, {}, False
    for i, line in enumerate(lines, 1):
        m = _SECTION.match(line)
        if m:
            inside = m.group(1).replace('"', "").replace(" ", "") == f"signals.{signal}"
            if inside:
                start = i
            continue
        k = _KEY.match(line)
        if inside and k:
            keys[k.group(1)] = i
    return start, keys


def map_origin(channel_map: ChannelMap | None) -> Callable[[str], str]:
    """``origin(signal)``: the map lines of a signal (its field or column and scale).

    Parameters
    ----------
    channel_map : ChannelMap or None
        The map the logs were read with; ``None`` for forcetune's own logs.
    """
    if channel_map is None:
        return lambda name: f"the logger's channel /rig/{name} (its unit and scale)"
    try:
        text = Path(channel_map.source).read_text(encoding="utf-8").splitlines()
    except (OSError, UnicodeDecodeError):
        text = []
    src = channel_map.source

    def origin(name: str) -> str:
        spec = channel_map.signals.get(name)
        if spec is None:
            return f"{src}: no [signals.{name}]"
        start, keys = _find(text, name)
        where = spec.where()
        if start is None:
            return f"{src} [signals.{name}] ({where}, scale {spec.scale:g})"
        if "scale" in keys:
            return f"{src} line {keys['scale']}: [signals.{name}] scale = {spec.scale:g} ({where})"
        return f"{src} line {start}: [signals.{name}] ({where}), no scale line (1)"

    return origin


#: Units a column or field name may end with: token -> (quantity, SI value of one unit).
NAME_UNITS = {
    "m": ("length", 1.0),
    "mm": ("length", 1e-3),
    "cm": ("length", 1e-2),
    "um": ("length", 1e-6),
    "in": ("length", 0.0254),
    "inch": ("length", 0.0254),
    "N": ("force", 1.0),
    "kN": ("force", 1e3),
    "MN": ("force", 1e6),
    "lbf": ("force", 4.44822),
    "kip": ("force", 4448.22),
    "Pa": ("pressure", 1.0),
    "kPa": ("pressure", 1e3),
    "MPa": ("pressure", 1e6),
    "bar": ("pressure", 1e5),
    "psi": ("pressure", 6894.76),
    "V": ("voltage", 1.0),
    "mV": ("voltage", 1e-3),
}

#: The quantity of each canonical signal.
SIGNAL_QUANTITY = {
    "x_cmd": "length",
    "x_p": "length",
    "x_st": "length",
    "f": "force",
    "f_des": "force",
    "dp": "pressure",
    "u": "voltage",
}

_TOKENS = re.compile(r"[A-Za-z]+")


def name_unit(name: str) -> str | None:
    """The unit a column or field name ends with (``force_kN`` -> ``kN``), if any."""
    tokens = _TOKENS.findall(name)
    if len(tokens) < 2:  # a bare "m" or "N" is a name, not a unit
        return None
    return tokens[-1] if tokens[-1] in NAME_UNITS else None


def name_unit_warnings(channel_map: ChannelMap | None) -> list[str]:
    """Map entries whose scale disagrees with the unit their column or field name states.

    ``[signals.f] column = "force_kN"`` with ``scale = 1`` reads kilonewtons as newtons:
    the name says the scale to SI is 1000.  A scale within 10 % of the name's (the sign
    aside) agrees; a name in a unit of another quantity than the signal's (a length
    column for ``f``) is named too.
    """
    if channel_map is None:
        return []
    origin = map_origin(channel_map)
    out = []
    for name, spec in channel_map.signals.items():
        raw = spec.column if spec.column is not None else getattr(spec.field, "text", None)
        unit = name_unit(raw or "")
        want = SIGNAL_QUANTITY.get(name)
        if unit is None or want is None:
            continue
        quantity, si = NAME_UNITS[unit]
        if quantity != want:
            out.append(
                f"{name} is a {want} but its source {raw!r} is named in {unit} (a {quantity}):"
                f" is it the right column or field? ({origin(name)})"
            )
        elif not (abs(abs(spec.scale) / si - 1) <= 0.1):
            out.append(
                f"{name} reads {raw!r}, in {unit} by its name, with scale {spec.scale:g}; {unit}"
                f" to SI is {si:g}: check the scale ({origin(name)})"
            )
    return out
