"""The rigs shipped with forcetune (package data in ``forcetune/rig/data``)."""

from __future__ import annotations

import os
from importlib import resources
from pathlib import Path

from forcetune.errors import InputError
from forcetune.rig.file import parse_rig, read_rig_file
from forcetune.rig.rig import Rig

#: The rig used when none is named.
DEFAULT_RIG = "paper-case1"


def _data():
    return resources.files("forcetune.rig") / "data"


def bundled_rig_names() -> list[str]:
    """Names of the bundled rigs, sorted."""
    return sorted(p.name[: -len(".toml")] for p in _data().iterdir() if p.name.endswith(".toml"))


def bundled_rigs() -> dict[str, Rig]:
    """The bundled rigs by name."""
    return {name: load_bundled_rig(name) for name in bundled_rig_names()}


def load_bundled_rig(name: str) -> Rig:
    """A bundled rig by name.

    Raises
    ------
    InputError
        If there is no bundled rig of that name.
    """
    if name not in bundled_rig_names():
        raise InputError(
            f"unknown rig {name!r}: not a file, and not a bundled rig"
            f" ({', '.join(bundled_rig_names())})"
        )
    text = (_data() / f"{name}.toml").read_text(encoding="utf-8")
    return parse_rig(text, f"bundled:{name}")


def load_rig(name_or_path: str | os.PathLike) -> Rig:
    """A rig from a file path or a bundled rig's name.

    An existing file wins; a name with a path separator or a ``.toml`` suffix is always
    a path.

    Raises
    ------
    InputError
        Unknown name, missing file, or an invalid rig file.
    """
    if isinstance(name_or_path, Rig):
        return name_or_path
    text = os.fspath(name_or_path)
    path = Path(text)
    if path.exists() or path.suffix == ".toml" or os.sep in text or "/" in text:
        return read_rig_file(path)
    return load_bundled_rig(text)
