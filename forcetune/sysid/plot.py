"""Plots of identified FRFs: measured lines with 2-sigma bands and the fitted models.

Matplotlib's object API only (no pyplot state), like
:func:`forcetune.excitation.plot_excitation`.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import BinaryIO

import numpy as np

from forcetune.fileio import write_outputs
from forcetune.sysid.model import FRF, IdentifiedModel

PLOTS = ("inner_loop", "structure", "compliance")


def _figure():
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(9, 7), layout="constrained")
    FigureCanvasAgg(fig)
    return fig, fig.subplots(2, 1, sharex=True)


def _finish(fig, title: str, magnitude_label: str, phase_label: str):
    ax_m, ax_p = fig.axes
    ax_m.set_ylabel(magnitude_label)
    ax_p.set_ylabel(phase_label)
    ax_p.set_xlabel("frequency (Hz)")
    ax_m.set_title(title)
    ax_m.legend(loc="best", fontsize=8)
    return fig


def _band(ax, f, centre, half, color, label):
    ax.fill_between(f, centre - half, centre + half, color=color, alpha=0.25, lw=0, label=label)


def _measured(ax_m, ax_p, frf: FRF, phase_offset: np.ndarray | None = None, mag_ref=None):
    """Magnitude (or magnitude relative to ``mag_ref``) and phase with 2-sigma bands."""
    f, h = frf.f_hz, frf.h
    ref = np.ones_like(f) if mag_ref is None else np.abs(mag_ref)
    mag = np.abs(h) / ref
    rel_std = frf.std / np.maximum(np.abs(h), 1e-300)
    ph = np.degrees(np.unwrap(np.angle(h) + (0 if phase_offset is None else phase_offset)))
    _band(ax_m, f, mag, 2 * rel_std * mag, "C0", "measured, 2 sigma")
    ax_m.plot(f, mag, ".", ms=3, color="C0", label="measured")
    _band(ax_p, f, ph, np.degrees(2 * rel_std), "C0", None)
    ax_p.plot(f, ph, ".", ms=3, color="C0")
    return ph


def plot_inner_loop(model: IdentifiedModel):
    """``|x_p/x_cmd|`` and its phase with the delay removed, measured and modelled."""
    fig, (ax_m, ax_p) = _figure()
    frf = model.frf["inner_loop"]
    f = frf.f_hz
    fine = np.linspace(f.min(), f.max(), 800)
    tau = model.inner_loop.tau_s
    undelay = lambda x: 2 * np.pi * x * tau  # noqa: E731 - phase of exp(+s tau)
    ph = _measured(ax_m, ax_p, frf, undelay(f))
    models = [("pure delay", model.inner_loop, "C1")]
    if model.inner_loop_dynamic is not None:
        models.append(("delay-rational", model.inner_loop_dynamic, "C2"))
    for label, m, color in models:
        h = m.response(fine)
        p = np.degrees(np.unwrap(np.angle(h) + undelay(fine)))
        p += 360 * np.round((ph[0] - np.interp(f[0], fine, p)) / 360)
        ax_m.plot(fine, np.abs(h), color=color, lw=1, label=f"{label}, tau {1e3 * m.tau_s:.4g} ms")
        ax_p.plot(fine, p, color=color, lw=1)
    if model.pure_delay_valid_to_hz is not None:
        for ax in (ax_m, ax_p):
            ax.axvline(model.pure_delay_valid_to_hz, color="0.5", ls="--", lw=0.8)
    return _finish(
        fig,
        "inner loop (dashed: pure delay valid to 1 %/1 deg)",
        "|x_p / x_cmd|",
        f"phase + w tau (deg), tau = {1e3 * tau:.4g} ms",
    )


def plot_structure(model: IdentifiedModel):
    """``|x_st/f|`` and phase, measured and the fitted mass-spring-damper."""
    fig, (ax_m, ax_p) = _figure()
    frf = model.frf["structure"]
    f = frf.f_hz
    fine = np.linspace(f.min(), f.max(), 1600)
    st = model.structure
    ph = _measured(ax_m, ax_p, frf)
    h = st.compliance(fine)
    p = np.degrees(np.unwrap(np.angle(h)))
    p += 360 * np.round((ph[0] - p[0]) / 360)
    label = f"m {st.m_st:.4g} kg, k {st.k_st:.5g} N/m, f_n {st.f_n_hz:.4g} Hz, zeta {st.zeta:.3g}"
    ax_m.semilogy(fine, np.abs(h), color="C1", lw=1, label=label)
    ax_p.plot(fine, p, color="C1", lw=1)
    return _finish(fig, "structure", "|x_st / f| (m/N)", "phase (deg)")


def plot_compliance(model: IdentifiedModel):
    """``f / (x_p - x_st)`` relative to the fitted ``k_lc``, and its phase."""
    fig, (ax_m, ax_p) = _figure()
    frf = model.frf["compliance"]
    k = model.compliance.k_lc
    _measured(ax_m, ax_p, frf, mag_ref=np.full(frf.f_hz.size, k))
    ax_m.axhline(
        1.0, color="C1", lw=1, label=f"k_lc = {k:.5g} +- {model.compliance.k_lc_std:.3g} N/m"
    )
    ax_p.axhline(0.0, color="C1", lw=1)
    return _finish(fig, "added compliance", "|f / (x_p - x_st)| / k_lc", "phase (deg)")


_MAKERS = {
    "inner_loop": plot_inner_loop,
    "structure": plot_structure,
    "compliance": plot_compliance,
}


def write_plots(
    model: IdentifiedModel, directory: str | os.PathLike, force: bool = False
) -> list[Path]:
    """Write ``inner_loop.png``, ``structure.png`` and ``compliance.png`` into a directory.

    All files or none (:func:`forcetune.fileio.write_outputs`).
    """
    directory = Path(directory)
    if directory.exists() and not directory.is_dir():
        from forcetune.errors import InputError

        raise InputError(f"--plot {directory}: not a directory")

    def writer(name):
        def write(fh: BinaryIO) -> None:
            _MAKERS[name](model).savefig(fh, format="png", dpi=110)

        return write

    return write_outputs({directory / f"{n}.png": writer(n) for n in PLOTS}, force=force)
