"""The run metadata of a log (``forcetune.run``), checked against what the log itself shows.

Metadata is text a logger wrote about the run.  The analysis would trust some of it --
the sample rate, the mode (which decides whether tracking scores J1-J3 are computed),
the excitation and the rig -- so every such key is compared with what the signals and
the CRC-checked attachments show:

``sample_rate_hz``
    A number (:mod:`forcetune.number_text`) equal to the sample rate of every signal
    (relative tolerance ``rate_tolerance``).
``mode``
    ``position`` or ``force``; a force run logs ``f_des``, a position run does not unless
    it is a drive whose metadata names its ``method`` (the force target is then logged).
``excitation_id``
    The ``id`` of the attached excitation definition, if there is one.
``rig``
    The ``name`` of the attached rig file, if it has one.

A key that fails its check is not kept: the signals or attachments hold, and a warning
names the key, its value and what it disagrees with.  Nothing is chosen in silence.
"""

from __future__ import annotations

import json
import tomllib
from collections.abc import Iterable

from forcetune.logs.log import (
    EXCITATION_ATTACHMENT,
    METHOD_METADATA,
    RIG_ATTACHMENT,
    RUN_METADATA,
    Signal,
)
from forcetune.number_text import parse_number

#: Modes a run can have.
MODES = ("position", "force")


def flatten(records: Iterable) -> dict[str, str]:
    """The metadata records of a file as one dict.

    Keys of the ``forcetune.run`` record as they are, those of any other record as
    ``"<record>.<key>"``; the first occurrence of a key is kept.

    Parameters
    ----------
    records : iterable of mcap.records.Metadata
    """
    out: dict[str, str] = {}
    for m in records:
        prefix = "" if m.name == RUN_METADATA else f"{m.name}."
        for k, v in m.metadata.items():
            out.setdefault(prefix + k, v)
    return out


def _attached(attachments: dict[str, bytes], name: str, parse):
    data = attachments.get(name)
    if data is None:
        return None
    try:
        doc = parse(data.decode("utf-8"))
    except (UnicodeDecodeError, ValueError, tomllib.TOMLDecodeError):
        return None
    return doc if isinstance(doc, dict) else None


def cross_check(
    metadata: dict[str, str],
    signals: dict[str, Signal],
    channels: Iterable[str] | None,
    attachments: dict[str, bytes],
    *,
    source: str,
    rate_tolerance: float = 1e-6,
) -> tuple[dict[str, str], list[str]]:
    """Keep the metadata keys the log confirms (rules: module docstring).

    Parameters
    ----------
    metadata : dict of str to str
        As read (:func:`flatten`).
    signals : dict of str to Signal
        The signals read.
    channels : iterable of str or None
        Names of every signal the file holds (read or not: a reader may have been asked
        for a few); None when that is not known (a channel map names only some of a
        foreign file's fields): then only a read ``f_des`` counts against ``mode``.
    attachments : dict of str to bytes
        The attachments that passed their CRC.
    source : str
        File name, for the warnings.
    rate_tolerance : float
        Relative difference between the metadata's rate and a signal's that is still
        the same rate (per-sample readers fit rates to stamps: pass their tolerance).

    Returns
    -------
    metadata : dict of str to str
        Without the keys that failed.
    warnings : list of str
    """
    out = dict(metadata)
    warnings: list[str] = []

    def reject(key: str, why: str) -> None:
        warnings.append(
            f"{source}: run metadata {key} = {metadata[key]!r} {why}; the metadata value is"
            " not used"
        )
        del out[key]

    if "sample_rate_hz" in metadata:
        try:
            rate = parse_number(metadata["sample_rate_hz"], what="sample_rate_hz")
            if rate <= 0:
                raise ValueError("not positive")
        except ValueError:
            reject("sample_rate_hz", "is not a positive number")
        else:
            off = [
                s
                for s in signals.values()
                if abs(s.sample_rate_hz - rate) > rate_tolerance * max(rate, s.sample_rate_hz)
            ]
            if off:
                reject(
                    "sample_rate_hz",
                    f"disagrees with the signals ({off[0].name} is sampled at"
                    f" {off[0].sample_rate_hz:.9g} Hz)",
                )
    if "mode" in metadata:
        mode = metadata["mode"]
        has_f_des = "f_des" in (set(signals) if channels is None else set(channels))
        drive = mode == "position" and bool(metadata.get(METHOD_METADATA))
        if mode not in MODES:
            reject("mode", f"is not one of {', '.join(MODES)}")
        elif (mode == "force") != has_f_des and not drive and (has_f_des or channels is not None):
            reject(
                "mode",
                "disagrees with the signals (a force run logs f_des, a position run does not;"
                f" this log {'has' if has_f_des else 'has no'} f_des)",
            )
    if "excitation_id" in metadata:
        doc = _attached(attachments, EXCITATION_ATTACHMENT, json.loads)
        if doc is not None and "id" in doc and doc["id"] != metadata["excitation_id"]:
            reject(
                "excitation_id",
                f"disagrees with the attached excitation definition (id {doc['id']!r})",
            )
    if "rig" in metadata:
        doc = _attached(attachments, RIG_ATTACHMENT, tomllib.loads)
        if doc is not None and "name" in doc and doc["name"] != metadata["rig"]:
            reject("rig", f"disagrees with the attached rig file (name {doc['name']!r})")
    return out, warnings
