"""Plots of identified FRFs: measured lines with 2-sigma bands, coherence and fitted models.

Matplotlib's object API only (no pyplot state), like
:func:`forcetune.excitation.plot_excitation`.  ``identify --plot`` writes the three
relation plots as PNG; ``forcetune report`` embeds them (with their coherence panel), the
residual plot and the nonlinear-distortion plot as SVG.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import BinaryIO

import numpy as np

from forcetune.fileio import write_outputs
from forcetune.plotting import new_figure
from forcetune.sysid.delay_names import PHASE_SLOPE_FIT, TRANSPORT
from forcetune.sysid.frf import PeriodicSpectra
from forcetune.sysid.model import FRF, IdentifiedModel

PLOTS = ("inner_loop", "structure", "compliance")


def _figure(coherence: bool = False):
    """Magnitude and phase axes (and a coherence axis below them, if asked)."""
    if coherence:
        fig, axes = new_figure((9, 7.5), 3, 1, sharex=True, height_ratios=[3, 3, 1.2])
    else:
        fig, axes = new_figure((9, 7), 2, 1, sharex=True)
    return fig, axes[:2]


def _finish(fig, title: str, magnitude_label: str, phase_label: str):
    ax_m, ax_p = fig.axes[:2]
    ax_m.set_ylabel(magnitude_label)
    ax_p.set_ylabel(phase_label)
    fig.axes[-1].set_xlabel("frequency (Hz)")
    ax_m.set_title(title)
    ax_m.legend(loc="best", fontsize=8)
    return fig


def _band(ax, f, centre, half, color, label):
    ax.fill_between(f, centre - half, centre + half, color=color, alpha=0.25, lw=0, label=label)


def _coherence(fig, frf: FRF) -> None:
    """Coherence at each line on the figure's third axis, if it has one."""
    if len(fig.axes) < 3 or frf.coherence is None:
        return
    ax = fig.axes[2]
    ax.plot(frf.f_hz, frf.coherence, ".", ms=3, color="C0")
    ax.set_ylim(min(0.9, float(np.nanmin(frf.coherence)) - 0.02), 1.005)
    ax.set_ylabel("coherence")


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
    _coherence(ax_m.figure, frf)
    return ph


def plot_inner_loop(model: IdentifiedModel, coherence: bool = False):
    """``|x_p/x_cmd|`` and its phase with the delay removed, measured and modelled.

    ``coherence`` adds a panel with the coherence of each line.
    """
    fig, (ax_m, ax_p) = _figure(coherence)
    frf = model.frf["inner_loop"]
    f = frf.f_hz
    fine = np.linspace(f.min(), f.max(), 800)
    tau = model.inner_loop.tau_s
    undelay = lambda x: 2 * np.pi * x * tau  # noqa: E731 - phase of exp(+s tau)
    ph = _measured(ax_m, ax_p, frf, undelay(f))
    models = [
        (
            f"pure delay: {PHASE_SLOPE_FIT.name} {1e3 * model.inner_loop.tau_s:.4g} ms",
            model.inner_loop.response,
            "C1",
        )
    ]
    dyn = model.inner_loop_dynamic
    if dyn is not None:
        label = (
            f"delay-rational ({'+'.join(dyn.factors) or 'dynamic'}):"
            f" {TRANSPORT.name} {1e3 * dyn.tau_s:.4g} ms"
        )
        models.append((label, dyn.response, "C2"))
    if model.actuator is not None:
        models.append(("actuator model", _actuator_response(model), "C4"))
    for label, response, color in models:
        h = response(fine)
        p = np.degrees(np.unwrap(np.angle(h) + undelay(fine)))
        p += 360 * np.round((ph[0] - np.interp(f[0], fine, p)) / 360)
        ax_m.plot(fine, np.abs(h), color=color, lw=1, label=label)
        ax_p.plot(fine, p, color=color, lw=1)
    if model.pure_delay_valid_to_hz is not None:
        for ax in (ax_m, ax_p):
            ax.axvline(model.pure_delay_valid_to_hz, color="0.5", ls="--", lw=0.8)
    return _finish(
        fig,
        "inner loop (dashed: pure delay valid to 1 %/1 deg)",
        "|x_p / x_cmd|",
        f"phase less the {PHASE_SLOPE_FIT.name}'s, {1e3 * tau:.4g} ms (deg)",
    )


def plot_structure(model: IdentifiedModel, coherence: bool = False):
    """``|x_st/f|`` and phase, measured and the fitted mass-spring-damper."""
    fig, (ax_m, ax_p) = _figure(coherence)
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


def plot_compliance(model: IdentifiedModel, coherence: bool = False):
    """``f / (x_p - x_st)`` relative to the fitted ``k_lc``, and its phase."""
    fig, (ax_m, ax_p) = _figure(coherence)
    frf = model.frf["compliance"]
    k = model.compliance.k_lc
    _measured(ax_m, ax_p, frf, mag_ref=np.full(frf.f_hz.size, k))
    ax_m.axhline(
        1.0, color="C1", lw=1, label=f"k_lc = {k:.5g} +- {model.compliance.k_lc_std:.3g} N/m"
    )
    ax_p.axhline(0.0, color="C1", lw=1)
    return _finish(fig, "added compliance", "|f / (x_p - x_st)| / k_lc", "phase (deg)")


def plot_frf(frf: FRF, title: str, magnitude_label: str | None = None, coherence: bool = True):
    """A measured FRF alone: magnitude (log scale), phase and coherence, 2-sigma bands.

    For FRFs without a fitted model (e.g. a log reported without ``--model`` whose
    identification was refused).
    """
    fig, (ax_m, ax_p) = _figure(coherence)
    _measured(ax_m, ax_p, frf)
    ax_m.set_yscale("log")
    label = magnitude_label or f"|{frf.output} / {frf.input}| ({frf.unit})"
    return _finish(fig, title, label, "phase (deg)")


def residuals(model: IdentifiedModel) -> dict[str, list[tuple[str, np.ndarray, np.ndarray]]]:
    """Relative residuals ``|H_measured / H_model - 1|`` of each fitted relation.

    Returns
    -------
    dict
        By relation (``inner_loop``, ``structure``, ``compliance``, those with a measured
        FRF): a list of ``(label, f_hz, residual)`` per model, plus ``("2 sigma noise",
        f_hz, 2 std / |H|)``, the level a model that fits to within the noise stays under.
    """
    out: dict[str, list[tuple[str, np.ndarray, np.ndarray]]] = {}
    models = {
        "inner_loop": [("pure delay", model.inner_loop.response)],
        "structure": [("m-c-k", model.structure.compliance)],
        "compliance": [("k_lc", lambda f: np.full(np.shape(f), model.compliance.k_lc))],
    }
    if model.inner_loop_dynamic is not None:
        models["inner_loop"].append(("delay-rational", model.inner_loop_dynamic.response))
    if model.actuator is not None:
        models["inner_loop"].append(("actuator model", _actuator_response(model)))
    for name, fits in models.items():
        frf = model.frf.get(name)
        if frf is None or frf.f_hz.size == 0:
            continue
        f, h = frf.f_hz, frf.h
        rows = [(label, f, np.abs(h / response(f) - 1)) for label, response in fits]
        rows.append(("2 sigma noise", f, 2 * frf.std / np.maximum(np.abs(h), 1e-300)))
        out[name] = rows
    return out


def plot_residuals(model: IdentifiedModel):
    """Relative residual of every fitted model against its measured FRF, with the noise.

    One panel per relation, log scale in percent; a model that fits to within the
    noise stays under the shaded 2-sigma level of the measurement.
    """
    res = residuals(model)
    fig, axes = new_figure((9, 2.4 * max(len(res), 1) + 0.6), max(len(res), 1), 1, sharex=True)
    axes = np.atleast_1d(axes)
    titles = {
        "inner_loop": "inner loop x_p/x_cmd",
        "structure": "structure x_st/f",
        "compliance": "compliance f/(x_p - x_st)",
    }
    for ax, (name, rows) in zip(axes, res.items(), strict=False):
        *fits, (_, f, noise) = rows
        floor = 0.3 * min(float(np.min(r)) for _, _, r in rows if np.all(np.isfinite(r)))
        floor = 100 * max(floor, 1e-8)
        ax.fill_between(f, floor, 100 * noise, color="0.85", lw=0, label="2 sigma noise")
        for i, (label, f_m, r) in enumerate(fits):
            ax.semilogy(
                f_m, 100 * np.maximum(r, 1e-6), ".-", ms=3, lw=0.6, color=f"C{i + 1}", label=label
            )
        ax.set_ylabel("residual (%)")
        ax.set_title(titles[name], fontsize=9, loc="left")
        ax.legend(loc="upper left", fontsize=7)
    axes[-1].set_xlabel("frequency (Hz)")
    return fig


def distortion_spectrum(ps: PeriodicSpectra, channel: str) -> dict[str, tuple]:
    """Period-averaged amplitudes of a channel at excited and detection lines, and noise.

    Returns
    -------
    dict
        ``excited``, ``odd``, ``even``: ``(f_hz, amplitude, noise_std)`` with the
        amplitude of the averaged spectrum and the standard deviation of that average
        from the period scatter (channel unit).
    """
    x = ps.channel(channel)
    p = x.shape[0]
    res = ps.excitation.frequency_resolution_hz

    def stats(a: np.ndarray):
        mean = a.mean(axis=0)
        noise = np.sqrt(np.sum(np.abs(a - mean) ** 2, axis=0) / (p * (p - 1)))
        return np.abs(mean), noise

    out = {"excited": (ps.f_hz, *stats(x))}
    det = ps.detection[channel]
    n_even = ps.detection_bins["even"].size
    for kind, cols in (("even", slice(0, n_even)), ("odd", slice(n_even, None))):
        bins = ps.detection_bins[kind]
        if bins.size:
            out[kind] = (bins * res, *stats(det[:, cols]))
    return out


def plot_distortion(ps: PeriodicSpectra, channel: str, unit: str = ""):
    """Averaged spectrum of a channel at the excited lines, the odd and even detection
    lines (non-excited lines of an odd or random-odd grid) and the noise level.

    Nonlinear distortion shows as detection-line amplitudes above the noise.
    """
    d = distortion_spectrum(ps, channel)
    fig, ax = new_figure((9, 3.6))
    styles = {
        "excited": ("o", "C0", "excited lines"),
        "odd": ("^", "C3", "odd detection lines"),
        "even": ("s", "C2", "even detection lines"),
    }
    floor = max(float(np.max(d["excited"][1])) * 1e-9, 1e-300)
    for kind, (f, amp, noise) in d.items():
        marker, color, label = styles[kind]
        ax.semilogy(f, np.maximum(amp, floor), marker, ms=3, color=color, label=label, ls="none")
        ax.semilogy(f, np.maximum(noise, floor), "-", lw=0.6, color=color, alpha=0.6)
    ax.set_xlabel("frequency (Hz)")
    ax.set_ylabel(f"|{channel}| ({unit})" if unit else f"|{channel}|")
    ax.set_title(f"{channel}: excited and detection lines (thin lines: noise std)", fontsize=9)
    ax.legend(loc="upper right", fontsize=7)
    return fig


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


def _actuator_response(model: IdentifiedModel):
    """``f -> IL`` of the actuator model on the identified structure and spring."""
    return lambda f: model.actuator.inner_loop(f, model.structure, model.compliance.k_lc)
