"""Drive directories: what ``forcetune drive`` and ``forcetune iterate`` write and read.

A drive directory holds four files, written together (all or none) and never over
existing files without ``force``:

``drive.csv``
    The signal the rig plays: ``time_s,x_cmd_m`` (position drive) or ``time_s,f_des_N``
    (force drive), one row per outer-loop sample, from rest to rest.
``drive.drv``
    The same signal as an RPC III drive file for the controller's playback
    (``TIME_TYPE`` DRIVE, one channel ``x_cmd`` in m or ``f_des`` in N, ``FLOATING_POINT``:
    each value its nearest float32; :mod:`forcetune.logs.formats.rpc3`).
``drive.npz``
    The same signal (``time_s``, ``x_cmd`` or ``f_des``) and what iteration needs: the
    desired force over the drive (``f_target``), the predicted force, the model's
    responses on the FFT grid (``response_force``, ``response_piston``,
    ``response_command``) and, for an iterated drive, the drive and measured force it was
    made from (``basis_signal``, ``basis_force``).
``drive.json``
    The definition and summary (``format = "forcetune.drive/1"``): kind, layout, band,
    rig limits and the margins, the predicted force error, the history and models it
    came from (with SHA-256), the measured runs of earlier iterations and their
    verdicts, and the SHA-256 of ``drive.npz`` (a directory whose files do not belong
    together is refused).
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import zipfile
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np

from forcetune import __version__
from forcetune.drive.band import DriveBand
from forcetune.drive.drive import Drive
from forcetune.drive.force_error import force_error
from forcetune.drive.layout import DriveLayout
from forcetune.drive.limits import LimitPeak
from forcetune.drive.response import KINDS, SIGNAL, DriveResponse
from forcetune.errors import InputError
from forcetune.fileio import check_new, json_count, json_number, jsonable, read_json, write_outputs

FORMAT = "forcetune.drive/1"
FILES = {"json": "drive.json", "csv": "drive.csv", "npz": "drive.npz", "rpc": "drive.drv"}


def drive_paths(directory: str | os.PathLike) -> dict[str, Path]:
    """The files of a drive directory, by role."""
    d = Path(directory)
    return {k: d / v for k, v in FILES.items()}


def _csv_bytes(drive: Drive) -> bytes:
    """``time_s,<signal>_<unit>`` rows (``%.10g`` s, ``%.12g`` SI)."""
    rows = [f"time_s,{drive.signal_name}_{drive.unit}"]
    rows += [
        f"{t:.10g},{v:.12g}"
        for t, v in zip(drive.time().tolist(), drive.signal.tolist(), strict=True)
    ]
    return ("\n".join(rows) + "\n").encode("ascii")


def _npz_bytes(drive: Drive) -> bytes:
    arrays = {
        "time_s": drive.time(),
        drive.signal_name: drive.signal,
        "f_target": drive.f_target,
        "predicted_force": drive.predicted_force,
        "response_force": drive.response.force,
        "response_piston": drive.response.piston,
        "response_command": drive.response.command,
    }
    if drive.basis is not None:
        arrays["basis_signal"], arrays["basis_force"] = drive.basis
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    return buf.getvalue()


def drive_definition(drive: Drive, npz_sha256: str) -> dict[str, Any]:
    """The JSON content of ``drive.json``."""
    return {
        "format": FORMAT,
        **drive.summary(),
        "files": {"csv": FILES["csv"], "npz": FILES["npz"], "rpc": FILES["rpc"]},
        "npz_sha256": npz_sha256,
        "toolkit_version": __version__,
    }


def save_drive(
    drive: Drive,
    directory: str | os.PathLike,
    *,
    force: bool = False,
    inputs: list[str | os.PathLike] | tuple = (),
) -> list[Path]:
    """Write a drive directory atomically (all four files or none).

    Parameters
    ----------
    drive : Drive
    directory : path-like
        Created if missing.
    force : bool
        Replace existing drive files.
    inputs : sequence of path-like
        Files the command read: never replaced, even with ``force``.

    Raises
    ------
    InputError
        A file exists (without ``force``), is an input, or the directory is a file.
    """
    d = Path(directory)
    if d.exists() and not d.is_dir():
        raise InputError(f"{d} is not a directory")
    paths = drive_paths(d)
    check_new(paths.values(), force, inputs=inputs)
    npz = _npz_bytes(drive)
    digest = hashlib.sha256(npz).hexdigest()
    text = json.dumps(jsonable(drive_definition(drive, digest)), indent=2) + "\n"
    csv = _csv_bytes(drive)
    from forcetune.logs.formats.rpc3 import rpc3_bytes

    chans = [(drive.signal_name, drive.signal, drive.unit)]
    rpc = rpc3_bytes(chans, drive.sample_rate_hz, time_type="DRIVE")
    return write_outputs(
        {
            paths["json"]: _write(text.encode("utf-8")),
            paths["csv"]: _write(csv),
            paths["npz"]: _write(npz),
            paths["rpc"]: _write(rpc),
        },
        force=force,
    )


def _write(data: bytes):
    def write(fh: BinaryIO) -> None:
        fh.write(data)

    return write


def _array(z, key: str, src: str, n: int | None, complex_ok: bool = False) -> np.ndarray:
    if key not in z:
        raise InputError(f"{src}: no array {key!r}")
    a = np.asarray(z[key])
    kinds = "fc" if complex_ok else "f"
    if a.dtype.kind not in kinds or a.ndim != 1 or (n is not None and a.size != n):
        raise InputError(f"{src}: {key!r} is not a 1-D float array of {n} values")
    if not np.all(np.isfinite(a)):
        raise InputError(f"{src}: {key!r} holds non-finite values")
    return a


def load_drive(directory: str | os.PathLike) -> Drive:
    """Read a drive directory written by :func:`save_drive`.

    Raises
    ------
    InputError
        A missing directory or file, another format, a ``drive.npz`` that does not
        belong to ``drive.json``, or inconsistent arrays (one line each).
    """
    d = Path(directory)
    if not d.is_dir():
        raise InputError(
            f"drive directory {d} does not exist" if not d.exists() else f"{d} is not a directory"
        )
    paths = drive_paths(d)
    meta = read_json(paths["json"], "drive definition")
    src = str(paths["json"])
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        got = meta.get("format") if isinstance(meta, dict) else type(meta).__name__
        raise InputError(f"{src}: not a {FORMAT} file (format is {got!r})")
    try:
        raw = paths["npz"].read_bytes()
    except FileNotFoundError:
        raise InputError(
            f"{paths['npz']} is missing (a drive directory has drive.json and drive.npz)"
        ) from None
    if hashlib.sha256(raw).hexdigest() != meta.get("npz_sha256"):
        raise InputError(f"{paths['npz']} does not belong to {src} (its SHA-256 differs)")
    try:
        kind = meta["kind"]
        if kind not in KINDS:
            raise ValueError(f"kind = {kind!r} is not one of {', '.join(KINDS)}")
        lay = meta["layout"]
        layout = DriveLayout(
            json_number(meta, "sample_rate_hz"),
            *(json_count(lay, k) for k in ("lead", "record", "tail", "fade", "fade_in", "n_fft")),
        )
        lo, hi = meta["band_hz"]
        band = DriveBand(float(lo), float(hi), json_number(meta, "rolloff_end_hz"))
        iteration = json_count(meta, "iteration")
        gain = meta.get("gain")
        gain = None if gain is None else json_number(meta, "gain")
        rig_limits = {k: json_number(meta["rig_limits"], k) for k in meta["rig_limits"]}
        runs = tuple(meta.get("runs") or ())
        limits = [
            LimitPeak(p["quantity"], p["signal"], float(p["value"]), float(p["limit"]), p["unit"],
                      float(p["time_s"]), layout.lead / layout.sample_rate_hz, bool(p["predicted"]))
            for p in meta.get("limits") or ()
        ]  # fmt: skip
    except KeyError as exc:
        raise InputError(f"{src}: missing key {exc.args[0]!r}") from None
    except (TypeError, ValueError) as exc:
        raise InputError(f"{src}: invalid value ({exc})") from None
    name = SIGNAL[kind][0]
    npz_src = str(paths["npz"])
    try:
        with np.load(io.BytesIO(raw), allow_pickle=False) as z:
            n, k = layout.samples, layout.n_fft // 2 + 1
            signal = _array(z, name, npz_src, n)
            target = _array(z, "f_target", npz_src, n)
            pred = _array(z, "predicted_force", npz_src, n)
            resp = DriveResponse(
                kind,
                *(
                    _array(z, f"response_{p}", npz_src, k, True)
                    for p in ("force", "piston", "command")
                ),
            )
            basis = None
            if "basis_signal" in z:
                basis = (
                    _array(z, "basis_signal", npz_src, n),
                    _array(z, "basis_force", npz_src, n),
                )
    except (OSError, ValueError, zipfile.BadZipFile) as exc:
        raise InputError(f"{npz_src}: not a readable NPZ file ({exc})") from None
    predicted = force_error(pred[layout.record_slice], target[layout.record_slice],
                            layout.sample_rate_hz, band.f_hi_hz, source="predicted force")  # fmt: skip
    return Drive(
        kind=kind, signal=signal, f_target=target, layout=layout, band=band, response=resp,
        predicted_force=pred, predicted=predicted, limits=limits, rig_limits=rig_limits,
        iteration=iteration, gain=gain, retry=bool(meta.get("retry", False)), runs=runs,
        basis=basis, provenance=dict(meta.get("provenance") or {}),
        warnings=tuple(meta.get("warnings") or ()),
    )  # fmt: skip
