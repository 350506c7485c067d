"""Write a :class:`~forcetune.logs.Log` in any format forcetune writes: :func:`save_log`.

=======  ==========  =====================================================================
format   suffix      what is kept
=======  ==========  =====================================================================
mcap     ``.mcap``   everything (forcetune's block layout, :mod:`forcetune.logs.mcap`)
hdf5     ``.h5``     values (float64), rates, start times, metadata, attachments, events
tdms     ``.tdms``   values (float64), rates, start offsets, metadata
rpc      ``.rsp``    values as float32 (RPC III ``FLOATING_POINT``), one rate, common span
=======  ==========  =====================================================================

Every format reads back with :func:`~forcetune.logs.open_log` without a channel map.
"""

from __future__ import annotations

import os
from pathlib import Path

from forcetune.errors import InputError
from forcetune.logs.log import Log

#: Format -> default suffix.
LOG_FORMATS = {"mcap": ".mcap", "hdf5": ".h5", "tdms": ".tdms", "rpc": ".rsp"}
_BY_SUFFIX = {
    ".mcap": "mcap", ".h5": "hdf5", ".hdf5": "hdf5", ".tdms": "tdms",
    ".rsp": "rpc", ".tim": "rpc", ".rpc": "rpc",
}  # fmt: skip


def log_format(path: str | os.PathLike, fmt: str | None = None) -> str:
    """The format to write: ``fmt``, else the one of ``path``'s suffix, else ``mcap``.

    Raises
    ------
    InputError
        ``fmt`` is not one of :data:`LOG_FORMATS`.
    """
    if fmt is None:
        return _BY_SUFFIX.get(Path(path).suffix.lower(), "mcap")
    if fmt not in LOG_FORMATS:
        raise InputError(f"log format {fmt!r} is not one of {', '.join(LOG_FORMATS)}")
    return fmt


def save_log(
    log: Log,
    path: str | os.PathLike,
    fmt: str | None = None,
    *,
    force: bool = False,
    plot_decimate: int | None = None,
) -> Path:
    """Write ``log`` atomically in ``fmt`` (see :func:`log_format`).

    ``plot_decimate`` adds the per-sample plot topics of an MCAP log
    (:func:`~forcetune.logs.mcap.writer.write_log`); other formats hold every sample anyway.

    Raises
    ------
    InputError
        An unknown format, a log the format cannot hold, plot topics asked of another
        format than MCAP, or ``path`` exists and ``force`` is false.
    """
    fmt = log_format(path, fmt)
    if plot_decimate is not None and fmt != "mcap":
        raise InputError(
            f"per-sample plot topics (--foxglove) are an MCAP feature; {path} is written as {fmt}"
        )
    if fmt == "hdf5":
        from forcetune.logs.formats.hdf5 import write_log_hdf5

        return write_log_hdf5(log, path, force=force)
    if fmt == "tdms":
        from forcetune.logs.formats.tdms import write_log_tdms

        return write_log_tdms(log, path, force=force)
    if fmt == "rpc":
        from forcetune.logs.formats.rpc3 import write_log_rpc3

        return write_log_rpc3(log, path, force=force)
    from forcetune.logs.mcap.writer import write_log

    return write_log(log, path, force=force, plot_decimate=plot_decimate)
