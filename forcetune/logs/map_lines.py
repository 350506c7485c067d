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
