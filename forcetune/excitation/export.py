"""Excitation files: the JSON definition and the signal as CSV, NPZ, MATLAB, RPC III drive
files, MCAP and PNG.

``rpc`` writes ``STEM.drv``, an RPC III drive file (``TIME_TYPE`` DRIVE, one channel named
by the signal, ``x_cmd`` in m or ``f_des`` in N) in ``FLOATING_POINT``: each value is its
nearest float32 (relative error at most 2^-24 = 6e-8).  ``rpc16`` writes ``STEM.i16.drv``
in ``SHORT_INTEGER``: ``SCALE = peak / 32752``, every value within half a step
(``SCALE / 2``: 1.5e-5 of the peak) of the designed one
(:mod:`forcetune.logs.formats.rpc3`).  ``mcap`` writes ``STEM.mcap`` in forcetune's log
layout: the signal, the run metadata (mode, excitation id, sample rate) and the definition
attached; values float64, identical.
"""

from __future__ import annotations

import io
import os
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import BinaryIO

import numpy as np

from forcetune.errors import InputError
from forcetune.excitation.multisine import Multisine
from forcetune.excitation.spectrum import period_spectrum
from forcetune.fileio import write_outputs
from forcetune.plotting import envelope, new_figure

#: Signal formats and the suffix each adds to the stem.
SUFFIXES = {
    "csv": ".csv", "npz": ".npz", "mat": ".mat", "rpc": ".drv", "rpc16": ".i16.drv",
    "mcap": ".mcap",
}  # fmt: skip
SIGNAL_FORMATS = tuple(SUFFIXES)
#: What ``forcetune excite`` writes unless told otherwise.
DEFAULT_FORMATS = ("csv", "npz", "mat")


def _csv(ms: Multisine) -> Callable[[BinaryIO], None]:
    def write(fh: BinaryIO) -> None:
        data = np.column_stack([ms.time(), ms.signal()])
        buf = io.StringIO()
        np.savetxt(
            buf,
            data,
            fmt=("%.10g", "%.12g"),
            delimiter=",",
            header=f"time_s,{ms.signal_name}_{ms.unit}",
            comments="",
        )
        fh.write(buf.getvalue().encode("ascii"))

    return write


def _npz(ms: Multisine) -> Callable[[BinaryIO], None]:
    def write(fh: BinaryIO) -> None:
        np.savez(
            fh,
            time_s=ms.time(),
            **{ms.signal_name: ms.signal()},
            sample_rate_hz=ms.sample_rate_hz,
            definition=np.array(ms.to_json()),
        )

    return write


def _mat(ms: Multisine) -> Callable[[BinaryIO], None]:
    def write(fh: BinaryIO) -> None:
        from scipy.io import savemat

        savemat(
            fh,
            {
                "time_s": ms.time()[:, None],
                ms.signal_name: ms.signal()[:, None],
                "sample_rate_hz": ms.sample_rate_hz,
                "lines_hz": ms.frequencies_hz[:, None],
                "amplitudes": ms.amplitudes[:, None],
                "phases_rad": ms.phases[:, None],
                "definition": ms.to_json(),
            },
            do_compression=True,
        )

    return write


def _rpc(ms: Multisine, data_type: str) -> Callable[[BinaryIO], None]:
    def write(fh: BinaryIO) -> None:
        from forcetune.logs.formats.rpc3 import rpc3_bytes

        chans = [(ms.signal_name, ms.signal(), ms.unit)]
        fh.write(rpc3_bytes(chans, ms.sample_rate_hz, data_type=data_type, time_type="DRIVE"))

    return write


def _mcap(ms: Multisine) -> Callable[[BinaryIO], None]:
    def write(fh: BinaryIO) -> None:
        from forcetune import __version__
        from forcetune.logs.log import EXCITATION_ATTACHMENT, Log, Signal
        from forcetune.logs.mcap.writer import write_log_to

        sig = Signal(ms.signal_name, ms.signal(), ms.sample_rate_hz, 0, ms.unit)
        meta = {
            "mode": ms.kind, "excitation_id": ms.id,
            "sample_rate_hz": repr(float(ms.sample_rate_hz)), "toolkit_version": __version__,
        }  # fmt: skip
        log = Log({sig.name: sig}, meta, {EXCITATION_ATTACHMENT: ms.to_json().encode()})
        write_log_to(log, fh)

    return write


def _png(ms: Multisine) -> Callable[[BinaryIO], None]:
    def write(fh: BinaryIO) -> None:
        plot_excitation(ms).savefig(fh, format="png", dpi=110)

    return write


def plot_excitation(ms: Multisine):
    """Figure of the time signal and the amplitude spectrum of one measured period.

    The time signal is drawn through its min/max envelope
    (:func:`forcetune.plotting.envelope`), so a long file makes a lean vector figure.

    Returns
    -------
    matplotlib.figure.Figure
    """
    fig, (ax_t, ax_f) = new_figure((9, 6.5), 2, 1)
    t, x = ms.time(), ms.signal()
    ax_t.plot(*envelope(t, x), lw=0.5, color="C0")
    for edge in (ms.measured_start, ms.measured_stop):
        ax_t.axvline(edge / ms.sample_rate_hz, color="0.5", ls="--", lw=0.8)
    ax_t.set_xlabel("time (s)")
    ax_t.set_ylabel(f"{ms.signal_name} ({ms.unit})")
    ax_t.set_title(
        f"{ms.id}: {ms.lines.size} lines, crest factor {ms.crest_factor:.3f}"
        f" (inter-sample {ms.crest_factor_intersample:.3f})"
    )
    sp = period_spectrum(ms)
    other, lines = ~sp.excited, sp.excited
    ax_f.semilogy(sp.f_hz[other], sp.amplitude[other], ".", ms=2, color="0.6", label=sp.OTHER_LABEL)
    ax_f.semilogy(sp.f_hz[lines], sp.amplitude[lines], "o", ms=3, color="C1", label="excited lines")
    ax_f.set_ylim(0.5 * sp.floor, 2 * float(np.max(sp.amplitude[lines])))
    ax_f.set_xlabel("frequency (Hz)")
    ax_f.set_ylabel(f"amplitude ({ms.unit})")
    # Above the axes, outside them: inside, the legend covered lines.
    ax_f.legend(loc="lower left", bbox_to_anchor=(0.0, 1.0), ncol=2, frameon=False, fontsize=8)
    return fig


def output_paths(stem: str | os.PathLike, formats: Iterable[str], plot: bool) -> dict[str, Path]:
    """Files that :func:`write_excitation` writes for a stem, by format."""
    stem = Path(stem)
    if stem.suffix == ".json":
        stem = stem.with_suffix("")
    out = {"json": stem.with_name(stem.name + ".json")}
    for fmt in formats:
        if fmt not in SIGNAL_FORMATS:
            raise InputError(
                f"unknown signal format {fmt!r}; choose from {', '.join(SIGNAL_FORMATS)}"
            )
        out[fmt] = stem.with_name(stem.name + SUFFIXES[fmt])
    if plot:
        out["png"] = stem.with_name(stem.name + ".png")
    return out


def write_excitation(
    ms: Multisine,
    stem: str | os.PathLike,
    formats: Iterable[str] = DEFAULT_FORMATS,
    plot: bool = False,
    force: bool = False,
) -> list[Path]:
    """Write the definition and the signal files, all or none.

    Parameters
    ----------
    ms : Multisine
    stem : path-like
        Output name without extension; ``.json``, ``.csv``, ``.npz``, ``.mat``,
        ``.drv``, ``.i16.drv``, ``.mcap`` and ``.png`` are added.
    formats : iterable of {"csv", "npz", "mat", "rpc", "rpc16", "mcap"}
        Signal formats to write next to the JSON definition.
    plot : bool
        Also write a PNG of the time signal and its amplitude spectrum.
    force : bool
        Replace existing files.

    Returns
    -------
    list of Path
        The files written.
    """
    paths = output_paths(stem, formats, plot)
    makers = {
        "json": lambda fh: fh.write(ms.to_json().encode()),
        "csv": _csv(ms),
        "npz": _npz(ms),
        "mat": _mat(ms),
        "rpc": _rpc(ms, "float"),
        "rpc16": _rpc(ms, "int16"),
        "mcap": _mcap(ms),
    }
    if plot:
        makers["png"] = _png(ms)
    return write_outputs({paths[k]: makers[k] for k in paths}, force=force)
