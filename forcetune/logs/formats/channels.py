"""Files of named, uniformly sampled channels (RPC III, TDMS, HDF5) to a :class:`Log`.

The three readers (:mod:`~forcetune.logs.formats.rpc3`, :mod:`~forcetune.logs.formats.tdms`,
:mod:`~forcetune.logs.formats.hdf5`) each turn their file into :class:`RawChannel` objects
(the file's name, values in the file's own unit, the unit the file states, the sample
interval it states) and :func:`build_log` applies the one rule below.

Without a channel map
    The channels named by a canonical signal (``x_cmd``, ``x_p``, ``f``, ...: what
    forcetune writes) are read, and they must state the signal's SI unit (or none); a
    file without any such channel, or with one in another unit, is refused with the hint
    to write a map (``forcetune info LOG --suggest-map``).
With a channel map
    Each ``[signals.<name>]`` names its ``channel``; ``SI = raw * scale + offset``.  A
    ``raw_unit`` in the map must be the unit the file states.  When the map gives none,
    a file unit that :data:`UNIT_SCALES` knows and whose factor to SI is not the map's
    ``scale`` gives a warning naming the map line (a kN channel mapped with scale 1).
Time
    The map's default time source (``log_time``, or no ``[time]``) is the file's own
    sample interval (and start, where the file states one); a channel with no interval
    needs ``rate_hz`` in the map.  A time source naming a channel of the file reads its
    values as stamps (``unit`` s unless given) through the same time-base rule as CSV
    rows (:mod:`forcetune.logs.stamps`), which reports gaps and jitter.

Values the file holds as NaN or infinite are kept and reported (``nonfinite`` gaps);
nothing is interpolated.  The run metadata (HDF5 ``/metadata``, TDMS ``forcetune.*``
file properties) is checked against the signals and attachments as an MCAP log's is
(:mod:`forcetune.logs.run_metadata`).
"""

from __future__ import annotations

import math
import zlib
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from forcetune.errors import InputError
from forcetune.logs import run_metadata
from forcetune.logs.channel_map import ChannelMap, ChannelSpec
from forcetune.logs.log import SIGNALS, Event, Log, Signal
from forcetune.logs.stamps import fit_time_base, nonfinite_gaps, place
from forcetune.logs.suggest import suggest_hint

#: Factor to SI of the units a lab's files state (lower case keys; ``SI = raw * factor``).
UNIT_SCALES = {
    "m": ("m", 1.0), "mm": ("m", 1e-3), "um": ("m", 1e-6), "µm": ("m", 1e-6),
    "cm": ("m", 1e-2), "in": ("m", 0.0254), "inch": ("m", 0.0254),
    "n": ("N", 1.0), "kn": ("N", 1e3), "mn": ("N", 1e6), "lbf": ("N", 4.4482216152605),
    "kip": ("N", 4448.2216152605),
    "v": ("V", 1.0), "mv": ("V", 1e-3),
    "pa": ("Pa", 1.0), "kpa": ("Pa", 1e3), "mpa": ("Pa", 1e6), "bar": ("Pa", 1e5),
    "psi": ("Pa", 6894.757293168),
}  # fmt: skip


def channel_crc(texts: Sequence[str], stored: np.ndarray) -> int:
    """CRC-32 of a channel as forcetune writes it: the header texts its values depend on
    (name, unit, scale, rate, layout), one per line, then its stored samples' bytes.

    RPC III and TDMS have no checksum of their own; forcetune's writers add this one
    (RPC III ``FORCETUNE_CRC32.CHAN_n``, TDMS ``forcetune_crc32``) and its readers refuse
    a complete channel that fails it.
    """
    head = "\n".join(texts).encode("utf-8") + b"\n"
    return zlib.crc32(np.ascontiguousarray(stored).tobytes(), zlib.crc32(head))


def si_scale(unit: str | None) -> tuple[str, float] | None:
    """``(SI unit, factor)`` of a unit a file states, or None when unknown.

    ``mm`` -> ``("m", 0.001)``; case does not matter except for ``mN`` vs ``MN``
    (only ``MN``, meganewton, is listed; a lab logs no millinewtons).
    """
    if not unit:
        return None
    return UNIT_SCALES.get(unit.strip().lower())


@dataclass
class RawChannel:
    """One channel as its file holds it.

    Attributes
    ----------
    name : str
        Its name in the file (RPC III ``DESC.CHAN_n``, TDMS ``group/channel``, HDF5
        dataset path).
    values : ndarray of float64, shape (n,)
        In the file's own unit (an RPC III integer channel times its ``SCALE``).
    unit : str or None
        The unit the file states.
    rate_hz : float or None
        The sample rate the file states, Hz.
    t0_ns : int
        Time of the first sample the file states, ns (0 when it states none).
    aliases : tuple of str
        Other names a map may use for it (a TDMS channel's name without its group).
    """

    name: str
    values: np.ndarray
    unit: str | None
    rate_hz: float | None
    t0_ns: int = 0
    aliases: tuple[str, ...] = ()


@dataclass
class ChannelFile:
    """What a reader found in a file of channels.

    Attributes
    ----------
    path : str
    kind : str
        ``RPC III``, ``TDMS`` or ``HDF5`` (for messages).
    channels : list of RawChannel
    metadata : dict of str to str
    attachments : dict of str to bytes
    attachment_media_types : dict of str to str
    events : list of Event
    warnings : list of str
    sha256 : str
    """

    path: str
    kind: str
    channels: list[RawChannel]
    metadata: dict[str, str] = field(default_factory=dict)
    attachments: dict[str, bytes] = field(default_factory=dict)
    attachment_media_types: dict[str, str] = field(default_factory=dict)
    events: list[Event] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    sha256: str = ""

    def find(self, name: str, what: str) -> RawChannel:
        """The channel called ``name`` (or, if unique, with that alias).

        Raises
        ------
        InputError
            No such channel, or an alias shared by several (the message lists them).
        """
        for c in self.channels:
            if c.name == name:
                return c
        hits = [c for c in self.channels if name in c.aliases]
        if len(hits) == 1:
            return hits[0]
        have = ", ".join(repr(c.name) for c in self.channels) or "none"
        if hits:
            raise InputError(
                f"{self.path}: channel {name!r} ({what}) is in several groups"
                f" ({', '.join(repr(c.name) for c in hits)}); name it with its group"
            )
        raise InputError(f"{self.path}: no channel {name!r} ({what}); the file has: {have}")


def _uniform(cf: ChannelFile, raw: RawChannel, name: str, values, unit, rate_hz, where) -> Signal:
    if raw.values.size == 0:
        raise InputError(f"{cf.path}: channel {raw.name!r} ({name}) holds no samples (truncated?)")
    fs = raw.rate_hz if raw.rate_hz is not None else rate_hz
    if fs is None:
        raise InputError(
            f"{cf.path}: channel {raw.name!r} ({name}) states no sample interval; give"
            " rate_hz in the map (or a [time] source channel)"
        )
    if not (math.isfinite(fs) and fs > 0):
        raise InputError(f"{cf.path}: channel {raw.name!r} has a sample rate of {fs!r} Hz")
    gaps = nonfinite_gaps(values, raw.t0_ns, fs, f"{name} ({where})", raw.t0_ns)
    return Signal(name, values, fs, raw.t0_ns, unit, topic=raw.name, gaps=gaps)


def _unit_warning(cf: ChannelFile, spec: ChannelSpec, raw: RawChannel, src: str) -> str | None:
    known = si_scale(raw.unit)
    if known is None or known[0] != spec.unit:
        return None
    if math.isclose(known[1], spec.scale, rel_tol=1e-9):
        return None
    return (
        f"{cf.path}: channel {raw.name!r} is in {raw.unit!r} by the file (x {known[1]:g} to"
        f" {spec.unit}) but {src} signals.{spec.signal} has scale = {spec.scale:g}: check"
        " the scale"
    )


def _mapped(cf: ChannelFile, cmap: ChannelMap, warnings: list[str]) -> dict[str, Signal]:
    cmap.for_channels(cf.path, cf.kind)
    signals: dict[str, Signal] = {}
    for spec in cmap.signals.values():
        raw = cf.find(spec.channel, f"signal {spec.signal}")
        if spec.raw_unit is not None and raw.unit is not None and raw.unit != spec.raw_unit:
            raise InputError(
                f"{cf.path}: channel {raw.name!r} is in {raw.unit!r}, but {cmap.source}"
                f" signals.{spec.signal} has raw_unit = {spec.raw_unit!r} (its scale is for"
                " that unit)"
            )
        w = _unit_warning(cf, spec, raw, cmap.source) if spec.raw_unit is None else None
        if w:
            warnings.append(w)
        values = raw.values * spec.scale + spec.offset
        where = spec.where()
        ts = spec.time
        if ts.is_record_time:
            signals[spec.signal] = _uniform(
                cf, raw, spec.signal, values, spec.unit, ts.rate_hz, where
            )
            continue
        clock = cf.find(ts.source, "time channel")
        if clock.values.size != raw.values.size:
            raise InputError(
                f"{cf.path}: time channel {clock.name!r} has {clock.values.size} samples,"
                f" channel {raw.name!r} {raw.values.size}"
            )
        unit = ts.resolved_unit(csv=True)
        if unit == "stamp":
            raise InputError(
                f"{cmap.source}: signals.{spec.signal}: a time channel needs a unit (s, ms, us, ns)"
            )
        t = clock.values
        ok = np.isfinite(t)
        if not ok.any():
            raise InputError(f"{cf.path}: time channel {clock.name!r} holds no finite number")
        if not ok.all():
            warnings.append(
                f"{cf.path}: time channel {clock.name!r}: {int((~ok).sum())} sample(s) whose"
                " time is not finite; those samples are not used (they are missing)"
            )
        stamps = np.rint(t[ok] * ts.ns_per_unit(csv=True)).astype(np.int64)
        try:
            tb = fit_time_base(
                stamps, label=f"time channel {clock.name!r}", source=ts.describe(csv=True),
                rate_hz=ts.rate_hz,
            )  # fmt: skip
            sig, w = place(
                tb, spec.signal, values[ok], spec.unit, where=where, topic=raw.name,
                origin_ns=int(stamps.min()), copy=False,
            )  # fmt: skip
        except ValueError as exc:
            raise InputError(f"{cf.path}: {exc}") from None
        signals[spec.signal] = sig
        warnings.extend(f"{cf.path}: {x}" for x in w)
    return signals


def _canonical(cf: ChannelFile, warnings: list[str]) -> dict[str, Signal]:
    signals: dict[str, Signal] = {}
    for raw in cf.channels:
        sig = next((n for n in (raw.name, *raw.aliases) if n in SIGNALS), None)
        if sig is None:
            continue
        if sig in signals:
            raise InputError(
                f"{cf.path}: two channels are named {sig!r} ({signals[sig].topic!r},"
                f" {raw.name!r}); say which one in a channel map (--map FILE)"
            )
        si = SIGNALS[sig][0]
        if raw.values.size == 0:
            warnings.append(f"{cf.path}: channel {raw.name!r} holds no samples (truncated?)")
            continue
        if raw.unit not in (None, "", si):
            raise InputError(
                f"{cf.path}: channel {raw.name!r} is in {raw.unit!r}, not {si!r}; it needs its"
                f" scale in a channel map: {suggest_hint(cf.path)}"
            )
        signals[sig] = _uniform(cf, raw, sig, raw.values, si, None, f"channel {raw.name!r}")
    if not cf.channels:
        why = f" ({cf.warnings[0]})" if cf.warnings else ""
        raise InputError(f"{cf.path}: no numeric channel in this {cf.kind} file{why}")
    if not signals:
        names = ", ".join(repr(c.name) for c in cf.channels[:8]) or "none"
        more = f" and {len(cf.channels) - 8} more" if len(cf.channels) > 8 else ""
        raise InputError(
            f"{cf.path}: no channel named by a forcetune signal ({', '.join(SIGNALS)}) in this"
            f" {cf.kind} file (it has {names}{more}); {suggest_hint(cf.path)}"
        )
    return signals


def build_log(cf: ChannelFile, cmap: ChannelMap | None) -> Log:
    """The :class:`Log` of a file of channels (rule: module docstring).

    Parameters
    ----------
    cf : ChannelFile
    cmap : ChannelMap, optional

    Returns
    -------
    Log

    Raises
    ------
    InputError
        A channel the map names is missing, a stated unit contradicts the map, no
        canonical channel without a map, no sample interval.
    """
    warnings = list(cf.warnings)
    signals = _canonical(cf, warnings) if cmap is None else _mapped(cf, cmap, warnings)
    # The metadata the analysis would trust, checked against the signals and attachments
    # (forcetune.logs.run_metadata), as for MCAP logs.
    held = None if cmap is not None else list(signals)
    metadata, mw = run_metadata.cross_check(
        dict(cf.metadata), signals, held, cf.attachments, source=cf.path
    )
    warnings.extend(mw)
    return Log(
        signals,
        metadata=metadata,
        attachments=dict(cf.attachments),
        events=list(cf.events),
        warnings=warnings,
        source=cf.path,
        sha256=cf.sha256,
        attachment_media_types=dict(cf.attachment_media_types),
    )
