"""HDF5 files (``.h5``, ``.hdf5``), read and written with h5py.

forcetune's layout (``format = "forcetune.hdf5_log/1"``, what :func:`write_log_hdf5`
writes)::

    /                      attrs: format, events (JSON list of events)
    /signals/<name>        float64 (n,), chunked with Fletcher-32 checksums;
                           attrs: unit, sample_rate_hz, t0_ns (int64)
    /metadata              attrs: the run metadata (forcetune.run), strings
    /attachments/<name>    opaque bytes (the rig, excitation, coefficient files);
                           attr media_type

A chunk of values damaged in the file fails its checksum: the file is refused, never
read as other numbers.  Values, the sample rate, the start time, metadata, attachments
and events read back identical (per-sample time stamps and gap records other than NaN values are not
written).

Other HDF5 files: every numeric dataset of one or two dimensions is offered, by its path
(``/daq/load``; ``/daq/data[2]`` is column 2 of a 2-D dataset of shape (n, k)), with the
unit of its ``unit`` / ``units`` / ``unit_string`` attribute, and the sample rate of its
``sample_rate_hz`` / ``sample_rate`` / ``fs`` attribute, or ``1 /`` its ``dt`` /
``delta_t`` / ``wf_increment`` attribute (on the dataset or its group).  A file h5py
cannot open (not HDF5, truncated, damaged) is an :class:`~forcetune.errors.InputError`,
and so is a dataset it cannot read.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
from pathlib import Path

import numpy as np

from forcetune.errors import InputError
from forcetune.fileio import atomic_write
from forcetune.logs.channel_map import ChannelMap
from forcetune.logs.formats.channels import ChannelFile, RawChannel, build_log
from forcetune.logs.log import Event, Log

SUFFIXES = (".h5", ".hdf5", ".hdf")
MAGIC = b"\x89HDF\r\n\x1a\n"
FORMAT = "forcetune.hdf5_log/1"
_UNIT_ATTRS = ("unit", "units", "unit_string")
_RATE_ATTRS = ("sample_rate_hz", "sample_rate", "fs")
_STEP_ATTRS = ("dt", "delta_t", "wf_increment")


def is_hdf5(head: bytes) -> bool:
    """Whether the first bytes of a file are the HDF5 signature (no user block)."""
    return head[:8] == MAGIC


def _text(v) -> str:
    return v.decode("utf-8", "replace") if isinstance(v, bytes) else str(v)


def _attr(objs, names) -> object | None:
    for o in objs:
        for n in names:
            if n in o.attrs:
                return o.attrs[n]
    return None


def _rate(objs) -> float | None:
    v = _attr(objs, _RATE_ATTRS)
    try:
        if v is not None:
            return float(np.asarray(v).reshape(-1)[0])
        step = _attr(objs, _STEP_ATTRS)
        if step is not None:
            dt = float(np.asarray(step).reshape(-1)[0])
            rate = 1.0 / dt if dt > 0 else None
            if rate is not None and abs(rate - round(rate)) <= 1e-9 * rate:
                rate = float(round(rate))
            return rate
    except (TypeError, ValueError, IndexError):
        return None
    return None


def _datasets(f) -> list:
    import h5py

    out = []

    def visit(_, obj) -> None:
        if isinstance(obj, h5py.Dataset) and obj.dtype.kind in "iuf" and obj.ndim in (1, 2):
            out.append(obj)

    f.visititems(visit)
    return out


def _own(f, name: str) -> ChannelFile:
    """A file in forcetune's layout."""
    chans = []
    for key, ds in f["signals"].items():
        a = ds.attrs
        try:
            values = ds[()].astype(np.float64, copy=False)
        except OSError as exc:  # a Fletcher-32 checksum failed, or a chunk is cut off
            raise InputError(
                f"{name}: dataset {ds.name} cannot be read (damaged file: {exc})"
            ) from None
        chans.append(
            RawChannel(
                key, values, _text(a["unit"]),
                float(a["sample_rate_hz"]), int(a["t0_ns"]),
            )
        )  # fmt: skip
    meta = {k: _text(v) for k, v in f["metadata"].attrs.items()} if "metadata" in f else {}
    att, media = {}, {}
    for key, ds in f["attachments"].items() if "attachments" in f else []:
        att[key] = ds[()].tobytes()
        if "media_type" in ds.attrs:
            media[key] = _text(ds.attrs["media_type"])
    events = [Event.from_dict(e) for e in json.loads(_text(f.attrs.get("events", "[]")))]
    return ChannelFile(name, "HDF5", chans, meta, att, media, events)


def _foreign(f, name: str) -> ChannelFile:
    chans = []
    for ds in _datasets(f):
        objs = (ds, ds.parent)
        unit = _attr(objs, _UNIT_ATTRS)
        unit = _text(unit) if unit is not None else None
        rate = _rate(objs)
        a = ds[()]
        if a.ndim == 1:
            chans.append(RawChannel(ds.name, a.astype(np.float64), unit, rate, 0, (ds.name[1:],)))
        else:
            for j in range(a.shape[1]):
                col = f"{ds.name}[{j}]"
                v = a[:, j].astype(np.float64)
                chans.append(RawChannel(col, v, unit, rate, 0, (col[1:],)))
    return ChannelFile(name, "HDF5", chans)


def read_hdf5_channels(path: str | os.PathLike) -> ChannelFile:
    """The channels of an HDF5 file (forcetune's layout or any other).

    Raises
    ------
    InputError
        Missing file, not HDF5, a file or dataset h5py cannot read, a forcetune file
        whose layout is broken.
    """
    import h5py

    name = str(path)
    p = Path(path)
    if not p.is_file():
        raise InputError(f"{name}: no such file")
    data = p.read_bytes()
    try:
        with h5py.File(io.BytesIO(data), "r") as f:
            own = _text(f.attrs.get("format", "")) == FORMAT
            try:
                cf = _own(f, name) if own else _foreign(f, name)
            except InputError:
                raise
            except (KeyError, ValueError, TypeError) as exc:
                if not own:
                    raise
                raise InputError(f"{name}: broken {FORMAT} layout ({exc})") from None
    except InputError:
        raise
    except Exception as exc:  # h5py raises OSError, KeyError, RuntimeError on damage
        raise InputError(
            f"{name}: not a readable HDF5 file ({type(exc).__name__}: {exc})"
        ) from None
    cf.sha256 = hashlib.sha256(data).hexdigest()
    return cf


def read_hdf5(path: str | os.PathLike, channel_map: ChannelMap | None = None) -> Log:
    """Read an HDF5 file (rules: module docstring and
    :mod:`~forcetune.logs.formats.channels`).

    Raises
    ------
    InputError
    """
    return build_log(read_hdf5_channels(path), channel_map)


def write_log_hdf5(log: Log, path: str | os.PathLike, *, force: bool = False) -> Path:
    """Write ``log`` in forcetune's HDF5 layout (module docstring), atomically.

    Raises
    ------
    InputError
        No signals, or ``path`` exists and ``force`` is false.
    """
    import h5py

    if not log.signals:
        raise InputError(f"{log.name}: no signals to write")
    with atomic_write(path, force) as fh, h5py.File(fh, "w") as f:
        f.attrs["format"] = FORMAT
        f.attrs["events"] = json.dumps([e.to_dict() for e in log.events])
        sig = f.create_group("signals", track_order=True)  # read back in order
        for s in log.signals.values():
            ds = sig.create_dataset(
                s.name, data=np.asarray(s.values, np.float64), chunks=True, fletcher32=True
            )
            ds.attrs["unit"] = s.unit
            ds.attrs["sample_rate_hz"] = float(s.sample_rate_hz)
            ds.attrs["t0_ns"] = np.int64(s.t0_ns)
        meta = f.create_group("metadata", track_order=True)
        for k, v in log.metadata.items():
            meta.attrs[str(k)] = str(v)
        att = f.create_group("attachments", track_order=True)
        for k, v in log.attachments.items():
            raw = v.encode("utf-8") if isinstance(v, str) else bytes(v)
            ds = att.create_dataset(k, data=np.void(raw))
            media = log.attachment_media_types.get(k)
            if media:
                ds.attrs["media_type"] = media
    return Path(path)
